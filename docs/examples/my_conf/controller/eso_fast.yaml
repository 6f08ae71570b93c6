# The ESO of conf/controller/eso.yaml with a faster observer (omega0 = 80 instead of 40): a user's own option.
defaults:
  - eso      # flexlab's option, found on the search path: this file only changes what differs
  - _self_
omega0: 80.0
