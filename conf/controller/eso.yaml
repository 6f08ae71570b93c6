# ESO-based control (docs/model.md §6, Talole et al. 2010): bandwidth placement.
defaults:
  - eso_schema
  - _self_
name: eso
omega0: 40.0      # beta from (s + omega0)^5
omegac: 6.0       # k from (s + omegac)^4
beta: null        # or explicit [beta1 .. beta5]
k: null           # or explicit [k1 .. k4]
zhat0: [0.0, 0.0, 0.0, 0.0, 0.0]
# The bandwidths +experiment=tune searches (log scale); explicit beta / k would override them.
search:
  omega0: {low: 5.0, high: 400.0, log: true}
  omegac: {low: 0.5, high: 40.0, log: true}
