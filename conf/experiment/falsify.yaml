# @package _global_
# Falsification (docs/falsification.md): search the boxes the Monte Carlo job samples (x(0) within
# r = 0.2 and 0.5 of the configured start) for starts that violate the paper's P3 and P4, with every
# sampler on the same budget, 10 seeded repetitions each.  The compiled BDF runs the simulations (the
# batch engine's fastest route for this loop); as in montecarlo, a run the solver gives up on ends soon.
# Each (spec, radius) has its least-robust point replayed as a single run in the job's folder.
#   python -m flexlab +experiment=falsify
#   python -m flexlab +experiment=falsify falsify.spec=[P4] falsify.method=[cmaes] falsify.budget=50
defaults:
  - paper
  - _self_

run:
  name: falsify
  publish_dir: reports/falsification
  figures: false

sim:
  integrator: bdf
  max_num_steps: 20000

falsify:
  spec: [P3, P4]
  method: [uniform, sobol, cmaes, tpe]
  budget: 60
  repetitions: 10
  seed: 0
  stop: first
  radii: [0.2, 0.5]
  box: plant
  batch: 10        # simulations per round: CMA-ES and TPE adapt between rounds
