# ESO bandwidths that track on the Quanser rotary flexible joint (plant=quanser_rotflex): its
# input gain K/(I J) = 1.7e5 and fast joint ask for a faster observer than the paper plant's.
defaults:
  - eso
  - _self_
tuned_for: quanser_rotflex
omega0: 400.0
omegac: 10.0
