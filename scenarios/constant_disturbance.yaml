# PID of the paper's §5 (eq. 42 gains) holding the supply vessel at the origin against the
# constant body-frame disturbance Delta = [1000 N, 2000 N, 1500 N.m].
name: constant_disturbance
description: PID (eq. 42), constant disturbance, eta(0) = [10 m, 10 m, 10 deg], eta_d = 0
time: {start: 0.0, stop: 300.0, step: 0.1}
seed: 7
units:
  vessel:
    fmu: ../fmus/vessel.fmu
    parameters: {x0: 10, y0: 10, psi0: 10 deg}
  disturbance:
    fmu: ../fmus/constant_disturbance.fmu
    parameters: {c_X: 1000, c_Y: 2000, c_N: 1500}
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
