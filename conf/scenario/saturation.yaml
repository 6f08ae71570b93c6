# A torque limit between controller and plant: `hard` clips u to [-limit, limit], `smooth` applies
# limit tanh(u/limit).  The plant, the Luenberger observer and the ESO all receive the applied torque.
# 20 N m: above the paper NN-DSC's peak (15 N m), far below backstepping's at k = 4 (326 N m).
defaults:
  - saturation_schema
  - _self_
name: saturation
actuator:
  limit: 20.0      # [N m]
  kind: hard
