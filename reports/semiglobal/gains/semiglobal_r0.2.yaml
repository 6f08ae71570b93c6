defaults:
  - nn_dsc
  - _self_
c1: 4.5
c2: 3.5
c3: 2.5
c4: 9.0
tau3: 3.0
tau4: 2.0
