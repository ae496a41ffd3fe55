"""Helpers shared by the thruster and allocation tests: a custom azimuth layout and unit drivers."""

from __future__ import annotations

import numpy as np

# a custom layout with azimuths (the default has none): full rotation and a 0..90 deg sector
AZI_LAYOUT = {
    "name": "test azimuths",
    "thrusters": [
        {"name": "tun", "type": "tunnel", "position": [30, 0], "max_thrust": "100 kN",
         "rate_limit": "1000 kN/s", "time_constant": 0.5},
        {"name": "az1", "type": "azimuth", "position": [-30, 5], "max_thrust": "200 kN",
         "rate_limit": "1000 kN/s", "time_constant": 0.5, "slew_rate_deg": 10},
        {"name": "az2", "type": "azimuth", "position": [-30, -5], "max_thrust": "200 kN",
         "rate_limit": "1000 kN/s", "time_constant": 0.5, "angle_min": "0 deg",
         "angle_max_deg": 90, "slew_rate": "20 deg/s"},
    ],
}


def started(unit, t0: float = 0.0):
    """Bring a unit to the stepping phase."""
    unit.setup(t0, None)
    unit.enter_initialization()
    unit.exit_initialization()
    return unit


def getv(unit, *names: str) -> np.ndarray:
    return unit.get(np.array([unit.index[n] for n in names]))


def setv(unit, **values: float) -> None:
    unit.set(np.array([unit.index[n] for n in values]), np.array(list(values.values()), dtype=float))
