"""A 3-DOF DP vessel written independently of models/vessel.py, for pythonfmu (FMI 2.0 CS).

Build: ``pythonfmu build -f tests/external/pythonfmu_vessel.py`` (or
:func:`tests.external.build.build_pythonfmu_vessel`). It stands for a plant FMU from
another team: other names, commands in kN / kN.m, heading in degrees, yaw rate in deg/s,
no initial surge/sway/yaw-rate parameters.

    d/dt [north, east, psi] = R(psi) [u, v, r]
    M d/dt [u, v, r] = tau + Delta - D [u, v, r]

integrated by classic RK4 in equal substeps of at most ``integration_step`` that end on
the communication point. pythonfmu 0.7 cannot declare units or output dependencies, so
``to_xml`` adds them to the generated model description (``unit`` attributes with
``UnitDefinitions``, and ``dependencies=""``: positions and velocities do not depend
directly on the forces). ``sway_speed`` deliberately declares no unit.
"""

from __future__ import annotations

import math
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

#: FMU variable -> (unit, factor to SI) for UnitDefinitions/BaseUnit (kg, m, s, rad exponents).
UNITS = {
    "Fx_cmd": "kN", "Fy_cmd": "kN", "Mz_cmd": "kN.m", "Fx_env": "N", "Fy_env": "N", "Mz_env": "N.m",
    "north_position": "m", "east_position": "m", "heading": "deg", "surge_speed": "m/s",
    "yaw_rate": "deg/s", "north_start": "m", "east_start": "m", "heading_start": "deg",
    "integration_step": "s",
}
BASE_UNITS = {
    "kN": {"kg": "1", "m": "1", "s": "-2", "factor": "1000"},
    "kN.m": {"kg": "1", "m": "2", "s": "-2", "factor": "1000"},
    "N": {"kg": "1", "m": "1", "s": "-2"},
    "N.m": {"kg": "1", "m": "2", "s": "-2"},
    "m": {"m": "1"}, "s": {"s": "1"}, "m/s": {"m": "1", "s": "-1"},
    "deg": {"rad": "1", "factor": str(math.pi / 180.0)},
    "deg/s": {"rad": "1", "s": "-1", "factor": str(math.pi / 180.0)},
}

# "Northern Clipper" supply vessel (Fossen & Strand 1999), the same numbers as our plant
MASS = (5.3122e6, 8.2831e6, 3.7454e9)          # surge, sway (kg), yaw (kg.m2), diagonal
DAMP = ((5.0242e4, 0.0, 0.0),
        (0.0, 2.7229e5, -4.3933e6),
        (0.0, -4.3933e6, 4.1894e8))


class ForeignVessel(Fmi2Slave):
    """DP vessel, other names and units than gibcosim's interface."""

    author = "tests/external"
    description = "independently written 3-DOF DP vessel (kN, deg), RK4 inside doStep"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        for name in ("Fx_cmd", "Fy_cmd", "Mz_cmd", "Fx_env", "Fy_env", "Mz_env"):
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for name in ("north_position", "east_position", "heading", "surge_speed", "sway_speed", "yaw_rate"):
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        self.north_start = 0.0
        self.east_start = 0.0
        self.heading_start = 0.0
        self.integration_step = 0.01
        for name in ("north_start", "east_start", "heading_start", "integration_step"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self._s = [0.0] * 6  # north, east, psi (rad), u, v, r (rad/s)

    # ---- model description additions that pythonfmu 0.7 cannot express ----
    def to_xml(self, model_options: dict | None = None) -> Element:
        root = super().to_xml(model_options or {})
        for sv in root.iter("ScalarVariable"):
            unit = UNITS.get(sv.get("name"))
            real = sv.find("Real")
            if unit and real is not None:
                real.set("unit", unit)
        defs = Element("UnitDefinitions")
        for name, base in BASE_UNITS.items():
            SubElement(SubElement(defs, "Unit", {"name": name}), "BaseUnit", base)
        children = list(root)
        at = next(i for i, c in enumerate(children) if c.tag in ("LogCategories", "DefaultExperiment", "ModelVariables"))
        root.insert(at, defs)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    # ---- dynamics ----
    def _rhs(self, s: list[float], f: tuple[float, float, float]) -> list[float]:
        psi, u, v, r = s[2], s[3], s[4], s[5]
        c, sn = math.cos(psi), math.sin(psi)
        nu = (u, v, r)
        acc = [(f[i] - sum(DAMP[i][j] * nu[j] for j in range(3))) / MASS[i] for i in range(3)]
        return [c * u - sn * v, sn * u + c * v, r, acc[0], acc[1], acc[2]]

    def _publish(self) -> None:
        s = self._s
        self.north_position, self.east_position = s[0], s[1]
        self.heading = math.degrees(s[2])
        self.surge_speed, self.sway_speed = s[3], s[4]
        self.yaw_rate = math.degrees(s[5])

    def exit_initialization_mode(self) -> None:
        self._s = [self.north_start, self.east_start, math.radians(self.heading_start), 0.0, 0.0, 0.0]
        self._publish()

    def do_step(self, current_time: float, step_size: float) -> bool:
        f = (1e3 * self.Fx_cmd + self.Fx_env, 1e3 * self.Fy_cmd + self.Fy_env, 1e3 * self.Mz_cmd + self.Mz_env)
        n = max(1, math.ceil(step_size / self.integration_step - 1e-9))
        dt = step_size / n
        s = self._s
        for _ in range(n):
            k1 = self._rhs(s, f)
            k2 = self._rhs([a + 0.5 * dt * b for a, b in zip(s, k1)], f)
            k3 = self._rhs([a + 0.5 * dt * b for a, b in zip(s, k2)], f)
            k4 = self._rhs([a + dt * b for a, b in zip(s, k3)], f)
            s = [a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        self._s = s
        self._publish()
        return True
