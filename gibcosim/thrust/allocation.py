"""Thrust allocation: map a commanded generalized force τ to thruster commands.

Two algorithms on the extended-thrust model τ = B_e u (:mod:`gibcosim.thrust.layout`; u has
one entry per fixed thruster and (F_x, F_y) per azimuth):

* :class:`PseudoInverseAllocator` -- the weighted pseudo-inverse
  u = W⁻¹B_eᵀ(B_e W⁻¹ B_eᵀ)⁻¹ τ, the minimum of uᵀWu subject to B_e u = τ. No limits;
  the baseline (MSS ``supply.py`` does this with W = I).
* :class:`QPAllocator` -- the constrained allocation (Johansen & Fossen 2013, §2.2.3)::

      min  uᵀ W u + sᵀ Q s
      s.t. B_e u = τ + s
           u_min ≤ u ≤ u_max                 (thrust limits; 0 for a failed thruster)
           |u − u_prev| ≤ rate · Δt           (rate limits, Δt since the last command)
           (F_x, F_y) ∈ polygon ∩ sector     (azimuths: inner N-gon of the thrust disk,
                                              and the angle sector when it is ≤ 180°)

  Q is large, so the slack s = B_e u − τ is zero whenever τ is attainable and otherwise
  the (Q-weighted) least-squares shortfall: the allocation degrades gracefully.

Weights: ``weights[i]`` = w_i is dimensionless and applies to thrust normalised by its
limit, W = diag(w_i / f_ref,i²) with f_ref = max(f_max, |f_min|); Q = q · diag(1/τ_ref²)
with τ_ref,j = Σ_k |B_e,jk| f_ref,k (:attr:`QPAllocator.tau_ref`). The QP is solved in
these normalised variables so every number the solver sees is O(1).

The QP is a CasADi ``conic`` built once for the fixed sparsity; the constant H and A are
embedded in a CasADi Function, so a step passes only the four bound vectors. DAQP is the
default solver (measurements in ``docs/thrusters_allocation.md``). For layouts without
azimuths the solver's answer is then polished into the exact optimum, a continuous
function of τ (:class:`ActiveSetPolisher`): solvers stop within their tolerances, and
this QP's multipliers grow like q·‖s‖ beyond the thrusters' reach.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gibcosim.dp.interface import FORCE_NAMES
from gibcosim.errors import InvalidInputError, RunError
from gibcosim.thrust.layout import LayoutError, Thruster, ThrusterLayout

#: Default penalty q on the normalised slack (relative to unit thrust weights).
DEFAULT_SLACK_WEIGHT = 1e8

#: Sides of the polygon that approximates an azimuth's thrust disk from inside.
DEFAULT_POLYGON_SIDES = 16

#: CasADi conic plugins known to work on this problem, with quiet, tight options.
SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {},
    "qpoases": {"printLevel": "none"},
    "highs": {"highs": {"output_flag": False}},
}

Weights = Sequence[float] | Mapping[str, float] | None


class AllocationError(RunError):
    """The QP solver failed on a step (it should not: the slack keeps the QP feasible)."""


@dataclass(frozen=True)
class AllocationResult:
    """One allocation.

    Attributes
    ----------
    f : ndarray
        Thrust per thruster (N): signed along the axis for fixed thrusters, the magnitude
        for azimuths.
    alpha : ndarray
        Angle per thruster (rad); the fixed direction for fixed thrusters.
    u : ndarray
        Extended thrust vector (N).
    tau : ndarray
        τ the commands would deliver, B_e u (N, N, N·m).
    slack : ndarray
        tau − τ_cmd (zero when τ_cmd is attainable).
    """

    f: np.ndarray
    alpha: np.ndarray
    u: np.ndarray
    tau: np.ndarray
    slack: np.ndarray


@dataclass(frozen=True)
class ExtendedLimits:
    """Limits of the extended thrust vector, normalised (u = c ⊙ û).

    Attributes
    ----------
    c : ndarray (m,)
        Column scales (N): f_ref of the owning thruster.
    lb, ub : ndarray (m,)
        Box on û for the intact layout.
    rate : ndarray (m,)
        Rate limit on û (1/s).
    G : ndarray (p, m)
        Polygon and sector rows on û (azimuths only; p = 0 without azimuths).
    g_lo, g_hi : ndarray (p,)
        Bounds of G û.
    owner : ndarray (m,) of int
        Thruster index of every column.
    """

    c: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    rate: np.ndarray
    G: np.ndarray
    g_lo: np.ndarray
    g_hi: np.ndarray
    owner: np.ndarray


def extended_limits(layout: ThrusterLayout, polygon_sides: int = DEFAULT_POLYGON_SIDES) -> ExtendedLimits:
    """Build the normalised limits of the extended thrust vector of ``layout``.

    Parameters
    ----------
    layout : ThrusterLayout
    polygon_sides : int
        Sides N of the inner polygon of every azimuth's thrust disk. Its vertices lie on
        the disk, its inscribed radius is cos(π/N) of it (0.981 for N = 16): at most 1.9 %
        of an azimuth's thrust is given up.

    Raises
    ------
    LayoutError
        For an azimuth whose angle range is neither the full circle nor at most 180° (the
        feasible set would not be convex).
    """
    if isinstance(polygon_sides, bool) or not isinstance(polygon_sides, int) or polygon_sides < 3:
        raise InvalidInputError(f"polygon_sides: expected an integer >= 3, found {polygon_sides!r}")
    c: list[float] = []
    lb: list[float] = []
    ub: list[float] = []
    rate: list[float] = []
    owner: list[int] = []
    rows: list[tuple[np.ndarray, float, float]] = []
    m = sum(2 if t.is_azimuth else 1 for t in layout.thrusters)
    k = 0
    for i, t in enumerate(layout.thrusters):
        ref = max(t.f_max, -t.f_min)
        if not t.is_azimuth:
            c.append(ref)
            lb.append(t.f_min / ref)
            ub.append(t.f_max / ref)
            rate.append(t.rate_limit / ref)
            owner.append(i)
            k += 1
            continue
        c += [ref, ref]
        lb += [-1.0, -1.0]
        ub += [1.0, 1.0]
        rate += [t.rate_limit / ref] * 2
        owner += [i, i]
        r_in = math.cos(math.pi / polygon_sides)
        for j in range(polygon_sides):
            phi = 2.0 * math.pi * j / polygon_sides
            row = np.zeros(m)
            row[k:k + 2] = (math.cos(phi), math.sin(phi))
            rows.append((row, -math.inf, r_in))
        if not t.full_rotation:
            span = t.angle_max - t.angle_min
            if span > math.pi + 1e-9:
                raise LayoutError(layout.source, t.name, "angle_max",
                                  "QP allocation needs a convex thrust region: an azimuth range of "
                                  f"360 deg or at most 180 deg, found {math.degrees(span):g} deg")
            # F on the left of the α_min ray and on the right of the α_max ray
            row = np.zeros(m)
            row[k:k + 2] = (-math.sin(t.angle_min), math.cos(t.angle_min))
            rows.append((row, 0.0, math.inf))
            row = np.zeros(m)
            row[k:k + 2] = (math.sin(t.angle_max), -math.cos(t.angle_max))
            rows.append((row, 0.0, math.inf))
        k += 2
    G = np.array([r[0] for r in rows]).reshape(len(rows), m)
    return ExtendedLimits(
        np.array(c), np.array(lb), np.array(ub), np.array(rate), G,
        np.array([r[1] for r in rows]), np.array([r[2] for r in rows]), np.array(owner, dtype=int),
    )


def azimuth_angle(t: Thruster, fx: float, fy: float) -> float:
    """Angle of the force (fx, fy) within the azimuth's limits (rad).

    For a full-rotation azimuth the angle is wrapped into [angle_min, angle_min + 2π);
    otherwise it is taken within π of the sector's centre and clipped to the sector.
    """
    a = math.atan2(fy, fx)
    if t.full_rotation:
        return t.angle_min + (a - t.angle_min) % (2.0 * math.pi)
    centre = 0.5 * (t.angle_min + t.angle_max)
    a = centre + (a - centre + math.pi) % (2.0 * math.pi) - math.pi
    return min(max(a, t.angle_min), t.angle_max)


def thruster_weights(layout: ThrusterLayout, weights: Weights) -> np.ndarray:
    """Per-thruster weights as an array (default 1), validated."""
    n = len(layout)
    if weights is None:
        return np.ones(n)
    if isinstance(weights, Mapping):
        w = np.ones(n)
        for name, value in weights.items():
            try:
                w[layout.index(str(name))] = float(value)
            except KeyError as exc:
                raise InvalidInputError(f"weights: {exc.args[0]}") from None
            except (TypeError, ValueError):
                raise InvalidInputError(f"weights: thruster '{name}': expected a number, found {value!r}") from None
    else:
        try:
            w = np.array(weights, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidInputError(f"weights: expected {n} numbers or a mapping name -> weight, "
                                    f"found {weights!r}") from None
        if w.size == 1:
            w = np.full(n, float(w[0]))
        if w.size != n:
            raise InvalidInputError(f"weights: expected {n} numbers (one per thruster), found {w.size}")
    if not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise InvalidInputError(f"weights: expected finite numbers > 0, found {w.tolist()}")
    return w


def failed_mask(layout: ThrusterLayout, failed: Sequence[str] | np.ndarray | None) -> np.ndarray:
    """Boolean mask over thrusters from names (a boolean array passes through).

    Raises
    ------
    KeyError
        For an unknown thruster name (the message lists the valid names).
    """
    if failed is None:
        return np.zeros(len(layout), dtype=bool)
    if isinstance(failed, np.ndarray) and failed.dtype == bool:
        return failed
    mask = np.zeros(len(layout), dtype=bool)
    for name in failed:
        mask[layout.index(str(name))] = True
    return mask


class _ExtendedAllocator:
    """Shared parts: the extended model, weights, conversion to thruster commands."""

    def __init__(self, layout: ThrusterLayout, weights: Weights,
                 polygon_sides: int = DEFAULT_POLYGON_SIDES) -> None:
        self.layout = layout
        self.B = layout.extended_matrix()
        self.limits = extended_limits(layout, polygon_sides)
        self.weights = thruster_weights(layout, weights)
        self._w_cols = self.weights[self.limits.owner]
        self.m = self.B.shape[1]
        slices = layout.extended_slices()
        self._az = [(i, slices[i].start) for i in layout.azimuths]
        fixed = [i for i, t in enumerate(layout.thrusters) if not t.is_azimuth]
        self._fixed_idx = np.array(fixed, dtype=int)
        self._fixed_cols = np.array([slices[i].start for i in fixed], dtype=int)
        self._alpha0 = np.array([t.direction for t in layout.thrusters])

    @property
    def W(self) -> np.ndarray:
        """Physical weight matrix on u (1/N²), diag(w_i / f_ref,i²)."""
        return np.diag(self._w_cols / self.limits.c**2)

    def to_thrusters(self, u: np.ndarray, alpha_prev: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Convert an extended vector u (N) to per-thruster thrust f (N) and angle α (rad).

        An azimuth with (almost) zero thrust keeps ``alpha_prev`` (its start angle when
        None): the direction of a zero vector is arbitrary and would make the angle
        command chatter.
        """
        f = np.empty(len(self.layout))
        alpha = self._alpha0.copy() if alpha_prev is None else np.array(alpha_prev, dtype=float)
        f[self._fixed_idx] = u[self._fixed_cols]
        alpha[self._fixed_idx] = self._alpha0[self._fixed_idx]
        for i, k in self._az:
            mag = math.hypot(u[k], u[k + 1])
            f[i] = mag
            if mag > 1e-9 * self.limits.c[k]:
                alpha[i] = azimuth_angle(self.layout.thrusters[i], u[k], u[k + 1])
        return f, alpha

    def _result(self, u: np.ndarray, tau_cmd: np.ndarray, alpha_prev: np.ndarray | None) -> AllocationResult:
        f, alpha = self.to_thrusters(u, alpha_prev)
        tau = self.B @ u
        return AllocationResult(f, alpha, u, tau, tau - tau_cmd)


class PseudoInverseAllocator(_ExtendedAllocator):
    """Weighted pseudo-inverse allocation, no limits.

    Parameters
    ----------
    layout : ThrusterLayout
    weights : sequence or mapping, optional
        Per-thruster weights on normalised thrust (module docstring); default 1.

    Notes
    -----
    A failed thruster is removed (its W⁻¹ entries set to zero), so the others take over;
    if the remainder is rank deficient, the Moore–Penrose inverse of B_e W⁻¹ B_eᵀ gives
    the least-squares allocation.
    """

    def __init__(self, layout: ThrusterLayout, weights: Weights = None) -> None:
        super().__init__(layout, weights)
        self._cache: dict[bytes, np.ndarray] = {}

    def matrix(self, failed: np.ndarray | None = None) -> np.ndarray:
        """The m × 3 allocation matrix W⁻¹B_eᵀ(B_e W⁻¹ B_eᵀ)⁺ for a failure mask (cached)."""
        mask = np.zeros(len(self.layout), dtype=bool) if failed is None else failed
        key = mask.tobytes()
        P = self._cache.get(key)
        if P is None:
            winv = self.limits.c**2 / self._w_cols
            winv[mask[self.limits.owner]] = 0.0
            BW = self.B * winv
            P = BW.T @ np.linalg.pinv(BW @ self.B.T)
            self._cache[key] = P
        return P

    def solve_extended(self, tau: np.ndarray, failed: np.ndarray | None = None) -> np.ndarray:
        """Extended thrust vector u (N) for τ (the hot path: one matrix-vector product)."""
        return self.matrix(failed) @ tau

    def solve(self, tau: Sequence[float] | np.ndarray, failed: Sequence[str] | np.ndarray | None = None,
              alpha_prev: np.ndarray | None = None) -> AllocationResult:
        """Allocate τ = (τ_X, τ_Y, τ_N) (N, N, N·m).

        Parameters
        ----------
        tau : array of 3 floats
        failed : names or boolean mask, optional
        alpha_prev : ndarray, optional
            Previous angles (kept for azimuths with zero thrust).
        """
        tau = np.asarray(tau, dtype=float)
        u = self.solve_extended(tau, failed_mask(self.layout, failed))
        return self._result(u, tau, alpha_prev)


class QPAllocator(_ExtendedAllocator):
    """Constrained allocation by a convex QP (module docstring).

    Parameters
    ----------
    layout : ThrusterLayout
    weights : sequence or mapping, optional
        Per-thruster weights on normalised thrust; default 1.
    slack_weight : float, optional
        q, the penalty on the normalised slack. Default 1e8: when τ is attainable the
        result differs from the exact-equality optimum by about 1/q relative.
    solver : str, optional
        CasADi conic plugin; default ``"daqp"``. Tested: daqp, qpoases, highs (osqp, a
        first-order method, does not converge on this scaling; see the docs).
    solver_options : mapping, optional
        Options for ``casadi.conic`` (replace :data:`SOLVER_OPTIONS` [solver]).
    polygon_sides : int, optional
        Sides of the azimuth thrust-disk polygon.
    exact : bool, optional
        Polish the solver's answer into the exact optimum (default; layouts without
        azimuths, see :class:`ActiveSetPolisher`). False: the solver's answer as it is
        (for comparisons).

    Raises
    ------
    InvalidInputError
        For a bad weight, slack weight or solver name, or a plugin that does not load.
    """

    def __init__(self, layout: ThrusterLayout, weights: Weights = None,
                 slack_weight: float = DEFAULT_SLACK_WEIGHT, solver: str = "daqp",
                 solver_options: Mapping[str, Any] | None = None,
                 polygon_sides: int = DEFAULT_POLYGON_SIDES, exact: bool = True) -> None:
        import casadi as ca  # here, not at module level: only the QP method needs CasADi

        super().__init__(layout, weights, polygon_sides)
        if isinstance(slack_weight, bool) or not isinstance(slack_weight, (int, float)) \
                or not math.isfinite(slack_weight) or slack_weight <= 0:
            raise InvalidInputError(f"slack_weight: expected a finite number > 0, found {slack_weight!r}")
        if not isinstance(solver, str):
            raise InvalidInputError(f"solver: expected a CasADi conic plugin name, found {solver!r}")
        self.slack_weight = float(slack_weight)
        self.solver = solver
        lim = self.limits
        B_cols = self.B * lim.c
        self.tau_ref = np.abs(B_cols).sum(axis=1)
        if np.any(self.tau_ref <= 0):
            dof = FORCE_NAMES[int(np.argmin(self.tau_ref))]
            raise LayoutError(layout.source, None, "thrusters",
                              f"no thruster acts on {dof}; the layout cannot hold position")
        self._Bn = B_cols / self.tau_ref[:, None]
        m, p = self.m, lim.G.shape[0]
        # The slack variable is σ = √q · ŝ, so H = 2·diag(w, 1) is well conditioned; with ŝ
        # itself H would hold both 2 and 2q, and DAQP's Cholesky of H loses ~eps·q.
        self._sigma_scale = math.sqrt(self.slack_weight)
        H = np.diag(np.concatenate((2.0 * self._w_cols, np.full(3, 2.0))))
        A = np.zeros((3 + p, m + 3))
        A[:3, :m] = self._Bn
        A[:3, m:] = -np.eye(3) / self._sigma_scale
        A[3:, :m] = lim.G
        opts = dict(SOLVER_OPTIONS.get(solver, {}) if solver_options is None else solver_options)
        H_dm, A_dm = ca.DM(H), ca.DM(A)
        try:
            qp = ca.conic("alloc_qp", solver, {"h": H_dm.sparsity(), "a": A_dm.sparsity()}, opts)
        except RuntimeError as exc:
            raise InvalidInputError(f"solver: CasADi conic plugin '{solver}' is not usable: "
                                    f"{str(exc).strip().splitlines()[-1]}") from None
        syms = [ca.MX.sym(n, k) for n, k in (("lbx", m + 3), ("ubx", m + 3), ("lba", 3 + p), ("uba", 3 + p))]
        sol = qp(h=H_dm, a=A_dm, lbx=syms[0], ubx=syms[1], lba=syms[2], uba=syms[3])
        # H and A are constants of this Function: a step passes only the bound vectors
        self._fun = ca.Function("alloc", syms, [sol["x"]])
        self._lbx = np.concatenate((lim.lb, np.full(3, -np.inf)))
        self._ubx = np.concatenate((lim.ub, np.full(3, np.inf)))
        self._lba = np.concatenate((np.zeros(3), lim.g_lo))
        self._uba = np.concatenate((np.zeros(3), lim.g_hi))
        self._z = np.zeros(m + 3)
        # Zero-copy evaluation: the Function reads these arrays and writes self._z in
        # place. Converting numpy arrays to DM on every call costs ~45 µs, the solve ~2 µs.
        # The arrays must therefore only ever be modified in place, never rebound.
        self._buffer, self._eval = self._fun.buffer()
        for i, arr in enumerate((self._lbx, self._ubx, self._lba, self._uba)):
            self._buffer.set_arg(i, memoryview(arr))
        self._buffer.set_res(0, memoryview(self._z))
        self._polisher = ActiveSetPolisher(self) if exact and p == 0 else None

    @property
    def Q(self) -> np.ndarray:
        """Physical slack weight matrix, q · diag(1/τ_ref²) (1/N², 1/N², 1/(N·m)²)."""
        return np.diag(self.slack_weight / self.tau_ref**2)

    def _fill_bounds(self, failed: np.ndarray | None, u_prev: np.ndarray | None, dt: float | None) -> None:
        """Write the normalised box of this step into the preallocated bound vectors.

        The rate window is clipped into the thrust limits, so the box is never empty even
        when u_prev lies outside them (e.g. just after a failure).
        """
        lim, m = self.limits, self.m
        lo, hi = self._lbx[:m], self._ubx[:m]  # views
        lo[:] = lim.lb
        hi[:] = lim.ub
        if failed is not None and failed.any():
            dead = failed[lim.owner]
            lo[dead] = 0.0
            hi[dead] = 0.0
        if u_prev is not None and dt is not None and dt < math.inf:
            if dt < 0.0:
                raise AllocationError(f"rate limit: time went backwards by {-dt:g} s since the previous "
                                      "command (restore the unit's state to go back)")
            up = u_prev / lim.c
            win = lim.rate * dt
            # clip the window into [lo, hi] (np.minimum/maximum: np.clip costs 3x more here)
            new_lo = np.minimum(np.maximum(up - win, lo), hi)
            np.maximum(np.minimum(up + win, hi), lo, out=hi)
            lo[:] = new_lo

    def bounds(self, failed: np.ndarray | None = None, u_prev: np.ndarray | None = None,
               dt: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Box on u (N) for one step: thrust limits, failures and the rate window."""
        self._fill_bounds(failed, u_prev, dt)
        m, c = self.m, self.limits.c
        return self._lbx[:m] * c, self._ubx[:m] * c

    def solve_extended(self, tau: np.ndarray, failed: np.ndarray | None = None,
                       u_prev: np.ndarray | None = None, dt: float | None = None) -> np.ndarray:
        """Extended thrust vector u (N) for τ (the hot path).

        Parameters
        ----------
        tau : ndarray (3,)
            Commanded τ (N, N, N·m).
        failed : ndarray of bool, optional
            Failed thrusters (their limits become zero).
        u_prev : ndarray (m,), optional
            Previous extended command (N), for the rate limits.
        dt : float, optional
            Time since ``u_prev`` was commanded (s); None or inf: no rate limit.

        Raises
        ------
        AllocationError
            If the solver fails or returns non-finite values.
        """
        m = self.m
        self._fill_bounds(failed, u_prev, dt)
        tn = tau / self.tau_ref
        self._lba[:3] = tn
        self._uba[:3] = tn
        try:
            self._eval()
        except RuntimeError as exc:
            raise AllocationError(f"QP allocation ({self.solver}) failed for tau = {tau.tolist()}: "
                                  f"{str(exc).strip().splitlines()[-1]}") from None
        un = self._z[:m]
        if not np.all(np.isfinite(un)):
            raise AllocationError(f"QP allocation ({self.solver}) returned non-finite values for tau = {tau.tolist()}")
        # a solver may overshoot a bound by its tolerance (~1e-8); the limits are hard
        un = np.minimum(np.maximum(un, self._lbx[:m]), self._ubx[:m])
        if self._polisher is not None:
            un = self._polisher.polish(un, tn)
        for i, k in self._az:
            t = self.layout.thrusters[i]
            mag = math.hypot(un[k], un[k + 1])
            if mag > 1.0:  # outside the thrust disk (normalised radius 1): project back
                un[k:k + 2] /= mag
                mag = 1.0
            if not t.full_rotation and mag > 0.0:  # onto the sector, so f, α deliver B_e u
                a = azimuth_angle(t, un[k], un[k + 1])
                un[k], un[k + 1] = mag * math.cos(a), mag * math.sin(a)
        return un * self.limits.c

    def solve(self, tau: Sequence[float] | np.ndarray, failed: Sequence[str] | np.ndarray | None = None,
              u_prev: np.ndarray | None = None, dt: float | None = None,
              alpha_prev: np.ndarray | None = None) -> AllocationResult:
        """Allocate τ = (τ_X, τ_Y, τ_N) (N, N, N·m).

        Parameters
        ----------
        tau : array of 3 floats
        failed : names or boolean mask, optional
        u_prev : ndarray, optional
            Previous extended command (N), for the rate limits.
        dt : float, optional
            Time since ``u_prev`` (s).
        alpha_prev : ndarray, optional
            Previous angles (kept for azimuths with zero thrust).
        """
        tau = np.asarray(tau, dtype=float)
        u = self.solve_extended(tau, failed_mask(self.layout, failed), u_prev, dt)
        return self._result(u, tau, alpha_prev)


class ActiveSetPolisher:
    """Makes a box-only QP allocation exact: the solver's active set, solved exactly.

    A QP solver stops within its tolerances, and with the large slack weight its
    multipliers grow like q·‖slack‖ when τ is beyond reach, so DAQP's point is off by up
    to ~1e-6 there and jumps by that much when τ changes in its last bit. The polish takes
    the variables the solver put at (within :data:`ACTIVE_TOL` of) a bound, solves that
    active set exactly (:func:`gibcosim.thrust.box_qp.polished_point` around
    :func:`~gibcosim.thrust.box_qp.active_set_point`, the solve the exported FMU uses)
    and checks primal and dual feasibility to :data:`KKT_TOL`; if the check fails, the
    optimum comes from the enumeration of all 3^m active sets
    (:func:`gibcosim.thrust.box_qp.enumerated_qp`, the exported FMU's law).
    """

    #: Distance to a bound (normalised thrust) within which the solver's variable counts as
    #: at the bound; the KKT check catches a wrong guess.
    ACTIVE_TOL = 1e-5
    #: Largest primal and relative dual infeasibility of an accepted active set.
    KKT_TOL = 1e-12
    #: Largest difference (normalised thrust) of the solver's point from the exact one
    #: for which the solver's point is kept (rounding: measured ≤ 4.4e-16 where the
    #: demand is attainable).
    KEEP_TOL = 1e-14

    def __init__(self, qp: QPAllocator) -> None:
        from gibcosim.thrust.box_qp import polished_point

        m = qp.m
        self._qp = qp
        self._un, self._tn = np.zeros(m), np.zeros(3)
        self._inv_q = np.array([1.0 / qp.slack_weight])
        self._u, self._ok = np.zeros(m), np.zeros(1)
        self._fun = polished_point(qp._Bn, self.ACTIVE_TOL, self.KKT_TOL, self.KEEP_TOL)
        # zero copy, as for the solver: these arrays are only ever modified in place
        self._buffer, self._eval = self._fun.buffer()
        args = (self._un, qp._lbx[:m], qp._ubx[:m], qp._w_cols, self._tn, self._inv_q)
        for i, arr in enumerate(args):
            self._buffer.set_arg(i, memoryview(arr))
        self._buffer.set_res(0, memoryview(self._u))
        self._buffer.set_res(1, memoryview(self._ok))
        self._enumerated: Any = None
        #: steps sent to the enumeration (a diagnostic: the solver's active set was wrong)
        self.enumerated = 0

    def polish(self, un: np.ndarray, tn: np.ndarray) -> np.ndarray:
        """The exact optimum û for the bounds in the allocator's buffers and τ̂ = ``tn``,
        from the solver's answer ``un`` (already clipped into the box)."""
        self._un[:] = un
        self._tn[:] = tn
        self._eval()
        if self._ok[0]:
            return self._u.copy()
        m = self._qp.m
        return np.minimum(np.maximum(self.enumerate(tn), self._qp._lbx[:m]), self._qp._ubx[:m])

    def enumerate(self, tn: np.ndarray) -> np.ndarray:
        """The optimum by enumeration of every active set (slow; the fallback)."""
        from gibcosim.thrust.box_qp import enumerated_qp

        if self._enumerated is None:
            self._enumerated = enumerated_qp(self._qp._Bn)
        qp, m = self._qp, self._qp.m
        self.enumerated += 1
        return np.asarray(self._enumerated(qp._lbx[:m], qp._ubx[:m], qp._w_cols, tn, self._inv_q[0])).ravel()


def available_qp_solvers(
        candidates: Sequence[str] = ("daqp", "qpoases", "osqp", "highs", "proxqp", "qrqp")) -> list[str]:
    """CasADi conic plugins among ``candidates`` that load in this installation."""
    import casadi as ca

    H = ca.DM.eye(2).sparsity()
    A = ca.DM.ones(1, 2).sparsity()
    ok = []
    for name in candidates:
        try:
            ca.conic("probe", name, {"h": H, "a": A}, dict(SOLVER_OPTIONS.get(name, {})))
        except RuntimeError:
            continue
        ok.append(name)
    return ok
