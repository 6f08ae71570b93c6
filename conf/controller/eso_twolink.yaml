# ESO bandwidths for the two-link arm (plant=twolink): with B0 = D(0)^-1 K J^-1 the joints' input channels
# are coupled (D(0)^-1 has off-diagonal entries larger than its (1,1) entry).  With the paper plant's
# option (controller=eso, omega0 = 40) the arm itself diverges: a plant state, not an estimate, passes its
# bound (sim.divergence_bounds.states; docs/model.md §8 gives when).  omega0 = 100, omegac = 10 track.
defaults:
  - eso
  - _self_
tuned_for: twolink
omega0: 100.0
omegac: 10.0
