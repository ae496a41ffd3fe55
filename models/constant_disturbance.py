"""Constant disturbance Δ (paper §5): body-fixed by default, earth-fixed on request.

    Δ = c                    if earth_fixed == 0 (the paper's case, psi has no effect)
    Δ = Rᵀ(ψ) c              if earth_fixed == 1 (c given in the earth frame; yaw as is)

The input ``psi`` exists in both cases so that this FMU and ``gauss_markov`` are drop-in
replacements of each other (same inputs, same outputs). See docs/disturbance_models.md.
"""

from __future__ import annotations

import casadi as ca

from gibcosim.export.model import Model


def build_model() -> Model:
    """Build the constant-disturbance model.

    Returns
    -------
    Model
        Model ``constant_disturbance``: input psi; outputs Delta_X, Delta_Y, Delta_N;
        parameters c_X, c_Y, c_N, earth_fixed.
    """
    m = Model("constant_disturbance",
              description="constant disturbance Delta (body frame, or earth frame rotated "
                          "into the body frame)")
    psi = m.input("psi", unit="rad", description="vessel heading (used if earth_fixed=1)")
    c_x = m.parameter("c_X", 1000.0, unit="N", description="disturbance force X")
    c_y = m.parameter("c_Y", 2000.0, unit="N", description="disturbance force Y")
    c_n = m.parameter("c_N", 1500.0, unit="N.m", description="disturbance yaw moment")
    earth = m.parameter("earth_fixed", 0.0, unit="1",
                        description="0: c is body-fixed (paper); 1: c is earth-fixed")
    body_x = ca.cos(psi) * c_x + ca.sin(psi) * c_y
    body_y = -ca.sin(psi) * c_x + ca.cos(psi) * c_y
    use_earth = earth > 0.5
    m.output("Delta_X", ca.if_else(use_earth, body_x, c_x), unit="N",
             description="disturbance surge force (body frame)")
    m.output("Delta_Y", ca.if_else(use_earth, body_y, c_y), unit="N",
             description="disturbance sway force (body frame)")
    m.output("Delta_N", c_n, unit="N.m", description="disturbance yaw moment")
    return m
