# A bounded torque d(t) = constant + amplitude sin(omega t + phase) on the true plant, unknown to every
# controller and observer: `motor` adds it to u, `link` acts on the link equation.
defaults:
  - disturbance_schema
  - _self_
name: disturbance
disturbance:
  constant: 0.2    # [N m]
  amplitude: 0.5   # [N m]
  omega: 2.0       # [rad/s]
  phase: 0.0
  channel: motor
