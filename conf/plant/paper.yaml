# The paper's single-link flexible joint (Gao, Chen, Shi 2016, Sec. 5): I = J = 1, K = 40, MgL = 5.
defaults:
  - single_link_schema
  - _self_
kind: single_link
name: paper
I: 1.0      # link inertia [kg m^2]
J: 1.0      # motor inertia [kg m^2]
K: 40.0     # joint stiffness [N m/rad]
MgL: 5.0    # gravity torque coefficient [N m]
x0: [0.0, 0.0, 0.0, 0.0]   # [q1, q1', q2, q2'](0)
source: "Gao, Chen, Shi (2016), CISC 2016, LNEE 404, Sec. 5"
