# Tuned gains by variant label (baselines_quanser, max |u| <= 70); use with comparison.tuned_gains=<this file>
nn_dsc:
  controller.c1: 46.7250476639315
  controller.c2: 47.89894230766732
  controller.c3: 16.07974725748718
  controller.c4: 2.675063736521797
  controller.tau3: 0.002350848351638265
  controller.tau4: 0.07524323083331541
backstepping_state:
  controller.k1: 1.337569177248125
  controller.k2: 5.932412637965336
  controller.k3: 0.11566129121458978
  controller.k4: 1.0073293566797181
eso:
  controller.omega0: 1961.3850134862876
  controller.omegac: 86.08817730402673
backstepping_observer:
  controller.k1: 14.30195822486038
  controller.k2: 0.8964319453582602
  controller.k3: 3.398241282369003
  controller.k4: 18.166058125250643
