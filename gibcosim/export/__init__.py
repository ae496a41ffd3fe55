"""Model definition in CasADi and export as FMI 2.0 FMUs (Co-Simulation, and Model Exchange for continuous models).

Public API: :class:`Model` (define), :func:`export_fmu` (generate + compile + package),
:func:`build_models` / :func:`ensure_fmu` (``models/*.py`` -> ``fmus/*.fmu`` with
up-to-date checks) and :func:`fmu_info` (describe any FMU).
"""

from gibcosim.export.build import BuildResult, build_models, ensure_fmu, fmu_info
from gibcosim.export.fmu import export_fmu
from gibcosim.export.model import Model

__all__ = ["BuildResult", "Model", "build_models", "ensure_fmu", "export_fmu", "fmu_info"]
