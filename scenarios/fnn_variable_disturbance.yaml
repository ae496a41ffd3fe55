# Adaptive neuro-fuzzy (ANFIS) backstepping, cold start, Gauss-Markov disturbance (T = Psi = 1000, q = 1).
# Plant, disturbance, set-point and metrics as scenarios/variable_disturbance.yaml; see docs/fnn_controller.md.
name: fnn_variable_disturbance
description: Adaptive neuro-fuzzy (ANFIS) backstepping, cold start, Gauss-Markov disturbance (T = Psi = 1000, q = 1)
time: {start: 0.0, stop: 300.0, step: 0.1}
seed: 7
units:
  vessel:
    fmu: ../fmus/vessel.fmu
    parameters: {x0: 10, y0: 10, psi0: 10 deg}
  disturbance:
    fmu: ../fmus/gauss_markov.fmu
    # as scenarios/variable_disturbance.yaml (q = white-noise intensity per channel; the
    # FMU's seed is derived from the scenario seed when not given)
    parameters: {T_X: 1000, T_Y: 1000, T_N: 1000, Psi_X: 1000, Psi_Y: 1000, Psi_N: 1000, q_X: 1, q_Y: 1, q_N: 1}
  controller:
    type: fnn_backstepping
    parameters:
      # tuned backstepping gains (scenarios/nn_*_tuned.yaml, docs/nn_derivation.md)
      K1: [0.05248, 0.05983, 0.11345]
      K2: [1.0122e6, 1.3843e6, 3.3014e8]
      # adaptation: leaky integral of z2, gain gamma*|phi|^2 = 2 omega omega_i M, leak gamma*sigma = 1e-3/s
      gamma: [6.6e4, 1.0e5, 7.0e6]
      sigma: [1.5e-8, 1.0e-8, 1.4e-10]
      # per DOF: premises (z2_i, nu_i) x 3 bell MFs = 9 rules, consequents over (nu_i, alpha1_dot_i)
      n_mfs: 3
      mf_slope: 2
      consequents: linear
      z2_scale: [1.5, 1.8, 0.06]
      nu_scale: [0.4, 0.4, 0.008]
      alpha1_dot_scale: [0.03, 0.03, 1.0e-3]
      theta0: 0
      integrator: exact
      # seed: filled in by the loader from the top-level seed (used only if theta0 is an interval)
connections:
  - {from: vessel, to: controller}          # x y psi u v r, matched by name
  - {from: controller.tau_X, to: vessel.tau_X}
  - {from: controller.tau_Y, to: vessel.tau_Y}
  - {from: controller.tau_N, to: vessel.tau_N}
  - {from: disturbance, to: vessel}         # Delta_X Delta_Y Delta_N
  - {from: vessel.psi, to: disturbance.psi}
setpoint: {x: 0, y: 0, psi: 0 deg}
record: ["vessel.*", "controller.*", "disturbance.Delta_*"]
metrics:
  plant: vessel
  controller: controller
  settle_band: {x: 0.1, y: 0.1, psi: 0.5 deg}
  after: 80
