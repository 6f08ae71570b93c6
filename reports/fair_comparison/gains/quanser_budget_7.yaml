# Tuned gains by variant label (baselines_quanser, max |u| <= 7); use with comparison.tuned_gains=<this file>
nn_dsc:
  controller.c1: 44.19540601503929
  controller.c2: 47.402310527248694
  controller.c3: 3.7686192740790436
  controller.c4: 3.7958609466962807
  controller.tau3: 0.0020706287506807738
  controller.tau4: 0.03362920818167635
backstepping_state:
  controller.k1: 1.337569177248125
  controller.k2: 5.932412637965336
  controller.k3: 0.11566129121458978
  controller.k4: 1.0073293566797181
eso:
  controller.omega0: 1965.0811646093775
  controller.omegac: 82.93284661961147
