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

Anti-windup (``anti_windup: T_t``, tracking time constant in s): the unit gets inputs
``tau_X_act, tau_Y_act, tau_N_act`` (the force the thrusters actually deliver) and the
integral follows the back-calculation law İ = e + (τ_act − τ)/(Ki·T_t), so while the
thrusters saturate the integral term Ki·I is pulled towards what can be delivered
instead of growing (Åström & Hägglund). τ has no direct feedthrough from τ_act (it only
enters the integral), so the loop through the allocation is not algebraic.
"""

from __future__ import annotations

import math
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
#: Inputs of the delivered generalized force, for saturation handling.
DELIVERED = (("tau_X_act", "N"), ("tau_Y_act", "N"), ("tau_N_act", "N.m"))


def delivered_force_specs() -> list[VarSpec]:
    """Inputs τ_act (delivered force, body frame) that saturation-aware controllers declare."""
    return [VarSpec(n, Causality.INPUT, u, description="delivered generalized force, body frame")
            for n, u in DELIVERED]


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
    anti_windup : float or sequence of 3 floats, optional
        Back-calculation tracking time constant T_t (s, > 0); adds the inputs
        ``tau_*_act``. Default: off.
    """

    def __init__(self, name: str, **params: Any) -> None:
        check_keys(name, params, ("Kp", "Ki", "Kd", "frame", "anti_windup"))
        self.Kp = vector(name, "Kp", params.get("Kp", PAPER_GAINS["Kp"]), nonnegative=True)
        self.Ki = vector(name, "Ki", params.get("Ki", PAPER_GAINS["Ki"]), nonnegative=True)
        self.Kd = vector(name, "Kd", params.get("Kd", PAPER_GAINS["Kd"]), nonnegative=True)
        self.frame = choice(name, "frame", params.get("frame", "body"), ("body", "earth"))
        extra = tuple(VarSpec(f"int_{k}", Causality.OUTPUT, u, description="integral of the error")
                      for k, u in (("x", "m.s"), ("y", "m.s"), ("psi", "rad.s")))
        names = [n for n, _ in FORCES]
        inputs = [n for n, _ in MEASUREMENTS + SETPOINTS]
        aw = params.get("anti_windup")
        self.anti_windup = None if aw is None else vector(name, "anti_windup", aw, positive=True)
        specs = dp_controller_specs(extra) + (delivered_force_specs() if aw is not None else [])
        super().__init__(name, specs, feedthrough={n: inputs for n in names})
        # back-calculation gains 1/(Ki·T_t); zero where Ki = 0 (no integral to unwind)
        self._kb = [0.0 if self.anti_windup is None or ki == 0 else 1.0 / (ki * tt)
                    for ki, tt in zip(self.Ki.tolist(), (self.anti_windup if aw is not None else [1.0] * 3))]
        self._act = np.array([self.index[n] for n, _ in DELIVERED]) if aw is not None else None
        self._integral = [0.0, 0.0, 0.0]
        self._kp, self._ki, self._kd = self.Kp.tolist(), self.Ki.tolist(), self.Kd.tolist()
        self._in = np.array([self.index[n] for n, _ in MEASUREMENTS + SETPOINTS])
        self._out = np.array([self.index[n] for n in names] + [self.index[f"int_{k}"] for k in "x y psi".split()])

    def _errors(self) -> tuple[float, float, float, float, float, float]:
        # plain floats: for 3-vectors, Python arithmetic beats numpy's per-call overhead
        x, y, psi, u, v, r, xd, yd, psid = self.values[self._in].tolist()
        ex, ey, epsi = xd - x, yd - y, wrap_angle(psid - psi)
        c, s = math.cos(psi), math.sin(psi)
        if self.frame == "body":
            return c * ex + s * ey, -s * ex + c * ey, epsi, -u, -v, -r
        return ex, ey, epsi, -(c * u - s * v), -(s * u + c * v), -r

    def compute_outputs(self, t: float) -> None:
        e1, e2, e3, d1, d2, d3 = self._errors()
        kp, ki, kd, i = self._kp, self._ki, self._kd, self._integral
        self.values[self._out] = (kp[0] * e1 + ki[0] * i[0] + kd[0] * d1,
                                  kp[1] * e2 + ki[1] * i[1] + kd[1] * d2,
                                  kp[2] * e3 + ki[2] * i[2] + kd[2] * d3, i[0], i[1], i[2])

    def advance(self, t: float, h: float) -> None:
        e1, e2, e3, d1, d2, d3 = self._errors()
        i = self._integral
        if self._act is not None:
            kp, ki, kd, kb = self._kp, self._ki, self._kd, self._kb
            act = self.values[self._act].tolist()
            tau = (kp[0] * e1 + ki[0] * i[0] + kd[0] * d1, kp[1] * e2 + ki[1] * i[1] + kd[1] * d2,
                   kp[2] * e3 + ki[2] * i[2] + kd[2] * d3)
            e1 += kb[0] * (act[0] - tau[0])
            e2 += kb[1] * (act[1] - tau[1])
            e3 += kb[2] * (act[2] - tau[2])
        self._integral = [i[0] + h * e1, i[1] + h * e2, i[2] + h * e3]

    def save_extra(self) -> list[float]:
        return list(self._integral)

    def restore_extra(self, extra: list[float]) -> None:
        self._integral = list(extra)
