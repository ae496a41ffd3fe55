"""Irregular long-crested sea state: elevation, first-order motion and second-order drift.

Spectrum (JONSWAP, DNV-RP-C205 §3.5.5; Pierson–Moskowitz for γ = 1), ω_p = 2π/Tp:

    S(ω) = A_γ · 5/16 · Hs² ω_p⁴ ω⁻⁵ exp(−5/4 (ω/ω_p)⁻⁴) · γ^exp(−(ω − ω_p)² / (2 σ² ω_p²))
    A_γ = 1 − 0.287 ln γ,   σ = 0.07 (ω ≤ ω_p), 0.09 (ω > ω_p)

Realisation: N components on [ω_lo, ω_hi] = [omega_lo·ω_p, omega_hi·ω_p] in equal bands
of width Δω, ω_j = ω_lo + (j + u_j)Δω (u_j uniform: no repetition period), amplitude
A_j = sqrt(2 S(ω_j) Δω), uniform random phase φ_j, deep-water wave number k_j = ω_j²/g,
waves travelling towards ``direction`` β (from north towards east):

    θ_j = ω_j t − k_j (x cos β + y sin β) + φ_j,     ζ = r(t) Σ A_j cos θ_j

r(t) is a half-cosine ramp over ``ramp_time``. The phases and band offsets are drawn once
from the FMU's seeded generator (φ_j = angle, u_j = exp(−|ξ|²/2) of a standard normal
pair ξ, both exactly uniform and independent) at the first point of the sampling grid
(t = noise_step); before it the sea is flat (the ramp is ~1e-5 there). Time is the state
``clock`` (ċ = 1, start ``t0``), so ζ(t) depends on absolute time only, not on the macro
step.

First-order wave-frequency motion (a rigid box of length L and beam B follows the
horizontal orbital motion of the water, averaged over its length and beam; relative
direction β_r = β − ψ, a = k cos β_r, b = k sin β_r):

    surge ξ_1 = Σ A_j cos β_r sinc(a L/2) sin θ_j,    sway ξ_2 = Σ A_j sin β_r sinc(b B/2) sin θ_j
    yaw   ψ_WF = −Σ A_j sin β_r sinc(b B/2) · 6/L · (sin q − q cos q)/q² · cos θ_j,  q = a L/2

(yaw = least-squares rotation of the sway displacement along the hull). η_WF = [R(ψ)
[ξ_1, ξ_2], ψ_WF] in the earth frame; ν_WF its body-frame rate (Σ ω_j ... cos θ_j).

Second-order drift (Newman's approximation with the geometric mean of the diagonal
quadratic transfer functions = the squared envelope, mean + difference frequencies only):

    E(t) = r² |Σ A_j R_j e^{iθ_j}|²,    R_j² = 1 − exp(−2 k_j T)
    Δ_X = ½ ρ g B cos β_r |cos β_r| E,   Δ_Y = ½ ρ g L sin β_r |sin β_r| E,
    Δ_N = Δ_Y · (L/8) cos β_r

(mean drift of a wall of draft T: ½ ρ g A² R² per unit length, R² the reflected energy
fraction; the moment arm is an assumption). See docs/sea_state.md.
"""

from __future__ import annotations

import math

import casadi as ca

from _random_phases import random_phases
from gibcosim.export.model import Model

#: Number of wave components.
N_COMPONENTS = 100
GRAVITY = 9.81
#: Sea-water density (kg/m³; a constant: the exporter has no density unit).
RHO_WATER = 1025.0


def jonswap(omega: ca.SX, hs: ca.SX, tp: ca.SX, gamma: ca.SX) -> ca.SX:
    """JONSWAP spectral density S(ω) (m²·s/rad), DNV-RP-C205 form (PM for γ = 1)."""
    wp = 2 * math.pi / tp
    sigma = ca.if_else(omega <= wp, 0.07, 0.09)
    peak = gamma ** ca.exp(-((omega - wp) ** 2) / (2 * sigma**2 * wp**2))
    return ((1 - 0.287 * ca.log(gamma)) * 5.0 / 16.0 * hs**2 * wp**4 * omega**-5
            * ca.exp(-1.25 * (omega / wp) ** -4) * peak)


def sinc(q: ca.SX) -> ca.SX:
    """sin(q)/q, with its Taylor series near 0 (no 0/0 in beam or head seas)."""
    small = ca.fabs(q) < 1e-4
    q_safe = ca.if_else(small, 1.0, q)
    return ca.if_else(small, 1 - q**2 / 6, ca.sin(q_safe) / q_safe)


def yaw_factor(q: ca.SX) -> ca.SX:
    """(sin q − q cos q)/q², with its Taylor series q/3 − q³/30 for small q."""
    small = ca.fabs(q) < 1e-2
    q_safe = ca.if_else(small, 1.0, q)
    exact = (ca.sin(q_safe) - q_safe * ca.cos(q_safe)) / q_safe**2
    return ca.if_else(small, q / 3 - q**3 / 30, exact)


def build_model() -> Model:
    """Build the sea-state model (see module docstring).

    Returns
    -------
    Model
        Model ``waves``: inputs x, y, psi; outputs zeta, x_WF, y_WF, psi_WF, u_WF, v_WF,
        r_WF, Delta_X, Delta_Y, Delta_N; parameters Hs, Tp, gamma, direction, ramp_time,
        omega_lo, omega_hi, L, B, T, t0, noise_step, seed.
    """
    m = Model("waves", description="JONSWAP sea state: elevation, first-order wave motion "
                                    "and second-order drift loads (long-crested)")
    m.sampling(step=0.1, seed=0)
    x = m.input("x", unit="m", description="vessel north position")
    y = m.input("y", unit="m", description="vessel east position")
    psi = m.input("psi", unit="rad", description="vessel heading")
    hs = m.parameter("Hs", 3.0, unit="m", description="significant wave height", minimum=0.0)
    tp = m.parameter("Tp", 10.0, unit="s", description="peak period", minimum=0.0)
    gamma = m.parameter("gamma", 3.3, unit="1", description="JONSWAP peak enhancement "
                                                            "(1 = Pierson-Moskowitz)", minimum=1.0)
    beta = m.parameter("direction", 0.0, unit="rad",
                       description="direction the waves travel towards, from north "
                                   "towards east")
    ramp_time = m.parameter("ramp_time", 20.0, unit="s", description="half-cosine ramp-up")
    w_lo = m.parameter("omega_lo", 0.6, unit="1", description="lowest frequency / omega_p")
    w_hi = m.parameter("omega_hi", 4.0, unit="1", description="highest frequency / omega_p")
    length = m.parameter("L", 76.2, unit="m", description="hull length", minimum=0.0)
    beam = m.parameter("B", 18.8, unit="m", description="hull beam", minimum=0.0)
    draft = m.parameter("T", 6.0, unit="m", description="hull draft", minimum=0.0)
    clock = m.state("clock", unit="s", start_param="t0",
                    description="absolute time (set t0 to the start time if it is not 0)")
    m.ode(clock, 1.0)
    phases = random_phases(m, N_COMPONENTS)

    wp = 2 * math.pi / tp
    d_omega = (w_hi - w_lo) * wp / N_COMPONENTS
    ramp = ca.if_else(clock < ramp_time, 0.5 * (1 - ca.cos(math.pi * clock / ramp_time)), 1.0)
    beta_r = beta - psi
    cb, sb = ca.cos(beta_r), ca.sin(beta_r)
    travel = x * ca.cos(beta) + y * ca.sin(beta)
    zeta = surge = sway = yaw = du = dv = dr = env_c = env_s = 0
    for j, (cos_phi, sin_phi, offset) in enumerate(phases):
        omega = w_lo * wp + (j + offset) * d_omega
        k = omega**2 / GRAVITY
        amp = ramp * ca.sqrt(2 * jonswap(omega, hs, tp, gamma) * d_omega)
        arg = omega * clock - k * travel
        # cos θ, sin θ with θ = arg + φ
        cos_t = ca.cos(arg) * cos_phi - ca.sin(arg) * sin_phi
        sin_t = ca.sin(arg) * cos_phi + ca.cos(arg) * sin_phi
        zeta += amp * cos_t
        a_surge = amp * cb * sinc(k * cb * length / 2)
        a_sway = amp * sb * sinc(k * sb * beam / 2)
        a_yaw = -a_sway * 6 / length * yaw_factor(k * cb * length / 2)
        surge += a_surge * sin_t
        sway += a_sway * sin_t
        yaw += a_yaw * cos_t
        du += a_surge * omega * cos_t
        dv += a_sway * omega * cos_t
        dr -= a_yaw * omega * sin_t
        reflect = ca.sqrt(1 - ca.exp(-2 * k * draft))
        env_c += amp * reflect * cos_t
        env_s += amp * reflect * sin_t
    envelope = env_c**2 + env_s**2
    drift_y = 0.5 * RHO_WATER * GRAVITY * length * sb * ca.fabs(sb) * envelope
    m.output("zeta", zeta, unit="m", description="wave elevation at the vessel origin")
    m.output("x_WF", ca.cos(psi) * surge - ca.sin(psi) * sway, unit="m",
             description="wave-frequency motion, north")
    m.output("y_WF", ca.sin(psi) * surge + ca.cos(psi) * sway, unit="m",
             description="wave-frequency motion, east")
    m.output("psi_WF", yaw, unit="rad", description="wave-frequency yaw")
    m.output("u_WF", du, unit="m/s", description="wave-frequency surge velocity (body)")
    m.output("v_WF", dv, unit="m/s", description="wave-frequency sway velocity (body)")
    m.output("r_WF", dr, unit="rad/s", description="wave-frequency yaw rate")
    m.output("Delta_X", 0.5 * RHO_WATER * GRAVITY * beam * cb * ca.fabs(cb) * envelope, unit="N",
             description="second-order wave drift force, surge (body)")
    m.output("Delta_Y", drift_y, unit="N",
             description="second-order wave drift force, sway (body)")
    m.output("Delta_N", drift_y * length / 8 * cb, unit="N.m",
             description="second-order wave drift moment")
    return m
