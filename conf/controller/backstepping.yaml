# Full-state backstepping on the nominal model (docs/model.md §5); every alpha_i' computed by CasADi.
defaults:
  - backstepping_schema
  - _self_
name: backstepping
k1: 4.0
k2: 4.0
k3: 4.0
k4: 4.0
feedback: state   # state: the true x; observer: the Luenberger estimate
# The gains +experiment=tune searches (log scale).  On the paper plant with state feedback the peak
# torque is about 20 (k1 + k2 + k3 + k4) N m (16 at k = 0.2 each), so a 15-N m budget needs gains below 0.2.
search:
  k1: {low: 0.05, high: 20.0, log: true}
  k2: {low: 0.05, high: 20.0, log: true}
  k3: {low: 0.05, high: 20.0, log: true}
  k4: {low: 0.05, high: 20.0, log: true}
