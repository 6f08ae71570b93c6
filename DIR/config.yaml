plant:
  kind: single_link
  name: paper
  I: 1.0
  J: 1.0
  K: 40.0
  MgL: 5.0
  x0:
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  nominal:
    I: null
    J: null
    K: null
    MgL: null
  source: Gao, Chen, Shi (2016), CISC 2016, LNEE 404, Sec. 5
scenario:
  name: nominal
observer:
  name: luenberger
  L:
  - 12.0
  - 40.0
  - -6.0
  - -32.0
  sign_convention: minus_L_in_A
  xhat0:
  - 0.0
  - 0.5
  - 0.5
  - 0.5
  gain: paper
  poles:
  - -16.0
  - -17.0
  - -18.0
  - -19.0
  coupling: full
  tuned_for: null
controller:
  name: nn_dsc
  c1: 4.5
  c2: 3.5
  c3: 2.5
  c4: 9.0
  gamma2: 0.2
  gamma4: 0.2
  eta2: 0.2
  eta4: 0.2
  sigma2: 0.01
  sigma4: 0.01
  delta2: 0.3
  delta4: 0.3
  tau2: 0.01
  tau3: 3.0
  tau4: 2.0
  rbf:
    centres:
    - - -3.0
      - -3.0
    - - -2.0
      - -2.0
    - - -1.0
      - -1.0
    - - 0.0
      - 0.0
    - - 1.0
      - 1.0
    - - 2.0
      - 2.0
    - - 3.0
      - 3.0
    nodes: 7
    span:
    - -3.0
    - 3.0
    width: 0.5
    denominator: 2b2
  W0:
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  theta0:
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  weight_init: 1.0
  eps2_0: 0.01
  eps4_0: 0.01
  nn_target: full
  rbf_inputs: own
  tuned_for: null
  search:
    c1:
      low: 1.0
      high: 20.0
      log: true
    c2:
      low: 1.0
      high: 20.0
      log: true
    c3:
      low: 1.0
      high: 20.0
      log: true
    c4:
      low: 1.0
      high: 20.0
      log: true
    tau3:
      low: 0.3
      high: 5.0
      log: true
    tau4:
      low: 0.3
      high: 5.0
      log: true
reference:
  kind: sine
  amplitude: 1.0
  omega: 1.0
  phase: 0.0
  offset: 0.0
sim:
  T: 2.0
  dt: 0.01
  integrator: cvodes
  linear_solver: lapacklu
  rtol: 1.0e-09
  atol: 1.0e-11
  max_num_steps: 200000
  divergence_bounds:
    states: 10000.0
    estimates: 10000000.0
    filters: 10000.0
    weights: 10000.0
    robust_terms: 10000.0
    lumped: 1000000000.0
  divergence_bound: null
  chunk_s: 1.0
  compile: auto
  memory_budget_mib: 2048.0
  crosscheck: null
metrics:
  final_window_s: 1.0
claims:
  tracking_tol: 0.05
  estimation_tol: 0.01
  signal_bounds:
    states: 50.0
    estimates: 50.0
    filters: 100.0
    weights: 100.0
    robust_terms: 100.0
    lumped: 10000.0
    input: 500.0
  crosscheck_rtol: 0.0001
  crosscheck_atol: 1.0e-08
  growth_window_s: 6.283185307179586
  growth_tol: 0.02
  growth_floor: 1.0e-06
  box_lower:
  - -3.141592653589793
  - -1000.0
  - -12.566370614359172
  - -1000.0
  box_upper:
  - 3.141592653589793
  - 1000.0
  - 12.566370614359172
  - 1000.0
  jacobian_grid: 401
  hull_samples: 2000
  hull_tol: 1.0e-09
  max_hull_vertices: 1024
  seed: 0
  lmi_solver: CLARABEL
  lmi_alpha_tol: 0.0001
  lmi_max_condition: 1000000.0
  decay_noise_floor: 1.0e-07
  decay_rtol: 0.001
  decay_min_time_constants: 3.0
run:
  name: paper
  mode: simulate
  publish_dir: reports/paper
  publish: false
  figures: false
  progress: true
  resume: true
  time_budget_s: 3600.0
comparison: null
montecarlo: null
tune: null
fair: null
falsify: null
semiglobal: null
specs: {}
