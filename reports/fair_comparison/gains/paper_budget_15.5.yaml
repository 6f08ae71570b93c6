# Tuned gains by variant label (baselines, max |u| <= 15.5); use with comparison.tuned_gains=<this file>
nn_dsc:
  controller.c1: 10.023087834171447
  controller.c2: 1.8470550520076767
  controller.c3: 2.0799616697038386
  controller.c4: 3.8449804240303225
  controller.tau3: 2.1103514087719133
  controller.tau4: 2.6844046830952433
backstepping_state:
  controller.k1: 0.14774282905839434
  controller.k2: 19.4423420687734
  controller.k3: 0.11630051985695264
  controller.k4: 0.23280214294567456
eso:
  controller.omega0: 254.16152939350528
  controller.omegac: 5.406761286587319
