# @package _global_
# P3 as the paper states it, "for every compact set of starts there exist gains that keep every signal
# bounded" (docs/falsification.md, "The semiglobal claim"): per radius, 12 settings of the NN-DSC's searched
# gains (conf/controller/nn_dsc.yaml, `search`), each attacked by a CMA-ES falsifier of 50 simulations over
# the box of starts.  The report gives the largest radius for which gains were found.
#   python -m flexlab +experiment=semiglobal
defaults:
  - paper
  - _self_

run:
  name: semiglobal
  publish_dir: reports/semiglobal
  figures: false

sim:
  integrator: bdf
  max_num_steps: 20000

semiglobal:
  spec: P3
  radii: [0.2, 0.5, 1.0, 2.0]
  outer_trials: 12
  method: cmaes
  budget: 50
  batch: 10
