"""Thrust allocation as a co-simulation unit.

Inputs τ_cmd = (``tau_X``, ``tau_Y``, ``tau_N``) from a DP controller and one
``fail_<name>`` flag per thruster (≥ 0.5: failed, its limits become zero); outputs one
thrust command ``f_<name>`` per thruster, ``alpha_<name>`` per azimuth thruster, what
the commands would deliver (``tau_X_alloc`` ...) and the shortfall
``slack_* = tau_*_alloc − tau_*`` with ``slack_norm = ‖slack ⊘ τ_ref‖₂`` (dimensionless,
τ_ref from :class:`~gibcosim.thrust.allocation.QPAllocator`) and ``saturated`` (1 when
slack_norm > 1e-6).

Every output has direct feedthrough from every input. The QP's rate limits use the
command of the previous step: the command at t + h may differ from the one held over
[t, t + h) by at most rate·h. The first command after initialization is not rate
limited (there is no previous one).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gibcosim.thrust.allocation import (
    PseudoInverseAllocator,
    QPAllocator,
    thruster_weights,
)
from gibcosim.errors import InvalidInputError
from gibcosim.thrust.layout import LayoutError, ThrusterLayout, load_layout
from gibcosim.cosim.unit import Causality, NativeUnit, VarSpec
from gibcosim.dp.interface import FORCES
from gibcosim.cosim.parameters import ParameterError, check_keys, choice, number

_PARAMS = ("layout", "method", "weights", "solver", "slack_weight", "failed", "polygon_sides")

#: slack_norm above which ``saturated`` is 1.
SATURATION_TOL = 1e-6


def load_unit_layout(unit: str, layout: Any) -> ThrusterLayout:
    """Load the ``layout`` parameter of a unit (path, mapping, layout object or None)."""
    if layout is not None and not isinstance(layout, (str, Path, Mapping, ThrusterLayout)):
        raise ParameterError(unit, "layout", f"expected a layout file path or mapping, found {layout!r}")
    return load_layout(layout)


def failed_names(unit: str, layout: ThrusterLayout, failed: Any) -> list[str]:
    """Validate a ``failed`` parameter given as a list of thruster names."""
    if failed is None:
        return []
    if isinstance(failed, str) or not isinstance(failed, Sequence):
        raise ParameterError(unit, "failed", f"expected a list of thruster names, found {failed!r}")
    for n in failed:
        if n not in layout.names:
            raise ParameterError(unit, "failed", f"unknown thruster {n!r}; valid: {', '.join(layout.names)}")
    return [str(n) for n in failed]


class AllocationUnit(NativeUnit):
    """Thrust allocation unit (pseudo-inverse or QP).

    Parameters
    ----------
    name : str
        Instance name.
    layout : str, Path or mapping, optional
        Thruster layout file or parsed layout; default the MSS supply vessel.
    method : {"qp", "pinv"}, optional
        Constrained QP (default) or the unconstrained weighted pseudo-inverse.
    weights : list or mapping, optional
        Per-thruster weights on normalised thrust (default 1 each).
    solver : str, optional
        CasADi conic plugin for ``method="qp"``; default ``"daqp"``.
    slack_weight : float, optional
        Penalty q on the normalised slack; default 1e8.
    failed : list of str, optional
        Thrusters failed from the start (in addition to the ``fail_<name>`` inputs).
    polygon_sides : int, optional
        Sides of the azimuth thrust-disk polygon; default 16.
    """

    #: Parameters holding a file path (resolved against the scenario file).
    PATH_PARAMETERS = ("layout",)

    def __init__(self, name: str, **params: Any) -> None:
        check_keys(name, params, _PARAMS)
        self.layout = load_unit_layout(name, params.get("layout"))
        self.method = choice(name, "method", params.get("method", "qp"), ("qp", "pinv"))
        try:
            weights = thruster_weights(self.layout, params.get("weights"))
        except InvalidInputError as exc:
            raise ParameterError(name, "weights", str(exc).removeprefix("weights: ")) from None
        failed = failed_names(name, self.layout, params.get("failed"))
        if self.method == "qp":
            slack = number(name, "slack_weight", params.get("slack_weight", 1e8), positive=True)
            sides = number(name, "polygon_sides", params.get("polygon_sides", 16), positive=True, integer=True)
            solver = params.get("solver", "daqp")
            try:
                self.allocator: QPAllocator | PseudoInverseAllocator = QPAllocator(
                    self.layout, weights, slack_weight=slack, solver=solver, polygon_sides=int(sides))
            except LayoutError:
                raise
            except InvalidInputError as exc:
                key = str(exc).split(":", 1)[0]
                key = key if key in _PARAMS else "solver"
                raise ParameterError(name, key, str(exc).split(":", 1)[-1].strip()) from None
            tau_ref = self.allocator.tau_ref
        else:
            for key in ("solver", "slack_weight", "polygon_sides"):
                if key in params:
                    raise ParameterError(name, key, "only used with method 'qp'")
            self.allocator = PseudoInverseAllocator(self.layout, weights)
            tau_ref = np.abs(self.allocator.B * self.allocator.limits.c).sum(axis=1)
        self._tau_ref = tau_ref
        self._exact_tau = self.method == "pinv" and any(
            t.is_azimuth and not t.full_rotation for t in self.layout.thrusters)

        thr = self.layout.thrusters
        specs = [VarSpec(n, Causality.INPUT, u, description="commanded generalized force, body frame")
                 for n, u in FORCES]
        specs += [VarSpec(f"fail_{t.name}", Causality.INPUT, "",
                          description="thruster failed if >= 0.5 (limits become zero)") for t in thr]
        specs += [VarSpec(f"f_{t.name}", Causality.OUTPUT, "N",
                          description="thrust command (signed along the axis; magnitude for an azimuth)")
                  for t in thr]
        specs += [VarSpec(f"alpha_{t.name}", Causality.OUTPUT, "rad", t.direction,
                          description="azimuth angle command") for t in thr if t.is_azimuth]
        specs += [VarSpec(f"{n}_alloc", Causality.OUTPUT, u, description="force the commands deliver")
                  for n, u in FORCES]
        specs += [VarSpec(f"slack_{n[-1]}", Causality.OUTPUT, u, description="tau_alloc - tau (shortfall)")
                  for n, u in FORCES]
        specs += [VarSpec("slack_norm", Causality.OUTPUT, "", description="|slack / tau_ref|_2"),
                  VarSpec("saturated", Causality.OUTPUT, "", description="1 if the demand is not attainable")]
        inputs = [s.name for s in specs if s.causality is Causality.INPUT]
        outputs = [s.name for s in specs if s.causality is Causality.OUTPUT]
        super().__init__(name, specs, feedthrough={o: inputs for o in outputs})

        ix = self.index
        self._in_tau = np.array([ix[n] for n, _ in FORCES])
        self._in_fail = np.array([ix[f"fail_{t.name}"] for t in thr])
        self._in_all = np.concatenate((self._in_tau, self._in_fail))
        self._out_f = np.array([ix[f"f_{t.name}"] for t in thr])
        self._az = np.array(self.layout.azimuths, dtype=int)
        self._out_alpha = np.array([ix[f"alpha_{thr[i].name}"] for i in self._az], dtype=int)
        self._out_rest = np.array([ix[f"{n}_alloc"] for n, _ in FORCES] + [ix[f"slack_{n[-1]}"] for n, _ in FORCES]
                                  + [ix["slack_norm"], ix["saturated"]])
        self._failed_param = np.array([t.name in failed for t in thr])
        self._rest = np.zeros(8)
        # committed command of the previous step (for the rate limits) and its time
        self._u_prev: np.ndarray | None = None
        self._t_prev: float | None = None
        self._alpha_prev = np.array([t.direction for t in thr])
        # last solve, reused by advance() when inputs and time are unchanged
        self._key: tuple[float, bytes] | None = None
        self._u = np.zeros(self.allocator.m)
        self._alpha = self._alpha_prev.copy()

    def provenance(self) -> dict[str, Any]:
        info = super().provenance()
        info.update(layout=self.layout.source, method=self.method)
        if isinstance(self.allocator, QPAllocator):
            info["solver"] = self.allocator.solver
        return info

    def _solve(self, t: float) -> None:
        inputs = self.values[self._in_all]
        key = inputs.tobytes()
        # the master's t and our t + h may differ in the last bit: that is the same
        # instant, and re-solving (rate window from t) could move the command by rounding
        if self._key is not None and key == self._key[1] and abs(t - self._key[0]) <= 1e-9 * (1.0 + abs(t)):
            return
        tau = inputs[:3]
        failed = (inputs[3:] >= 0.5) | self._failed_param
        if isinstance(self.allocator, QPAllocator):
            dt = None if self._t_prev is None else t - self._t_prev
            u = self.allocator.solve_extended(tau, failed, self._u_prev, dt)
        else:
            u = self.allocator.solve_extended(tau, failed)
        self._u = u.copy()
        f, self._alpha = self.allocator.to_thrusters(u, self._alpha_prev)
        if self._exact_tau:  # pinv ignores sectors: the clipped angles deliver less than B_e u
            tau_alloc = self.layout.tau(f, self._alpha)
        else:
            tau_alloc = self.allocator.B @ u
        slack = tau_alloc - tau
        norm = float(np.linalg.norm(slack / self._tau_ref))
        r = self._rest
        r[:3] = tau_alloc
        r[3:6] = slack
        r[6] = norm
        r[7] = 1.0 if norm > SATURATION_TOL else 0.0
        self.values[self._out_f] = f
        self.values[self._out_alpha] = self._alpha[self._az]
        self.values[self._out_rest] = r
        self._key = (t, key)

    def compute_outputs(self, t: float) -> None:
        self._solve(t)

    def advance(self, t: float, h: float) -> None:
        self._solve(t)  # no-op unless inputs changed since the last get
        self._u_prev = self._u.copy()
        self._t_prev = t
        self._alpha_prev = self._alpha.copy()

    def save_extra(self) -> tuple[Any, ...]:
        u = None if self._u_prev is None else self._u_prev.copy()
        return (u, self._t_prev, self._alpha_prev.copy())

    def restore_extra(self, extra: tuple[Any, ...]) -> None:
        u, t_prev, alpha = extra
        self._u_prev = None if u is None else u.copy()
        self._t_prev = t_prev
        self._alpha_prev = alpha.copy()
        self._key = None

