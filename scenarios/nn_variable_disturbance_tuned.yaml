name: nn_variable_disturbance_tuned
description: >-
  RBF-NN adaptive backstepping, same network as nn_variable_disturbance.yaml, gains re-derived
  (docs/nn_derivation.md): per DOF M s^2 + (D_ii + K2) s + (1 + K1 K2) = M (s + omega)^2
  with omega = 0.1 rad/s, zeta = 1, i.e. K2 = 2 zeta omega M_ii - D_ii, K1 = (omega^2 M_ii - 1)/K2.
  Time-varying disturbance (Gauss-Markov, paper §5).
time: {start: 0.0, stop: 300.0, step: 0.1}
seed: 7
units:
  vessel: {fmu: ../fmus/vessel.fmu, parameters: {x0: 10, y0: 10, psi0: 10 deg}}
  disturbance:
    fmu: ../fmus/gauss_markov.fmu
    # as scenarios/variable_disturbance.yaml (q = white-noise intensity per channel; the
    # FMU's seed is derived from the scenario seed when not given)
    parameters: {T_X: 1000, T_Y: 1000, T_N: 1000, Psi_X: 1000, Psi_Y: 1000, Psi_N: 1000, q_X: 1, q_Y: 1, q_N: 1}
  controller:
    type: nn_backstepping
    parameters:
      K1: [0.05248, 0.05983, 0.11345]
      K2: [1.0122e6, 1.3843e6, 3.3014e8]
      gamma: 0.1
      sigma: [2.13, 2.13, 0.302]
      nodes: 3
      widths: 1.0
      prefactor: true
      normalize: false
      theta0: [0.0, 1.0]
      adaptation_sign: corrected
      integrator: exact
      # grid: default = the paper's 8 intervals + the 9th for alpha1_dot_r [-1e-5, 6.4e-4]
      # seed: filled in by the loader from the top-level seed
connections:
  - {from: vessel, to: controller}        # every output of vessel to the same-named input of controller
  - {from: controller.tau_X, to: vessel.tau_X}
  - {from: controller.tau_Y, to: vessel.tau_Y}
  - {from: controller.tau_N, to: vessel.tau_N}
  - {from: disturbance, to: vessel}       # Delta_X/Y/N by name
  - {from: vessel.psi, to: disturbance.psi}
setpoint: {x: 0, y: 0, psi: 0 deg}
record: ["vessel.*", "controller.*", "disturbance.*"]
metrics: {plant: vessel, controller: controller, settle_band: {x: 0.1, y: 0.1, psi: 0.5 deg}, after: 80}
