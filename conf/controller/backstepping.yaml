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
# The gains +experiment=tune searches (log scale).
search:
  k1: {low: 0.2, high: 20.0, log: true}
  k2: {low: 0.2, high: 20.0, log: true}
  k3: {low: 0.2, high: 20.0, log: true}
  k4: {low: 0.2, high: 20.0, log: true}
