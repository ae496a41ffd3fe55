"""A 3-DOF DP vessel for pythonfmu3: one FMI 3.0 FMU with Model Exchange and Co-Simulation.

Build: ``python -m pythonfmu3 build -f tests/external/pythonfmu3_vessel.py`` (or
:func:`tests.external.build.build_pythonfmu3_vessel`). Written independently of
models/vessel.py, with other names and units: positions in km, heading in deg, yaw rate
in deg/s, all forces in kN and moments in kN.m (declared through ``UnitDefinitions``).
The states are the outputs in those units, so the equations are scaled:

    d north/dt = (cos psi u - sin psi v) / 1000        [km/s]
    d heading/dt = r * 180/pi                           [deg/s]
    M d/dt [u, v, r] = 1000 (tau + Delta + gust) - D [u, v, r]

Two event features for testing an importer:

* a time event: from ``gust_time`` on (if >= 0) a surge force ``gust_X`` [kN] acts
  (``nextEventTime`` = ``gust_time``; the CS ``do_step`` splits its substeps there);
* a state event: event indicator ``trip = north - trip_north`` (km); with the default
  ``trip_north`` (1e6 km) it never changes sign.

Co-Simulation integrates by RK4 in equal substeps of at most ``integration_step``.
"""

from __future__ import annotations

import math

from pythonfmu3 import (CoSimulation, Float64, Fmi3Causality, Fmi3Initial, Fmi3SlaveBase, Fmi3Variability,
                        ModelExchange, Unit)
from pythonfmu3.modelexchange import Fmi3UpdateDiscreteStatesResult

MASS = (5.3122e6, 8.2831e6, 3.7454e9)
DAMP = ((5.0242e4, 0.0, 0.0), (0.0, 2.7229e5, -4.3933e6), (0.0, -4.3933e6, 4.1894e8))
DEG = math.pi / 180.0
STATES = ("north", "east", "heading", "surge", "sway", "yaw_rate")
STATE_UNITS = ("km", "km", "deg", "m/s", "m/s", "deg/s")
INPUTS = ("X_thrust", "Y_thrust", "N_thrust", "X_env", "Y_env", "N_env")
INPUT_UNITS = ("kN", "kN", "kN.m", "kN", "kN", "kN.m")


class ForeignVessel3(Fmi3SlaveBase, ModelExchange, CoSimulation):
    """DP vessel in km / deg / kN, FMI 3.0 ME + CS."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.author = "tests/external"
        self.description = "independently written 3-DOF DP vessel (km, deg, kN), FMI 3.0 ME + CS"
        self.register_units([
            Unit("km", m=1, factor=1000.0), Unit("m/s", m=1, s=-1), Unit("s", s=1),
            Unit("deg", rad=1, factor=DEG), Unit("deg/s", rad=1, s=-1, factor=DEG),
            Unit("kN", kg=1, m=1, s=-2, factor=1000.0), Unit("kN.m", kg=1, m=2, s=-2, factor=1000.0),
            Unit("km/s", m=1, s=-1, factor=1000.0), Unit("deg/s2", rad=1, s=-2, factor=DEG),
            Unit("m/s2", m=1, s=-2),
        ])
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        for name, unit in zip(INPUTS, INPUT_UNITS):
            setattr(self, name, 0.0)
            self.register_variable(Float64(name, causality=Fmi3Causality.input, start=0.0,
                                           variability=Fmi3Variability.continuous, unit=unit))
        der_units = ("km/s", "km/s", "deg/s", "m/s2", "m/s2", "deg/s2")
        for name, unit, dunit in zip(STATES, STATE_UNITS, der_units):
            setattr(self, name, 0.0)
            setattr(self, f"der_{name}", 0.0)
            vr = len(self.vars)
            self.register_variable(Float64(name, causality=Fmi3Causality.output, start=0.0, initial=Fmi3Initial.exact,
                                           variability=Fmi3Variability.continuous, unit=unit))
            self.register_variable(Float64(f"der_{name}", causality=Fmi3Causality.local, derivative=vr,
                                           variability=Fmi3Variability.continuous, unit=dunit))
        params = (("north0", "km", 0.0), ("east0", "km", 0.0), ("heading0", "deg", 0.0), ("surge0", "m/s", 0.0),
                  ("sway0", "m/s", 0.0), ("yaw_rate0", "deg/s", 0.0), ("integration_step", "s", 0.01),
                  ("gust_time", "s", -1.0), ("gust_X", "kN", 0.0), ("trip_north", "km", 1e6))
        for name, unit, start in params:
            setattr(self, name, start)
            self.register_variable(Float64(name, causality=Fmi3Causality.parameter, start=start,
                                           variability=Fmi3Variability.fixed, unit=unit))
        self.gust_on = False
        self.trip = 0.0
        self.register_variable(Float64("trip", causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                                       unit="km"), has_event_indicator=True)

    # ---- equations ----
    def _rhs(self, s: list[float], t_gust: bool) -> list[float]:
        _n, _e, hdg, u, v, r_deg = s
        psi, r = hdg * DEG, r_deg * DEG
        f = [1e3 * (self.X_thrust + self.X_env + (self.gust_X if t_gust else 0.0)),
             1e3 * (self.Y_thrust + self.Y_env), 1e3 * (self.N_thrust + self.N_env)]
        nu = (u, v, r)
        acc = [(f[i] - sum(DAMP[i][j] * nu[j] for j in range(3))) / MASS[i] for i in range(3)]
        c, sn = math.cos(psi), math.sin(psi)
        return [(c * u - sn * v) / 1e3, (sn * u + c * v) / 1e3, r_deg, acc[0], acc[1], acc[2] / DEG]

    def _state(self) -> list[float]:
        return [getattr(self, n) for n in STATES]

    def _store(self, s: list[float]) -> None:
        for n, value in zip(STATES, s):
            setattr(self, n, value)

    def exit_initialization_mode(self) -> None:
        self._store([self.north0, self.east0, self.heading0, self.surge0, self.sway0, self.yaw_rate0])
        self.gust_on = 0.0 <= self.gust_time <= self.time

    # ---- Model Exchange ----
    def get_continuous_state_derivatives(self) -> list[float]:
        d = self._rhs(self._state(), self.gust_on)
        for n, value in zip(STATES, d):
            setattr(self, f"der_{n}", value)
        return d

    def get_event_indicators(self) -> list[float]:
        self.trip = self.north - self.trip_north
        return [self.trip]

    def update_discrete_states(self) -> Fmi3UpdateDiscreteStatesResult:
        if self.gust_time >= 0.0 and not self.gust_on and self.time >= self.gust_time:
            self.gust_on = True
        pending = self.gust_time >= 0.0 and not self.gust_on
        return Fmi3UpdateDiscreteStatesResult(nextEventTimeDefined=pending,
                                              nextEventTime=self.gust_time if pending else 0.0)

    # ---- Co-Simulation ----
    def _rk4(self, t0: float, t1: float) -> None:
        n = max(1, math.ceil((t1 - t0) / self.integration_step - 1e-9))
        dt = (t1 - t0) / n
        s = self._state()
        for _ in range(n):
            k1 = self._rhs(s, self.gust_on)
            k2 = self._rhs([a + 0.5 * dt * b for a, b in zip(s, k1)], self.gust_on)
            k3 = self._rhs([a + 0.5 * dt * b for a, b in zip(s, k2)], self.gust_on)
            k4 = self._rhs([a + dt * b for a, b in zip(s, k3)], self.gust_on)
            s = [a + dt / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        self._store(s)

    def do_step(self, current_time: float, step_size: float) -> bool:
        t1 = current_time + step_size
        if self.gust_time >= 0.0 and not self.gust_on and current_time < self.gust_time < t1:
            self._rk4(current_time, self.gust_time)
            self.gust_on = True
            self._rk4(self.gust_time, t1)
        else:
            if self.gust_time >= 0.0 and current_time >= self.gust_time:
                self.gust_on = True
            self._rk4(current_time, t1)
        self.time = t1
        return True
