"""The law of :class:`gibcosim.thrust.allocation_unit.AllocationUnit` as a CasADi step map.

``method: pinv`` exports: u = W⁻¹B_eᵀ(B_e W⁻¹ B_eᵀ)⁻¹ τ on the extended-thrust model of
:mod:`gibcosim.thrust.allocation`, the failed thrusters' W⁻¹ entries zeroed, then the
native conversion to thrusts and angles (an azimuth with almost zero thrust keeps its
previous angle). The 3 × 3 system is solved in the generated code (a linear solve instead
of the native Moore–Penrose inverse: the same result to rounding while the remaining
thrusters span the three DOFs, which a layout that holds position needs anyway; with a
rank-deficient remainder the FMU's outputs are not finite and its step fails).

Baked in: the layout (geometry, limits, rate limits, which thrusters are azimuths), the
method and ``polygon_sides``.

``method: qp`` exports for layouts without azimuth thrusters (all thrust scenarios):
the QP of :class:`~gibcosim.thrust.allocation.QPAllocator` (same weights, slack penalty,
box with failures and the rate window clipped into the thrust limits, first command not
rate limited) solved *exactly by enumeration of the active set*
(:func:`gibcosim.thrust.box_qp.enumerated_qp`): for each of the 3^m assignments of the m
thrust variables to {free, at lower, at upper} the KKT system is one small linear solve,
and the optimum is the assignment whose point is primal feasible on the free and dual
feasible on the bound variables (the QP is strictly convex: that point is unique); the
map takes the assignment of least KKT violation (a ``mapaccum`` over the 3^m sets, so
the C loops). No iteration count, no tolerance of its own: the exact optimum to
rounding. The native unit polishes its solver's answer with the same per-set solve
(:func:`gibcosim.thrust.box_qp.active_set_point`), so both give the exact optimum.
Layouts with azimuths (polygon rows) or more than :data:`MAX_ENUMERATED` extended
variables are refused.

Why not a CasADi conic plugin: of those that generate C here, only ``qrqp`` needs no
library outside the FMU (the generated daqp code includes ``<daqp/api.h>``), and on the
same replay qrqp reports success on points that violate the box by up to 0.4.

State ``d``: the previous extended command u_prev (N), the previous angles α_prev
(rad), the length δ of the last sample interval (the native t − t_prev) and a flag that a
previous command exists; for the QP also the active set of the previous command (0 free, 1
at lower, 2 at upper bound), the warm start: checked like the native polish, the full
enumeration only when it fails. FMU parameters: ``weight_<name>``, ``failed_<name>`` (1 when
listed in the unit's ``failed``), for the QP ``slack_weight``.
"""

from __future__ import annotations

import math

import casadi as ca

from gibcosim.errors import InvalidInputError
from gibcosim.export.stepmap import StepMapModel, floor_mod
from gibcosim.thrust.allocation import ActiveSetPolisher, QPAllocator
from gibcosim.thrust.allocation_unit import SATURATION_TOL, AllocationUnit
from gibcosim.thrust.box_qp import active_set_point, enumerated_qp
from gibcosim.thrust.layout import Thruster

#: Largest number of extended thrust variables the QP enumeration takes (3^8 = 6561 sets).
MAX_ENUMERATED = 8


def azimuth_angle(t: Thruster, fx: ca.MX, fy: ca.MX) -> ca.MX:
    """:func:`gibcosim.thrust.allocation.azimuth_angle`, symbolically."""
    a = ca.atan2(fy, fx)
    if t.full_rotation:
        return t.angle_min + floor_mod(a - t.angle_min, 2.0 * math.pi)
    centre = 0.5 * (t.angle_min + t.angle_max)
    a = centre + floor_mod(a - centre + math.pi, 2.0 * math.pi) - math.pi
    return ca.fmin(ca.fmax(a, t.angle_min), t.angle_max)


def allocation_model(unit: AllocationUnit, model_name: str, sample_period: float) -> StepMapModel:
    """The step-map model of a configured allocation unit.

    Raises
    ------
    InvalidInputError
        For ``method: qp`` with azimuth thrusters or more than :data:`MAX_ENUMERATED`
        extended variables, and for ``method: pinv`` with an azimuth of limited angle
        range (the native unit then recomputes τ from the clipped angles; not ported).
    """
    alloc, layout = unit.allocator, unit.layout
    thr = layout.thrusters
    is_qp = isinstance(alloc, QPAllocator)
    if unit._exact_tau:
        raise InvalidInputError(
            f"unit '{unit.name}': method 'pinv' with an azimuth of limited angle range can not be "
            "exported (the native unit recomputes tau from the clipped angles; not ported); "
            "use full-rotation azimuths")
    if is_qp and layout.azimuths:
        raise InvalidInputError(
            f"unit '{unit.name}': method 'qp' with azimuth thrusters can not be exported (the FMU "
            "solves the QP by enumerating box active sets; the azimuth polygon is not ported); "
            "method 'pinv' exports")
    if is_qp and alloc.m > MAX_ENUMERATED:
        raise InvalidInputError(
            f"unit '{unit.name}': method 'qp' with {alloc.m} thrust variables can not be exported "
            f"(the FMU enumerates 3^m active sets; at most m = {MAX_ENUMERATED})")
    model = StepMapModel(model_name, sample_period=sample_period,
                         description=f"thrust allocation ({unit.method}), gibcosim")
    model.declare_interface(unit.variables())
    for t, w in zip(thr, alloc.weights):
        model.parameter(f"weight_{t.name}", float(w), "1", f"weight of thruster {t.name} (normalised thrust)")
    for t, dead in zip(thr, unit._failed_param):
        model.parameter(f"failed_{t.name}", 1.0 if dead else 0.0, "1",
                        f"thruster {t.name} failed from the start if >= 0.5")
    if is_qp:
        model.parameter("slack_weight", alloc.slack_weight, "1", "penalty q on the normalised slack")
    n, m = len(thr), alloc.m
    lim = alloc.limits
    for k in range(m):
        model.state(f"u_prev[{k + 1}]", "N")
    for t in thr:
        model.state(f"alpha_prev_{t.name}", "rad")
    model.state("delta_prev", "s")
    model.state("has_prev", "1")
    n_set = m if is_qp else 0  # QP: the previous step's active set, the warm start
    for k in range(n_set):
        model.state(f"active_set[{k + 1}]", "1")

    u = ca.MX.sym("u", len(model.inputs))
    d = ca.MX.sym("d", m + n + 2 + n_set)
    p = ca.MX.sym("p", len(model.parameters))
    h = ca.MX.sym("h")
    names = [v.name for v in model.inputs]
    tau = ca.vertcat(*[u[names.index(name)] for name in ("tau_X", "tau_Y", "tau_N")])
    failed = [ca.logic_or(u[names.index(f"fail_{t.name}")] >= 0.5, p[n + i] >= 0.5)
              for i, t in enumerate(thr)]
    u_prev, alpha_prev = d[:m], d[m:m + n]
    dead_col = [failed[int(i)] for i in lim.owner]
    w_col = ca.vertcat(*[p[int(i)] for i in lim.owner])
    B = ca.DM(alloc.B)
    if is_qp:
        lbx, ubx = _qp_box(unit, dead_col, u_prev, d[m + n], d[m + n + 1])
        z, active_set = _qp_solution(alloc._Bn, d[m + n + 2:], lbx, ubx, w_col,
                                     tau / ca.DM(alloc.tau_ref), 1.0 / p[2 * n])
        u_ext = z * ca.DM(lim.c)
    else:
        winv = ca.vertcat(*[ca.if_else(dead_col[k], 0.0, float(lim.c[k]) ** 2 / w_col[k])
                            for k in range(m)])
        BW = B @ ca.diag(winv)
        u_ext = BW.T @ ca.solve(BW @ B.T, tau)

    # to_thrusters
    slices = layout.extended_slices()
    f_out, alpha = [], []
    for i, t in enumerate(thr):
        k = slices[i].start
        if not t.is_azimuth:
            f_out.append(u_ext[k])
            alpha.append(ca.MX(float(t.direction)))
            continue
        mag = ca.hypot(u_ext[k], u_ext[k + 1])
        f_out.append(mag)
        alpha.append(ca.if_else(mag > 1e-9 * float(lim.c[k]),
                                azimuth_angle(t, u_ext[k], u_ext[k + 1]), alpha_prev[i]))
    tau_alloc = B @ u_ext
    slack = tau_alloc - tau
    norm = ca.norm_2(slack / ca.DM(unit._tau_ref))
    values = {f"f_{t.name}": f_out[i] for i, t in enumerate(thr)}
    values.update({f"alpha_{t.name}": alpha[i] for i, t in enumerate(thr) if t.is_azimuth})
    for j, name in enumerate(("tau_X", "tau_Y", "tau_N")):
        values[f"{name}_alloc"] = tau_alloc[j]
        values[f"slack_{name[-1]}"] = slack[j]
    values["slack_norm"] = norm
    values["saturated"] = ca.if_else(norm > SATURATION_TOL, 1.0, 0.0)
    y = ca.vertcat(*[values[v.name] for v in model.outputs])
    d_next = ca.vertcat(u_ext, *alpha, h, 1.0, *([active_set] if is_qp else []))
    d0 = ca.DM([0.0] * m + [float(t.direction) for t in thr] + [0.0, 0.0] + [0.0] * n_set)
    model.define(output=ca.Function("allocation_law_output", [u, d, p], [y]),
                 step=ca.Function("allocation_law_step", [u, d, p, h], [d_next]),
                 start=ca.Function("allocation_law_start", [p], [ca.MX(d0)]))
    return model


def _qp_solution(Bn, guess: ca.MX, lbx: ca.MX, ubx: ca.MX, w: ca.MX, tn: ca.MX,
                 inv_q: ca.MX) -> tuple[ca.MX, ca.MX]:
    """The exact QP optimum û and its active set (0 free, 1 lower, 2 upper).

    Warm start: the active set ``guess`` (the previous step's) is solved and checked as
    the native polish checks the solver's (:class:`~gibcosim.thrust.allocation.ActiveSetPolisher`);
    only if it fails are all 3^m sets enumerated (a short-circuit branch: the generated C
    skips the enumeration otherwise).
    """
    lo, hi = guess == 1, guess == 2
    z_guess, violation = active_set_point(Bn)(lo, hi, lbx, ubx, w, tn, inv_q)
    z = ca.if_else(violation <= ActiveSetPolisher.KKT_TOL, z_guess,
                   enumerated_qp(Bn)(lbx, ubx, w, tn, inv_q), True)
    # the clip of the native unit (a no-op up to rounding, kept so both apply the same
    # hard limits)
    z = ca.fmin(ca.fmax(z, lbx), ubx)
    at_lb = z <= lbx
    return z, at_lb + 2 * (z >= ubx) * (1 - at_lb)


def _qp_box(unit: AllocationUnit, dead_col: list, u_prev: ca.MX, delta_prev: ca.MX,
            has_prev: ca.MX) -> tuple[ca.MX, ca.MX]:
    """Normalised box of one step (:meth:`QPAllocator._fill_bounds`), symbolically."""
    lim = unit.allocator.limits
    lbx, ubx = [], []
    for k in range(unit.allocator.m):
        lo = ca.if_else(dead_col[k], 0.0, float(lim.lb[k]))
        hi = ca.if_else(dead_col[k], 0.0, float(lim.ub[k]))
        up = u_prev[k] / float(lim.c[k])
        win = float(lim.rate[k]) * delta_prev
        lbx.append(ca.if_else(has_prev > 0.5, ca.fmin(ca.fmax(up - win, lo), hi), lo))
        ubx.append(ca.if_else(has_prev > 0.5, ca.fmax(ca.fmin(up + win, hi), lo), hi))
    return ca.vertcat(*lbx), ca.vertcat(*ubx)
