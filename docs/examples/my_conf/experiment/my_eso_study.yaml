# @package _global_
# A user's experiment: the paper's plant, observer and reference under the faster ESO (controller/eso_fast.yaml), over 10 s.
#   python -m flexlab hydra.searchpath=[file://docs/examples/my_conf] +experiment=my_eso_study
defaults:
  - override /plant: paper
  - override /observer: luenberger
  - override /controller: eso_fast
  - override /reference: sine

run:
  name: my_eso_study
sim:
  T: 10.0
metrics:
  final_window_s: 5.0
