# @package _global_
# The paper's NN-DSC, decentralised per joint with the paper's gains for every joint (an extension: the
# paper treats one link), on the two-link flexible-joint arm (conf/plant/twolink.yaml), each joint
# tracking its own sine (conf/reference/sine_twolink.yaml), fed by a Luenberger observer placed per
# joint (conf/observer/luenberger_twolink.yaml).  Other controllers: controller=backstepping,
# controller=eso_twolink (the paper plant's omega0 = 40 does not suit the arm), controller=nn_dsc_twolink.
defaults:
  - override /plant: twolink
  - override /observer: luenberger_twolink
  - override /controller: nn_dsc
  - override /reference: sine_twolink

run:
  name: twolink
  publish_dir: reports/twolink
