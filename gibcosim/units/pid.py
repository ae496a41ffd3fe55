"""The PID dynamic-positioning controller of the paper's §5 (eq. 42).

Control law, error η̃ = η_d − η (earth frame, heading error wrapped to [−π, π)):

* ``frame: body`` (default, DP practice): the error is rotated into the body frame,
  e = Rᵀ(ψ) η̃, its derivative is taken from the measured velocity,
  ė = Rᵀ(ψ)(η̇_d − R(ψ)ν) = −ν for a piecewise-constant set-point, and
  τ = Kp e + Ki ∫e dt + Kd ė.
* ``frame: earth`` (the paper's formula read literally): e = η̃, ė = −R(ψ)ν and
  τ = Kp e + Ki ∫e dt + Kd ė, applied in the body frame without rotation.

Discretisation (sampled-data, macro step h): τ_k = Kp e_k + Ki I_k + Kd ė_k with
I_{k+1} = I_k + h e_k (forward Euler). τ has direct feedthrough from every input.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from gibcosim.frames import wrap_angle
from gibcosim.units.base import Causality, NativeUnit, VarSpec
from gibcosim.units.config import check_keys, choice, vector

#: Gains of eq. 42.
PAPER_GAINS = {
    "Kp": [3000.0, 9000.0, 1e8],
    "Ki": [5.0, 50.0, 30.0],
    "Kd": [5e4, 7e4, 300.0],
}

MEASUREMENTS = (("x", "m"), ("y", "m"), ("psi", "rad"), ("u", "m/s"), ("v", "m/s"), ("r", "rad/s"))
SETPOINTS = (("x_d", "m"), ("y_d", "m"), ("psi_d", "rad"))
FORCES = (("tau_X", "N"), ("tau_Y", "N"), ("tau_N", "N.m"))


def dp_controller_specs(extra_outputs: tuple[VarSpec, ...] = ()) -> list[VarSpec]:
    """Variables every DP controller shares: η, ν and η_d in, τ out."""
    specs = [VarSpec(n, Causality.INPUT, u, description="measured state") for n, u in MEASUREMENTS]
    specs += [VarSpec(n, Causality.INPUT, u, description="set-point") for n, u in SETPOINTS]
    specs += [VarSpec(n, Causality.OUTPUT, u, description="commanded generalized force, body frame")
              for n, u in FORCES]
    return specs + list(extra_outputs)


class PidController(NativeUnit):
    """PID position and heading controller (eq. 42 gains by default).

    Parameters
    ----------
    name : str
        Instance name.
    Kp, Ki, Kd : float or sequence of 3 floats, optional
        Diagonal gains (surge/x, sway/y, yaw); default eq. 42.
    frame : {"body", "earth"}, optional
        Frame in which the error is formed (see module docstring). Default "body".
    """

    def __init__(self, name: str, **params: Any) -> None:
        check_keys(name, params, ("Kp", "Ki", "Kd", "frame"))
        self.Kp = vector(name, "Kp", params.get("Kp", PAPER_GAINS["Kp"]), nonnegative=True)
        self.Ki = vector(name, "Ki", params.get("Ki", PAPER_GAINS["Ki"]), nonnegative=True)
        self.Kd = vector(name, "Kd", params.get("Kd", PAPER_GAINS["Kd"]), nonnegative=True)
        self.frame = choice(name, "frame", params.get("frame", "body"), ("body", "earth"))
        extra = tuple(VarSpec(f"int_{k}", Causality.OUTPUT, u, description="integral of the error")
                      for k, u in (("x", "m.s"), ("y", "m.s"), ("psi", "rad.s")))
        names = [n for n, _ in FORCES]
        inputs = [n for n, _ in MEASUREMENTS + SETPOINTS]
        super().__init__(name, dp_controller_specs(extra), feedthrough={n: inputs for n in names})
        self._integral = np.zeros(3)
        self._error = np.zeros(3)
        self._rate = np.zeros(3)
        self._in = np.array([self.index[n] for n, _ in MEASUREMENTS + SETPOINTS])
        self._out = np.array([self.index[n] for n in names] + [self.index[f"int_{k}"] for k in "x y psi".split()])

    def _errors(self) -> None:
        x, y, psi, u, v, r, xd, yd, psid = self.values[self._in]
        ex, ey, epsi = xd - x, yd - y, wrap_angle(psid - psi)
        c, s = math.cos(psi), math.sin(psi)
        if self.frame == "body":
            self._error[:] = (c * ex + s * ey, -s * ex + c * ey, epsi)
            self._rate[:] = (-u, -v, -r)
        else:
            self._error[:] = (ex, ey, epsi)
            self._rate[:] = (-(c * u - s * v), -(s * u + c * v), -r)

    def compute_outputs(self, t: float) -> None:
        self._errors()
        tau = self.Kp * self._error + self.Ki * self._integral + self.Kd * self._rate
        self.values[self._out] = np.concatenate((tau, self._integral))

    def advance(self, t: float, h: float) -> None:
        self._errors()
        self._integral += h * self._error

    def save_extra(self) -> np.ndarray:
        return self._integral.copy()

    def restore_extra(self, extra: np.ndarray) -> None:
        self._integral[:] = extra
