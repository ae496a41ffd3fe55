"""Time-varying disturbance (paper §5): first-order Gauss–Markov bias, earth-fixed.

    ḃ = −T⁻¹ b + Ψ n,     Δ = Rᵀ(ψ) b,     T = diag(T_X, T_Y, T_N), Ψ = diag(Psi_X, ...)

n is zero-mean Gaussian white noise of intensity q_i per channel (E[n_i(t) n_i(s)] =
q_i δ(t − s)). The bias is discretised *exactly* (Ornstein–Uhlenbeck) on the grid
t_k = k · noise_step aligned to absolute time:

    b_k = e^{−δ/T} b_{k−1} + sqrt(Ψ² q T / 2 · (1 − e^{−2δ/T})) · ξ_k,   ξ_k ~ N(0, 1)

and held between grid points, so its statistics (stationary variance Ψ² q T / 2) do not
depend on δ, and the series does not depend on the macro step. See
docs/disturbance_models.md.
"""

from __future__ import annotations

import casadi as ca

from gibcosim.export.model import Model


def build_model() -> Model:
    """Build the Gauss–Markov disturbance model.

    Returns
    -------
    Model
        Model ``gauss_markov``: input psi; outputs Delta_X, Delta_Y, Delta_N, b_X, b_Y,
        b_N; parameters noise_step, seed, T_*, Psi_*, q_*, b0_* (* = X, Y, N).
    """
    m = Model("gauss_markov",
              description="Gauss-Markov bias b' = -b/T + Psi n (earth frame, exact "
                          "discretisation), Delta = R(psi)^T b")
    m.sampling(step=0.05, seed=0)
    psi = m.input("psi", unit="rad", description="vessel heading")
    channels = (("X", "N", "N2/s", "force, north"), ("Y", "N", "N2/s", "force, east"),
                ("N", "N.m", "N2.m2/s", "yaw moment"))
    b = {}
    for ax, unit, q_unit, what in channels:
        t_c = m.parameter(f"T_{ax}", 1000.0, unit="s", description=f"time constant, {what}")
        gain = m.parameter(f"Psi_{ax}", 1000.0, unit="1", description=f"noise gain, {what}")
        q = m.parameter(f"q_{ax}", 1.0, unit=q_unit,
                        description=f"white-noise intensity (PSD) of n, {what}")
        b[ax] = m.discrete_state(f"b_{ax}", unit=unit, start=0.0, start_param=f"b0_{ax}",
                                 description=f"bias, {what}")
        xi = m.gaussian_noise(f"xi_{ax}")
        decay = ca.exp(-m.interval / t_c)
        # -expm1(-2δ/T) = 1 - e^{-2δ/T} without cancellation for δ << T.
        sigma = ca.sqrt(gain**2 * q * t_c / 2 * -ca.expm1(-2 * m.interval / t_c))
        m.update(b[ax], decay * b[ax] + sigma * xi)
    c, s = ca.cos(psi), ca.sin(psi)
    m.output("Delta_X", c * b["X"] + s * b["Y"], unit="N",
             description="disturbance surge force (body frame)")
    m.output("Delta_Y", -s * b["X"] + c * b["Y"], unit="N",
             description="disturbance sway force (body frame)")
    m.output("Delta_N", b["N"], unit="N.m", description="disturbance yaw moment")
    for ax, unit, _, what in channels:
        m.output(f"b_{ax}", b[ax], unit=unit, description=f"bias (earth frame), {what}")
    return m
