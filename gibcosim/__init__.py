"""gibcosim: dynamic-positioning control design by FMI co-simulation."""

__version__ = "0.1.0"
