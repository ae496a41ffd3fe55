"""Exact solution of the box-constrained allocation QP, one active set at a time.

The QP of :class:`gibcosim.thrust.allocation.QPAllocator` without azimuths, with the
slack eliminated, in normalised thrust û::

    min  ûᵀ W û + q ‖B̂ û − τ̂‖²     s.t.  lb ≤ û ≤ ub

is strictly convex, so its optimum is unique and a continuous, piecewise affine function
of (τ̂, lb, ub). Given an *active set* (every variable free, at its lower or at its upper
bound) the optimum of that set is one linear solve; the set is optimal when that point is
primal feasible on the free variables and dual feasible (gradient of the right sign) on
the bound ones. Both the native allocation (which polishes its QP solver's answer with
the solver's active set) and the exported FMU (which enumerates all 3^m sets) use the
CasADi functions below, so there is one definition of that solve.

Which solve: with r = τ̂ − B̂_A û_A the residual left to the free set F,

* ``|F| ≥ 3`` (range space, 3 × 3): λ = (B̂_F W_F⁻¹ B̂_Fᵀ + I/q)⁻¹ r, û_F = W_F⁻¹ B̂_Fᵀ λ;
* ``|F| ≤ 2`` (null space of the fixed variables, |F| × |F|):
  (W_F + q B̂_FᵀB̂_F) û_F = q B̂_Fᵀ r, λ = q (τ̂ − B̂ û).

The two are the same point (push-through identity) but not the same rounding: with fewer
than three free columns B̂_F W_F⁻¹ B̂_Fᵀ is singular, the 3 × 3 matrix has condition ~q,
λ grows like q·‖r‖ when the demand is beyond reach, and û_F = W_F⁻¹B̂_Fᵀλ is then the
difference of numbers of that size: it moves by ulp(q‖r‖) (measured 9.3e-10 in
``pid_thrust_saturating``) when τ changes in its last bit. The small system has no such
cancellation.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np

#: Free variables up to which the small (|F| × |F|) system is used instead of the 3 × 3 one.
SMALL_FREE_SET = 2


def _first_free(free: ca.SX, j: int) -> ca.SX:
    """One-hot column of the (j+1)-th free variable (zero if there are fewer)."""
    count = ca.cumsum(free)
    return ca.vertcat(*[free[k] * (count[k] == j + 1) for k in range(free.shape[0])])


def active_set_point(Bn: np.ndarray, form: str = "auto") -> ca.Function:
    """KKT point of one active-set assignment of the box-constrained allocation QP.

    ``(lo, hi, lb, ub, w, tn, inv_q) -> (û, violation)``: ``lo``/``hi`` are 0/1 masks of
    the variables held at their lower/upper bound (the others are free), ``w`` the weights
    on û, ``tn`` = τ̂ the normalised demand, ``inv_q`` = 1/q. The violation is the largest
    primal infeasibility of a free variable or dual infeasibility (wrong-signed gradient)
    of a bound one, the latter relative to 1 + the size of the terms the gradient is
    computed from (2w|û_k| + 2|B̂_k|ᵀ|λ|, so that its rounding is ~eps whatever λ is):
    zero at the optimum.

    ``form``: ``"auto"`` picks the solve by the number of free variables (module
    docstring); ``"range"`` (3 × 3) and ``"null"`` (|F| × |F|) compute only that one, for
    callers that know |F| in advance (the enumeration): the same operations, so the same
    bits as ``"auto"`` for the sets it would give them.
    """
    if form not in ("auto", "range", "null"):
        raise ValueError(f"form: expected 'auto', 'range' or 'null', found {form!r}")
    m = Bn.shape[1]
    lo, hi, lb, ub, w = (ca.SX.sym(n, m) for n in ("lo", "hi", "lb", "ub", "w"))
    tn, inv_q = ca.SX.sym("tn", 3), ca.SX.sym("inv_q")
    free = 1 - lo - hi
    fixed = lo * lb + hi * ub
    B = ca.DM(Bn)
    r = tn - B @ fixed
    if form != "null":  # range space: 3 × 3
        winv = free / w
        lam_range = ca.solve(B @ ca.diag(winv) @ B.T + inv_q * ca.DM.eye(3), r)
        u_range = winv * (B.T @ lam_range) + fixed
    if form != "range":
        # null space of the fixed variables: the first SMALL_FREE_SET free columns, the
        # unused ones padded with identity rows
        S = ca.horzcat(*[_first_free(free, j) for j in range(SMALL_FREE_SET)])
        pad = ca.vertcat(*[ca.sum1(S[:, j]) == 0 for j in range(SMALL_FREE_SET)])
        BS = B @ S
        K = S.T @ ca.diag(w) @ S + (BS.T @ BS) / inv_q + ca.diag(pad)
        u_null = S @ ca.solve(K, (BS.T @ r) / inv_q) + fixed
        lam_null = (tn - B @ u_null) / inv_q
    if form == "auto":
        small = ca.sum1(free) <= SMALL_FREE_SET
        u, lam = ca.if_else(small, u_null, u_range), ca.if_else(small, lam_null, lam_range)
    else:
        u, lam = (u_range, lam_range) if form == "range" else (u_null, lam_null)
    grad = 2 * w * u - 2 * B.T @ lam  # of ûᵀWû + q‖B̂û − τ̂‖²; zero on the free variables
    # the gradient is a difference of terms of this size; its rounding is ~eps times it
    size = 1 + 2 * w * ca.fabs(u) + 2 * ca.fabs(B).T @ ca.fabs(lam)
    # a variable with lb = ub (failed thruster, closed rate window) is fixed: either sign
    dual = (ub > lb) / size
    violation = ca.mmax(ca.vertcat(free * ca.fmax(lb - u, 0), free * ca.fmax(u - ub, 0),
                                   lo * dual * ca.fmax(-grad, 0), hi * dual * ca.fmax(grad, 0)))
    return ca.Function("alloc_active_set", [lo, hi, lb, ub, w, tn, inv_q], [u, violation])


def polished_point(Bn: np.ndarray, active_tol: float, kkt_tol: float, keep_tol: float) -> ca.Function:
    """``(un, lb, ub, w, tn, inv_q) -> (û, ok)``: a solver's answer ``un`` made exact.

    The variables of ``un`` within ``active_tol`` of a bound form the active set (lower
    first: with lb = ub the variable is fixed), :func:`active_set_point` solves it, the
    point is clipped into the box (a no-op up to rounding). ``ok`` is 1 when the set's
    violation is at most ``kkt_tol``; otherwise the set was wrong and û is not the
    optimum. If the clipped point is within ``keep_tol`` of ``un`` everywhere, û is ``un``
    itself (the solver was exact already, to rounding).
    """
    m = Bn.shape[1]
    un, lb, ub, w = (ca.SX.sym(n, m) for n in ("un", "lb", "ub", "w"))
    tn, inv_q = ca.SX.sym("tn", 3), ca.SX.sym("inv_q")
    lo = un <= lb + active_tol
    hi = (un >= ub - active_tol) * (1 - lo)
    u, violation = active_set_point(Bn)(lo, hi, lb, ub, w, tn, inv_q)
    u = ca.fmin(ca.fmax(u, lb), ub)
    keep = ca.mmax(ca.fabs(u - un)) <= keep_tol
    return ca.Function("alloc_polish", [un, lb, ub, w, tn, inv_q],
                       [ca.if_else(keep, un, u), violation <= kkt_tol])


def enumerated_qp(Bn: np.ndarray) -> ca.Function:
    """``(lb, ub, w, tn, inv_q) -> û``: the QP optimum over all 3^m active sets (MX).

    The assignment of least violation wins (the first of equally good ones): the exact
    optimum to rounding, no iteration count and no tolerance. The sets with at most
    :data:`SMALL_FREE_SET` free variables are scanned first with the small solve, then
    the others with the 3 × 3 one (each set is solved once, by the solve ``"auto"``
    would pick for it).
    """
    m = Bn.shape[1]
    sets = np.array(list(itertools.product((0, 1, 2), repeat=m)), dtype=float).T
    small = np.sum(sets == 0, axis=0) <= SMALL_FREE_SET
    args = [ca.MX.sym(k, m) for k in ("lb", "ub", "w")] + [ca.MX.sym("tn", 3), ca.MX.sym("inv_q")]
    acc = ca.vertcat(ca.DM.zeros(m), ca.inf)
    for form, group in (("null", sets[:, small]), ("range", sets[:, ~small])):
        n = group.shape[1]
        scan = _pick(Bn, form).mapaccum(f"alloc_enumerate_{form}", n, [0], [0])
        acc = scan(acc, ca.DM(group == 1), ca.DM(group == 2), *[ca.repmat(x, 1, n) for x in args])[:, n - 1]
    return ca.Function("alloc_qp_enumerated", args, [acc[:m]])


def _pick(Bn: np.ndarray, form: str) -> ca.Function:
    """``(best, lo, hi, lb, ub, w, tn, inv_q) -> best'``: keep the better of the point so
    far (``best`` = [û; violation]) and the one of this active set."""
    m = Bn.shape[1]
    best = ca.SX.sym("best", m + 1)
    lo, hi, lb, ub, w = (ca.SX.sym(n, m) for n in ("lo", "hi", "lb", "ub", "w"))
    tn, inv_q = ca.SX.sym("tn", 3), ca.SX.sym("inv_q")
    u, v = active_set_point(Bn, form)(lo, hi, lb, ub, w, tn, inv_q)
    better = v < best[m]  # strict: the first of equally good sets is kept
    return ca.Function(f"alloc_pick_{form}", [best, lo, hi, lb, ub, w, tn, inv_q],
                       [ca.vertcat(ca.if_else(better, u, best[:m]), ca.if_else(better, v, best[m]))])
