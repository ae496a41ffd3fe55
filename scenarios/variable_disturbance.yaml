# PID of the paper's §5 (eq. 42 gains) holding the supply vessel at the origin against the
# time-varying bias of §5: b' = -T^-1 b + Psi n, Delta = R(psi)^T b, T = Psi = diag(1000),
# n white noise of intensity q (the noise-intensity parameter of this scenario, q = 1 per
# channel: the paper gives none; see docs/disturbance_models.md).
name: variable_disturbance
description: PID (eq. 42), Gauss-Markov disturbance (T = Psi = 1000, q = 1), eta(0) = [10 m, 10 m, 10 deg]
time: {start: 0.0, stop: 300.0, step: 0.1}
seed: 7
units:
  vessel:
    fmu: ../fmus/vessel.fmu
    parameters: {x0: 10, y0: 10, psi0: 10 deg}
  disturbance:
    fmu: ../fmus/gauss_markov.fmu
    parameters:
      T_X: 1000
      T_Y: 1000
      T_N: 1000
      Psi_X: 1000
      Psi_Y: 1000
      Psi_N: 1000
      q_X: 1
      q_Y: 1
      q_N: 1
      # seed: derived from the scenario seed when not given
  controller:
    type: pid
    parameters:
      Kp: [3000, 9000, 1.0e8]
      Ki: [5, 50, 30]
      Kd: [5.0e4, 7.0e4, 300]
      frame: body
connections:
  - {from: vessel, to: controller}          # x y psi u v r, matched by name
  - {from: controller.tau_X, to: vessel.tau_X}
  - {from: controller.tau_Y, to: vessel.tau_Y}
  - {from: controller.tau_N, to: vessel.tau_N}
  - {from: disturbance, to: vessel}         # Delta_X Delta_Y Delta_N
  - {from: vessel.psi, to: disturbance.psi}
setpoint: {x: 0, y: 0, psi: 0 deg}
record: ["vessel.*", "controller.tau_*", "disturbance.Delta_*"]
metrics:
  plant: vessel
  controller: controller
  settle_band: {x: 0.1, y: 0.1, psi: 0.5 deg}
  after: 80
