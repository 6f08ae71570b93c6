# Tuned gains by variant label (baselines, max |u| <= 155); use with comparison.tuned_gains=<this file>
nn_dsc:
  controller.c1: 10.023087834171447
  controller.c2: 1.8470550520076767
  controller.c3: 2.0799616697038386
  controller.c4: 3.8449804240303225
  controller.tau3: 2.1103514087719133
  controller.tau4: 2.6844046830952433
backstepping_state:
  controller.k1: 1.1289595167562452
  controller.k2: 11.12889230645462
  controller.k3: 0.8008359231551717
  controller.k4: 1.2388857331085066
eso:
  controller.omega0: 370.83553811877357
  controller.omegac: 11.35735572969666
