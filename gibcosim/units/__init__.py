"""Co-simulation units: the interface, the FMU adapter and the built-in native units."""

from gibcosim.units.base import Causality, NativeUnit, Phase, Unit, VarSpec, Variability, Variable

__all__ = ["Causality", "NativeUnit", "Phase", "Unit", "VarSpec", "Variability", "Variable"]
