# ESO bandwidths for the two-link arm (plant=twolink): with B0 = D(0)^-1 K J^-1 the joints' input channels
# are coupled (D(0)^-1 has off-diagonal entries larger than its (1,1) entry) and the paper plant's
# omega0 = 40 lets the loop diverge within 2 s (omega0 = 60: at 10.5 s); omega0 = 100, omegac = 10 track.
defaults:
  - eso
  - _self_
tuned_for: twolink
omega0: 100.0
omegac: 10.0
