# True plant != design model: each listed true parameter = the plant option's value x its scale; the
# observer and controllers keep the option's values.  Names are the plant's parameter names (single
# link: I, J, K, MgL; arm: m, l, lc, I, J, k, g0): a name the plant does not have is refused.
# Stiffness 20 % low, gravity torque 25 % high: inside the robustness grid of +experiment=baselines.
defaults:
  - mismatch_schema
  - _self_
name: mismatch
scale:
  K: 0.8
  MgL: 1.25
