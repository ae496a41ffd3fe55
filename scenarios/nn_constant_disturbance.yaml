name: nn_constant_disturbance
description: >-
  RBF-NN adaptive backstepping with the paper's eq. 43 gains and §5 network
  (3^9 nodes, width 1, 1/sqrt(2 pi h) factor, Gamma = 0.1 I, sigma = 2.13/2.13/0.302,
  theta(0) uniform in [0, 1] seeded from the scenario seed), corrected adaptation sign,
  constant disturbance Delta = [1000 N, 2000 N, 1500 N.m]. Reproduction of Fig. 8: on the
  mock loop this does NOT settle by 80 s (x 0.31 m, y 0.49 m, psi 5.0 deg at 300 s).
time: {start: 0.0, stop: 300.0, step: 0.1}
seed: 7
units:
  vessel: {fmu: ../fmus/vessel.fmu, parameters: {x0: 10, y0: 10, psi0: 10 deg}}
  disturbance:
    fmu: ../fmus/constant_disturbance.fmu
    parameters: {c_X: 1000, c_Y: 2000, c_N: 1500}
  controller:
    type: nn_backstepping
    parameters:
      K1: [0.037, 0.063, 0.832]
      K2: [5.0e4, 6.0e4, 5.4e4]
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
