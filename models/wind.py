"""Wind: mean speed and direction plus gusts (NORSOK / Frøya spectrum), loads on the vessel.

Gusts along the mean direction, from the NORSOK N-003 (Frøya) spectrum at z = 10 m
(Fossen 2021, §10.1.2), f in Hz, U the 1-hour mean speed at 10 m:

    S(f) = 320 (U/10)² / (1 + x^n)^(5/(3n)),    x = 172 f (U/10)^(−3/4),    n = 0.468

(m²/s²/Hz). Realisation: N components in log-spaced bands [f_lo, f_hi], frequency drawn
uniformly in each band, amplitude sqrt(2 S(f_j) Δf_j), uniform random phase, drawn once
from the FMU's seeded generator at the first sampling-grid point (as ``waves``), ramp-up
over ``ramp_time``; time is the state ``clock``:

    V_w(t) = r(t) (U + Σ a_j cos(2π f_j t + φ_j))

Loads (Fossen 2021, §10.1.1, eq. 10.10–10.15 with the "general ship" coefficients), wind
blowing *towards* ``direction`` β_w (from north towards east), relative velocity
u_rw = u − V_w cos(β_w − ψ), v_rw = v − V_w sin(β_w − ψ), V_rw² = u_rw² + v_rw²,
angle of attack γ = −atan2(v_rw, u_rw):

    X = −½ ρ_a V_rw² c_x cos γ A_F,   Y = ½ ρ_a V_rw² c_y sin γ A_L,
    N = ½ ρ_a V_rw² c_n sin 2γ A_L L

See docs/sea_state.md.
"""

from __future__ import annotations

import math

import casadi as ca

from _random_phases import random_phases
from gibcosim.export.model import Model

#: Number of gust components.
N_COMPONENTS = 60
#: Air density (kg/m³; a constant: the exporter has no density unit).
RHO_AIR = 1.226


def norsok(f: ca.SX, mean_speed: ca.SX) -> ca.SX:
    """NORSOK (Frøya) gust spectrum S(f) at 10 m (m²/s² per Hz)."""
    n = 0.468
    x = 172 * f * (mean_speed / 10) ** -0.75
    return 320 * (mean_speed / 10) ** 2 / (1 + x**n) ** (5 / (3 * n))


def build_model() -> Model:
    """Build the wind model (see module docstring).

    Returns
    -------
    Model
        Model ``wind``: inputs psi, u, v; outputs V_w, Delta_X, Delta_Y, Delta_N;
        parameters U, direction, ramp_time, f_lo, f_hi, L, B, H_F, H_L, c_x, c_y, c_n, t0,
        noise_step, seed.
    """
    m = Model("wind", description="mean wind + NORSOK gusts, loads from wind coefficients")
    m.sampling(step=0.1, seed=0)
    psi = m.input("psi", unit="rad", description="vessel heading")
    u = m.input("u", unit="m/s", description="vessel surge velocity")
    v = m.input("v", unit="m/s", description="vessel sway velocity")
    mean = m.parameter("U", 10.0, unit="m/s", description="1-hour mean wind speed at 10 m",
                       minimum=0.0)
    beta = m.parameter("direction", 0.0, unit="rad",
                       description="direction the wind blows towards, from north towards east")
    ramp_time = m.parameter("ramp_time", 20.0, unit="s", description="half-cosine ramp-up")
    f_lo = m.parameter("f_lo", 1e-3, unit="1/s", description="lowest gust frequency (Hz)")
    f_hi = m.parameter("f_hi", 0.5, unit="1/s", description="highest gust frequency (Hz)")
    # Projected areas as length x mean height (the exporter has no area unit):
    # A_F = B H_F ≈ 200 m², A_L = L H_L ≈ 600 m² for the supply vessel.
    length = m.parameter("L", 76.2, unit="m", description="length overall")
    beam = m.parameter("B", 18.8, unit="m", description="beam")
    height_f = m.parameter("H_F", 10.6, unit="m", description="mean height of the frontal "
                                                             "wind area A_F = B H_F")
    height_l = m.parameter("H_L", 7.9, unit="m", description="mean height of the lateral "
                                                            "wind area A_L = L H_L")
    area_f = beam * height_f
    area_l = length * height_l
    c_x = m.parameter("c_x", 0.7, unit="1", description="surge wind coefficient")
    c_y = m.parameter("c_y", 0.8, unit="1", description="sway wind coefficient")
    c_n = m.parameter("c_n", 0.1, unit="1", description="yaw wind coefficient")
    clock = m.state("clock", unit="s", start_param="t0",
                    description="absolute time (set t0 to the start time if it is not 0)")
    m.ode(clock, 1.0)
    phases = random_phases(m, N_COMPONENTS)
    ramp = ca.if_else(clock < ramp_time, 0.5 * (1 - ca.cos(math.pi * clock / ramp_time)), 1.0)
    log_step = ca.log(f_hi / f_lo) / N_COMPONENTS
    gust = 0
    for j, (cos_phi, sin_phi, offset) in enumerate(phases):
        band_lo = f_lo * ca.exp(j * log_step)
        band_hi = f_lo * ca.exp((j + 1) * log_step)
        freq = band_lo + offset * (band_hi - band_lo)
        amp = ca.sqrt(2 * norsok(freq, mean) * (band_hi - band_lo))
        arg = 2 * math.pi * freq * clock
        gust += amp * (ca.cos(arg) * cos_phi - ca.sin(arg) * sin_phi)
    speed = ramp * (mean + gust)
    u_rw = u - speed * ca.cos(beta - psi)
    v_rw = v - speed * ca.sin(beta - psi)
    pressure = 0.5 * RHO_AIR * (u_rw**2 + v_rw**2)
    attack = -ca.atan2(v_rw, u_rw)
    m.output("V_w", speed, unit="m/s", description="wind speed (mean + gust) at 10 m")
    m.output("Delta_X", -pressure * c_x * ca.cos(attack) * area_f, unit="N",
             description="wind force, surge (body)")
    m.output("Delta_Y", pressure * c_y * ca.sin(attack) * area_l, unit="N",
             description="wind force, sway (body)")
    m.output("Delta_N", pressure * c_n * ca.sin(2 * attack) * area_l * length, unit="N.m",
             description="wind moment, yaw")
    return m
