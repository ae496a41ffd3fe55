"""The RBF-NN backstepping law of :class:`gibcosim.control.nn_backstepping.NNBackstepping`
as a CasADi step map.

State of :func:`nn_maps`: d = [θ̂ (3 × l, row-major as in the numpy unit: θ̂₁ first),
‖θ̂ᵢ‖ (3)]; of the FMU: the low-rank form, :func:`lowrank_layout`.

The basis S(Z) of a tensor grid is the Kronecker product of its 9 per-axis Gaussian
factor vectors, so it splits as S = P ⊗ Q: P of the first axes, Q of the last ones
(for 3⁹ nodes 81 and 243 values, :func:`split_axis`). With θ̂ᵢ read as the matrix Θᵢ
(rows of length len Q),

    θ̂ᵢᵀS = Pᵀ Θᵢ Q,       Θᵢ ← dᵢ Θᵢ + gᵢz₂ᵢ · P Qᵀ,

and S is never formed. Everything small -- the backstepping core, the factors, P and Q
(CasADi ``kron`` of the factors), the σ-modification coefficients, the anti-windup
flags -- is CasADi; the two passes over θ̂ (19 683 × 3 values) are the hand-written C
kernel ``kron_kernel.c``, called from the CasADi expressions as external functions
(:func:`gibcosim.export.stepmap.load_externals` builds it for evaluation in Python; the
FMU compiles the same file beside the generated code). :func:`nn_maps` is the law's
definition (tested against the numpy unit).

The FMU keeps θ̂ in a *low-rank-buffered* form (:func:`nn_lowrank_maps`): the update is
rank 1 in the matrix view, so each block is θ̂ᵢ = sᵢ (Bᵢ + Σ_{r<n} c_{ir} P_{ir} Q_{ir}ᵀ)
with a dense base B, a scale s and a buffer of up to R past factor pairs, folded into B
in one pass when full. A step then reads B once (for the output) instead of twice and
writes it once per R steps; the algebra is the same, only the rounding order differs
(see the kernel's comment). Its discrete update is the kernel's ``gibcosim_lr_update``,
in place, and gets the step's outputs from the wrapper (the output pass's θ̂ᵢᵀS gives
BᵢᵀS for the norms): ``gibcosim_lr_prep`` (:func:`_lowrank_prep`, the CasADi part)
followed by the kernel's update of the buffers.

FMU parameters: ``K1``, ``K2``, ``M_nominal`` (core), ``gamma[1..3]``, ``sigma[1..3]``.
Baked in (they fix the structure or the start): the grid centres, widths, prefactor and
normalisation (the basis), the adaptation sign and integrator, and θ̂(0) as drawn by the
configured unit from its seed.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np

from gibcosim.control.laws.backstepping import (
    N_CORE_PARAMETERS,
    backstepping_interface,
    core_function,
    hold_flags,
    sigma_mod,
)
from gibcosim.control.laws.common import add_vector_parameter
from gibcosim.control.nn_backstepping import NNBackstepping
from gibcosim.control.rbf import GaussianGrid
from gibcosim.errors import InvalidInputError
from gibcosim.export.stepmap import REASSOCIATE, StepMapModel, load_externals

#: The hand-written C of the two passes over θ̂ (see its header comment).
KERNEL_SOURCE = Path(__file__).resolve().parent / "kron_kernel.c"
#: C names of the FMU's discrete update and of the generated CasADi part it calls.
UPDATE_SYMBOL = "gibcosim_lr_update"
PREP_SYMBOL = "gibcosim_lr_prep"
#: Factor pairs buffered per block in the FMU's low-rank form (R): chosen by measurement,
#: see docs/controllers_as_fmus.md (Cost).
LOWRANK_RANK = 16
#: Order of the low-rank state's parts after B (3 values each, or 3·R·… for the buffers);
#: mirrors the layout in kron_kernel.c.
_LOWRANK_SCALARS = ("norms", "s", "n", "bb", "be", "ee", "shared")


def split_axis(nodes: tuple[int, ...]) -> int:
    """First axis of Q in S = P ⊗ Q: Q is the shortest tail of axes with len Q ≥ √l.

    Long rows (len Q) make long inner loops in the kernel; for 3⁹ nodes P has 81 and Q
    243 values.
    """
    l = math.prod(nodes)
    k = len(nodes) - 1
    while k > 0 and math.prod(nodes[k:]) ** 2 < l:
        k -= 1
    return k


def _kron(factors: list[ca.SX | ca.MX]) -> ca.SX | ca.MX:
    """f₀ ⊗ f₁ ⊗ … (input 0 slowest, as numpy's ``kron``); [1] for no factors."""
    if not factors:
        return ca.DM.ones(1)
    out = factors[-1]
    for f in reversed(factors[:-1]):
        out = ca.kron(f, out)
    return out


def basis_factors(grid: GaussianGrid, Z: ca.SX | ca.MX, split: int) -> tuple[ca.SX | ca.MX, ca.SX | ca.MX]:
    """(P, Q) with S(Z) = P ⊗ Q, in the numpy evaluation's order of operations for the
    factors (the prefactor folded into the last axis's factor)."""
    zbar = Z * ca.DM(grid._scale) + ca.DM(grid._shift)
    factors = []
    for k, centres in enumerate(grid.axes):
        f = zbar[k] - ca.DM(centres)
        factors.append(ca.exp((f * f) * grid._neg_inv_2h2))
    factors[-1] = factors[-1] * grid.prefactor
    return _kron(factors[:split]), _kron(factors[split:])


def _kernel_sources(unit: NNBackstepping, fmu: bool, rank: int | None = None) -> dict[str, str]:
    """``kron_kernel.c`` and its configuration header for the unit's grid (with ``rank``:
    the low-rank form with R = rank; ``fmu``: also its FMU update)."""
    nodes = unit.approximator.grids[0].nodes
    split = split_axis(nodes)
    lines = ["/* Generated by gibcosim.control.laws.nn: sizes of the unit's grid. */",
             "#define KK_NB 3",
             f"#define KK_LP {math.prod(nodes[:split])}",
             f"#define KK_LQ {math.prod(nodes[split:])}"]
    if rank is not None:
        lines.append(f"#define KK_R {int(rank)}")
        if fmu:
            lines += [f"#define KK_PREP {PREP_SYMBOL}", f"#define KK_UPDATE {UPDATE_SYMBOL}"]
    return {"kron_kernel.c": KERNEL_SOURCE.read_text(),
            "kron_kernel_config.h": "\n".join(lines) + "\n"}


def _update_coefficients(unit: NNBackstepping, u: ca.MX, p: ca.MX, h: ca.MX, z2: ca.MX,
                         tau: ca.MX) -> tuple[ca.MX, ca.MX]:
    """dᵢ and gᵢz₂ᵢ of θ̂ᵢ ← dᵢθ̂ᵢ + gᵢz₂ᵢS (σ-modification; with anti-windup z₂ᵢ = 0
    while DOF i is held, which needs this step's commanded force ``tau``)."""
    approx = unit.approximator
    gamma, sigma = p[N_CORE_PARAMETERS:N_CORE_PARAMETERS + 3], p[N_CORE_PARAMETERS + 3:]
    dd, gg = sigma_mod(gamma, sigma, h, approx.sign, approx.integrator)
    z2_eff = z2
    if unit.anti_windup:
        hold = hold_flags(tau, u[9:12])
        z2_eff = ca.vertcat(*[ca.if_else(hold[k], 0.0, z2[k]) for k in range(3)])
    return dd, gg * z2_eff


def _stacked_factors(unit: NNBackstepping, Z: ca.MX) -> tuple[ca.MX, ca.MX]:
    """P and Q of each output's grid, stacked in output order (3 blocks each).

    Built as scalar (SX) expressions, called from the MX graph: the same products in the
    same order as MX ``kron``, but generated as straight-line C rather than matrix calls
    (several µs less per evaluation)."""
    approx = unit.approximator
    split = split_axis(approx.grids[0].nodes)
    z = ca.SX.sym("Z", Z.numel())
    pq = [ca.Function("nn_basis_factors", [z], list(basis_factors(g, z, split)))(Z)
          for g in approx.grids]
    return (ca.vertcat(*[pq[approx.output_grid[i]][0] for i in range(3)]),
            ca.vertcat(*[pq[approx.output_grid[i]][1] for i in range(3)]))


def nn_maps(unit: NNBackstepping) -> tuple[ca.Function, ca.Function, ca.Function]:
    """``out(u, d, p)``, ``step(u, d, p, h)`` and ``start(p)`` of a configured NN unit.

    The state is d = [θ̂ (3l, row-major), ‖θ̂ᵢ‖ (3)]: the norms are outputs that depend
    on the state only, so the step computes them (in its pass over θ̂) instead of every
    output call. Builds the kernel library on first use (needs a C compiler).
    """
    approx = unit.approximator
    nu = 12 if unit.anti_windup else 9
    l = approx.grids[0].size
    kron_out, kron_step = load_externals(("gibcosim_kron_out", "gibcosim_kron_step"),
                                         _kernel_sources(unit, fmu=False))
    u, d, p, h = ca.MX.sym("u", nu), ca.MX.sym("d", 3 * l + 3), \
        ca.MX.sym("p", N_CORE_PARAMETERS + 6), ca.MX.sym("h")
    Z, z2, tau0, diag = core_function()(u[:9], p[:N_CORE_PARAMETERS])
    P, Q = _stacked_factors(unit, Z)
    nn = kron_out(P, Q, d[:3 * l])
    y = ca.vertcat(tau0 + nn, nn, diag, d[3 * l:])
    theta_next, norms = kron_step(P, Q, d[:3 * l],
                                  *_update_coefficients(unit, u, p, h, z2, tau0 + nn))
    theta0 = np.asarray(approx.theta, dtype=float)
    start = ca.DM(np.concatenate([theta0.ravel(), np.sqrt(np.einsum("ij,ij->i", theta0, theta0))]))
    return (ca.Function("nn_law_output", [u, d, p], [y], ["u", "d", "p"], ["y"]),
            ca.Function("nn_law_step", [u, d, p, h], [ca.vertcat(theta_next, norms)],
                        ["u", "d", "p", "h"], ["d_next"]),
            ca.Function("nn_law_start", [p], [start], ["p"], ["d0"]))


def lowrank_layout(unit: NNBackstepping, rank: int) -> dict[str, slice]:
    """Where each part of the low-rank state lies in d (as in ``kron_kernel.c``): ``B``
    (3·l, row-major per block), ``norms``, ``s``, ``n``, ``bb``, ``be``, ``ee``, ``shared``
    (3 each),
    ``c`` (3·R), ``P`` (3·R·len P), ``Q`` (3·R·len Q)."""
    nodes = unit.approximator.grids[0].nodes
    split = split_axis(nodes)
    lp, lq = math.prod(nodes[:split]), math.prod(nodes[split:])
    sizes = [("B", 3 * lp * lq)] + [(name, 3) for name in _LOWRANK_SCALARS] \
        + [("c", 3 * rank), ("P", 3 * rank * lp), ("Q", 3 * rank * lq)]
    layout, start = {}, 0
    for name, n in sizes:
        layout[name] = slice(start, start + n)
        start += n
    return layout


def lowrank_theta(unit: NNBackstepping, d: np.ndarray, rank: int) -> np.ndarray:
    """θ̂ (3 × l, as the numpy unit's) from a low-rank state ``d``: sᵢ (Bᵢ + Σ cᵣ Pᵣ ⊗ Qᵣ).

    For tests and inspection (e.g. of a serialized FMU state); not used by the law.
    """
    lay = lowrank_layout(unit, rank)
    d = np.asarray(d, dtype=float).ravel()
    lp = (lay["P"].stop - lay["P"].start) // (3 * rank)
    lq = (lay["Q"].stop - lay["Q"].start) // (3 * rank)
    B = d[lay["B"]].reshape(3, lp, lq)
    c = d[lay["c"]].reshape(3, rank)
    P = d[lay["P"]].reshape(3, rank, lp)
    Q = d[lay["Q"]].reshape(3, rank, lq)
    theta = np.empty((3, lp * lq))
    for i in range(3):
        n = int(d[lay["n"]][i])
        E = np.einsum("r,ra,rb->ab", c[i, :n], P[i, :n], Q[i, :n])
        theta[i] = (d[lay["s"]][i] * (B[i] + E)).ravel()
    return theta


def nn_lowrank_maps(unit: NNBackstepping, rank: int = LOWRANK_RANK
                    ) -> tuple[ca.Function, ca.Function, ca.Function]:
    """``out``, ``step``, ``start`` of the law on the low-rank state (:func:`lowrank_layout`).

    The same law as :func:`nn_maps` (same inputs, outputs, parameters) with θ̂ held as
    sᵢ (Bᵢ + Σ_{r<n} cᵣ Pᵣ ⊗ Qᵣ), R = ``rank`` pairs buffered per block; ``start``
    has B = θ̂(0), s = 1 and an empty buffer. Differs from :func:`nn_maps` by rounding.
    """
    if isinstance(rank, bool) or not isinstance(rank, int) or rank < 1:
        raise InvalidInputError(f"unit '{unit.name}': low-rank buffer size must be an integer "
                                f">= 1, got {rank!r}")
    approx = unit.approximator
    nu = 12 if unit.anti_windup else 9
    lay = lowrank_layout(unit, rank)
    nd = lay["Q"].stop
    lr_out, lr_step = load_externals(("gibcosim_lr_out", "gibcosim_lr_step"),
                                     _kernel_sources(unit, fmu=False, rank=rank))
    u, d, p, h = ca.MX.sym("u", nu), ca.MX.sym("d", nd), \
        ca.MX.sym("p", N_CORE_PARAMETERS + 6), ca.MX.sym("h")
    Z, z2, tau0, diag = core_function()(u[:9], p[:N_CORE_PARAMETERS])
    P, Q = _stacked_factors(unit, Z)
    nn = lr_out(P, Q, d)
    norms = d[lay["norms"]]
    y = ca.vertcat(tau0 + nn, nn, diag, norms)
    d_next = lr_step(P, Q, d, *_update_coefficients(unit, u, p, h, z2, tau0 + nn), nn)
    theta0 = np.asarray(approx.theta, dtype=float)
    d0 = np.zeros(nd)
    d0[lay["B"]] = theta0.ravel()
    sq = np.einsum("ij,ij->i", theta0, theta0)
    d0[lay["norms"]], d0[lay["s"]], d0[lay["bb"]] = np.sqrt(sq), 1.0, sq
    return (ca.Function("nn_lowrank_output", [u, d, p], [y], ["u", "d", "p"], ["y"]),
            ca.Function("nn_lowrank_step", [u, d, p, h], [d_next], ["u", "d", "p", "h"],
                        ["d_next"]),
            ca.Function("nn_lowrank_start", [p], [ca.DM(d0)], ["p"], ["d0"]))


def _lowrank_prep(unit: NNBackstepping, nd: int, ny: int) -> ca.Function:
    """``prep(u, d, p, h, y) -> [P (3 blocks), Q (3 blocks), dᵢ, gᵢz₂ᵢ, θ̂ᵢᵀS]`` (3 each):
    the CasADi part of the FMU's update; ``y`` is the step's output (from the wrapper),
    whose τ gives the anti-windup flags and whose nn outputs (y[3:6]) are θ̂ᵢᵀS."""
    nu = 12 if unit.anti_windup else 9
    u, d, p, h, y = ca.MX.sym("u", nu), ca.MX.sym("d", nd), \
        ca.MX.sym("p", N_CORE_PARAMETERS + 6), ca.MX.sym("h"), ca.MX.sym("y", ny)
    Z, z2, _, _ = core_function()(u[:9], p[:N_CORE_PARAMETERS])
    P, Q = _stacked_factors(unit, Z)
    dd, gz = _update_coefficients(unit, u, p, h, z2, y[:3])
    return ca.Function("nn_lowrank_prep", [u, d, p, h, y], [ca.vertcat(P, Q, dd, gz, y[3:6])],
                       ["u", "d", "p", "h", "y"], ["r"])


def nn_model(unit: NNBackstepping, model_name: str, sample_period: float,
             rank: int = LOWRANK_RANK) -> StepMapModel:
    """The step-map model of a configured NN backstepping unit (θ̂(0) baked in), with θ̂
    in the low-rank form of :func:`nn_lowrank_maps` (R = ``rank``)."""
    if unit.approximator is None:
        raise InvalidInputError(f"unit '{unit.name}': nn: false (plain backstepping) has no "
                                "FMU exporter; export a unit with the network")
    model = backstepping_interface(unit, model_name, sample_period,
                                   "RBF-NN adaptive backstepping DP controller, gibcosim")
    add_vector_parameter(model, unit.name, "gamma", unit.approximator.gamma,
                         description="adaptation gain per output")
    add_vector_parameter(model, unit.name, "sigma", unit.approximator.sigma,
                         description="sigma-modification per output")
    out, step, start = nn_lowrank_maps(unit, rank)
    lay = lowrank_layout(unit, rank)
    model.states_block("theta_base", unit.approximator.theta.size)
    for i in (1, 2, 3):
        model.state(f"theta_norm_{i}")
    for name in _LOWRANK_SCALARS[1:]:
        model.states_block(f"theta_{name}", 3)
    for name in ("c", "P", "Q"):
        model.states_block(f"theta_buffer_{name}", lay[name].stop - lay[name].start)
    model.define(output=out, step=step, start=start)
    model.extra_maps = {PREP_SYMBOL: _lowrank_prep(unit, lay["Q"].stop, len(model.outputs))}
    model.extra_sources = _kernel_sources(unit, fmu=True, rank=rank)
    model.update_symbol = UPDATE_SYMBOL
    model.update_needs_output = True
    model.update_in_place = True
    model.extra_cflags = REASSOCIATE  # the kernel's short final sums vectorise
    return model
