# A planar 2-link arm in a vertical plane with flexible joints (Spong's model, docs/model.md §7).
# Benchmark values, not taken from a paper: uniform 1-m, 1-kg links (I = m l^2 / 12), unit motor
# inertias and stiff joints chosen so that each joint's stiffness ratio is of the paper's order
# (K / D11 = 100 / 2.667 = 37.5 at q2 = 0, against the single link's K / I = 40).
defaults:
  - planar_arm_schema
  - _self_
kind: planar_arm
name: twolink
m: [1.0, 1.0]                     # link masses [kg]
l: [1.0, 1.0]                     # link lengths [m]
lc: [0.5, 0.5]                    # joint to centre of mass [m]
I: [0.08333333333333333, 0.08333333333333333]   # about the centre of mass, m l^2 / 12 [kg m^2]
J: [1.0, 1.0]                     # motor inertias [kg m^2]
k: [100.0, 100.0]                 # joint stiffnesses [N m/rad]
g0: 9.81                          # [m/s^2]
x0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # (q, q', θ, θ') per joint
source: "benchmark values (docs/model.md §7): K/D11 = 37.5 at q2 = 0, of the paper's K/I = 40"
