# ESO bandwidths that track on the Quanser rotary flexible joint (plant=quanser_rotflex): its
# input gain K/(I J) = 1.7e5 and fast joint ask for a faster observer than the paper plant's.
defaults:
  - eso
  - _self_
tuned_for: quanser_rotflex
omega0: 400.0
omegac: 10.0
search:  # this plant's joint is ~5x faster (K/I = 352): the ranges scale with it
  omega0: {low: 50.0, high: 2000.0, log: true}
  omegac: {low: 1.0, high: 100.0, log: true}
