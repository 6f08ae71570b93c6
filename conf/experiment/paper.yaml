# @package _global_
# The paper's simulation (Sec. 5): its plant, observer, controller and reference, each an option that
# carries the paper's printed values (conf/plant/paper.yaml, conf/observer/luenberger.yaml,
# conf/controller/nn_dsc.yaml, conf/reference/sine.yaml); T = 20 s on the 0.01-s grid.
# Any option can be swapped: +experiment=paper controller=eso, plant=quanser_rotflex, reference=multisine.
defaults:
  - override /plant: paper
  - override /observer: luenberger
  - override /controller: nn_dsc
  - override /reference: sine

run:
  name: paper
  publish_dir: reports/paper   # relative to the directory flexlab is run from
