"""Structured-config schemas of the run-level sections: sim, metrics, claims, run and the job sections.

Each dataclass types one section of the composed config; a YAML option lists
its schema first in its defaults list (``- sim_schema``), so a misspelled key
or a value of the wrong type fails when Hydra composes the config, before any
work starts.  Physical ranges (positivity, lengths, finiteness) are checked
separately by :func:`flexlab.config.validate.validate`, which names the key
and the range.

The sections a group option chooses (plant, scenario, observer, controller,
reference) are typed by the kind the option chose: each kind's schema is
defined next to its class, in its own module, and registered by
:mod:`flexlab.registry`.  Every **[choice]** the paper leaves open
(docs/model.md) is a field of one of these schemas, with the reading flexlab
takes as default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from omegaconf import MISSING


def _list(*values: float):
    return field(default_factory=lambda: list(values))


@dataclass
class SearchRange:
    """One gain's range in a tuning search (``+experiment=tune``): [low, high], sampled on a log scale or not."""

    low: float = MISSING
    high: float = MISSING
    log: bool = False


# sim.divergence_bounds' defaults: the measurements behind them are in docs/model.md ("Divergence").
DIVERGENCE_BOUNDS = {"states": 1.0e4, "estimates": 1.0e7, "filters": 1.0e4, "weights": 1.0e4, "robust_terms": 1.0e4,
                     "lumped": 1.0e9}


@dataclass
class SimConfig:
    """Integration of the closed loop and the output grid."""

    T: float = 20.0  # [choice] horizon not printed in the paper [s]
    dt: float = 0.01  # output grid step [s]
    # A registered integrator with error control (flexlab.registry.INTEGRATORS; the compiled C ones need
    # a C compiler); the validation lists them.
    integrator: str = "cvodes"
    # Linear solver of the SUNDIALS integrators' Newton iterations (a CasADi linsol plugin):
    # "lapacklu" (dense LU), "csparse", "qr".
    linear_solver: str = "lapacklu"
    # Tolerances of the adaptive integrators, at most LOOSEST_RTOL / LOOSEST_ATOL: looser
    # ones move the reported metrics in their third significant digit.
    rtol: float = 1e-9
    atol: float = 1e-11
    # Step attempts per chunk_s of the horizon, for every integrator (SUNDIALS: per chunk call).
    max_num_steps: int = 200000
    # A run is `diverged` once a closed-loop state leaves |.| <= its group's bound (the P3 group its
    # owner declares; flexlab.sim.divergence): the plant's states at the plant's bound, the estimates
    # and the ESO's lumped term at their own, larger ones (docs/model.md, "Divergence").
    divergence_bounds: Dict[str, float] = field(default_factory=lambda: dict(DIVERGENCE_BOUNDS))
    # null, or one bound for every group instead (what sim.divergence_bound meant before the groups).
    divergence_bound: Optional[float] = None
    # Length of one integrator call; the bound is checked between calls, so a
    # runaway stops within one chunk instead of taking the solver to overflow.
    chunk_s: float = 1.0
    # "auto": compile the loop to C with the system compiler (cached on disk,
    # see flexlab.sim.compile) when one is found; "never": CasADi's evaluator.
    compile: str = "auto"
    # Memory a job may hold for its output grid (states and logged signals), its sensor-noise samples
    # and a Monte Carlo job's drawn samples; a horizon, grid, noise step or sample count beyond it is
    # refused before the simulation [MiB] (flexlab.registry.budget).
    memory_budget_mib: float = 2048.0
    # null, or an integrator that repeats the run at rtol / 100, atol / 100: every claim judged again
    # and the headline metrics compared (flexlab.claims.crosscheck); a verdict that differs is "fragile".
    crosscheck: Optional[str] = None


LOOSEST_RTOL, LOOSEST_ATOL = 1e-4, 1e-6


@dataclass
class MetricsConfig:
    """The window the "..._final" metrics are measured over: where the loop should have settled."""

    final_window_s: float = 5.0  # metrics "..._final" are over [T - window, T]


@dataclass
class ClaimsConfig:
    """Thresholds and options of the claim checks P1-P5 (docs/claims.md)."""

    # P4: |s1| over the final window must stay below this [rad].
    tracking_tol: float = 0.05
    # P5: every |e_i| over the final window must stay below this (rad or rad/s).
    estimation_tol: float = 0.01
    # P3: sup-norm bound per signal group, for every state of the loop (plant states, estimates,
    # DSC filters, NN weights, robust-term estimates eps_hat, the ESO's lumped term) and the
    # input u; each state's group is declared by its owner (plant, observer, controller).
    signal_bounds: Dict[str, float] = field(default_factory=lambda: {
        "states": 50.0, "estimates": 50.0, "filters": 100.0, "weights": 100.0,
        "robust_terms": 100.0, "lumped": 1.0e4, "input": 500.0})
    # sim.crosscheck: a headline metric agrees when |a - b| <= max(crosscheck_rtol * max(|a|, |b|),
    # crosscheck_atol); below the floor (in the metric's unit) a difference is rounding, not a finding.
    crosscheck_rtol: float = 1e-4
    crosscheck_atol: float = 1e-8
    # P3 growth check: a signal whose peak over the last window exceeds its peak over the
    # window before by more than growth_tol (relative) is still growing.  One period of
    # the paper's sin t by default, so both windows see the same phases.
    growth_window_s: float = 2 * math.pi
    growth_tol: float = 0.02
    growth_floor: float = 1e-6  # peaks below this are numerical noise, not growth
    # P2: the operating box for X = x (|x1| <= pi, generous bounds on the rest).
    box_lower: List[float] = _list(-math.pi, -1000.0, -4 * math.pi, -1000.0)
    box_upper: List[float] = _list(math.pi, 1000.0, 4 * math.pi, 1000.0)
    jacobian_grid: int = 401  # grid points per varying variable for each Jacobian entry's range
    hull_samples: int = 2000  # random Jacobians checked against the vertices' hull
    hull_tol: float = 1e-9  # allowed distance of a sampled Jacobian entry outside the hull
    # P2b: the LMI is attempted only on a hull of at most this many vertices (2^varying entries);
    # above it P2b is inconclusive with the count (P2a bounds γ by the hull's entrywise bound).
    max_hull_vertices: int = 1024
    seed: int = 0
    # P2b: the polytopic LMI, maximised over alpha by bisection.
    lmi_solver: str = "CLARABEL"  # CLARABEL | SCS (through cvxpy)
    lmi_alpha_tol: float = 1e-4  # bisection stops when the alpha bracket is this narrow [1/s]
    lmi_max_condition: float = 1e6  # I <= P <= this * I keeps the LMI well conditioned
    # P2c: log||E(t)|| is compared with the certificate only where ||E|| is above this.
    decay_noise_floor: float = 1e-7
    decay_rtol: float = 1e-3  # a simulated rate below alpha (1 - decay_rtol) refutes it
    # P2c needs E over at least this many certified time constants (1/alpha); less is inconclusive.
    decay_min_time_constants: float = 3.0


@dataclass
class RunConfig:
    """What the run is called, what it does (simulate or certify) and where its results go."""

    name: str = "default"
    # "simulate": the full run; "certify": observer design claims P1, P2a, P2b only,
    # from the model alone (no simulation, no figures).
    mode: str = "simulate"
    # Where this experiment's report is published (its committed copy under reports/).
    publish_dir: Optional[str] = None
    # Publish there when the run is complete (python -m flexlab.publish does it later).
    # Off by default: a run writes only into its own folder.  In a multirun the
    # sweep report is published (the callback's publish_dir), never a job.
    publish: bool = False
    figures: bool = True
    # Lines on stderr saying what a long job is doing (a run's phase past a second, a search's trials).
    progress: bool = True
    # In a multirun, skip a job whose folder already holds a complete result
    # for the same config hash (rerunning a killed sweep finishes it).
    resume: bool = True
    # The time a job (a run, a study, a sweep) may be estimated to take: a sample rate, a number of
    # samples, trials or sweep jobs whose least cost exceeds it is refused before any work [s]
    # (flexlab.registry.budget).  Not part of the config hash: it decides whether a job runs, not its result.
    time_budget_s: float = 3600.0


@dataclass
class MonteCarloConfig:
    """N simulations inside one job: seeded samples of initial conditions and/or true parameters."""

    samples: int = 50  # per radius, or in total when `radii` is empty
    seed: int = 0  # sample i uses numpy's default_rng([seed, i])
    # Boxes |x(0) - plant.x0|_inf <= r, one batch of `samples` per radius;
    # empty: every run starts from the configured state.
    radii: List[float] = field(default_factory=list)
    # [choice] which initial states the box covers: "plant" (x(0); the observer
    # starts at observer.xhat0) or "plant_and_observer" (x(0) and x̂(0), independently).
    box: str = "plant"
    # Uniform ranges of the true plant parameters, e.g. {K: [30, 50]}; the
    # observer and controller keep the nominal model. Empty: the config's plant.
    params: Dict[str, List[float]] = field(default_factory=dict)
    # Processes (local) or Ray tasks at once; 0 = one per `threads` cores (of the Ray cluster with ray).
    # A single local worker is the job's own process.
    workers: int = 0
    # Each worker runs blocks of up to `block` samples (one task each) through the batch engine of
    # sim.integrator, on `threads` threads: the compiled drivers release the GIL, so a sample's C call
    # overlaps another's Python (its row); on 2 cores one process of 2 threads beat 2 processes.
    block: int = 250
    threads: int = 2
    # "local": joblib processes on this machine; "ray": the same blocks as Ray tasks (pip install 'flexlab[ray]').
    backend: str = "local"
    # With backend ray: null = start a local Ray instance; "auto" = the cluster this machine is part of;
    # "HOST:PORT" = that cluster's head.
    ray_address: Optional[str] = None
    flush_every: int = 50  # rows per write to the streamed table


@dataclass
class FalsifyConfig:
    """A falsification job (``+experiment=falsify``): search a declared box for inputs that violate a spec.

    Every entry of ``spec`` is searched with every entry of ``method`` for every radius, ``repetitions``
    times (repetition i of a method seeded by ``[seed, i]``), each search minimising the spec's robustness
    over at most ``budget`` simulations (docs/falsification.md).
    """

    # Claims' names (P3, P4, P5) or formulas over the loop's logged signals, one search each.
    spec: List[str] = field(default_factory=lambda: ["P3"])
    # Samplers: uniform (the Monte Carlo job's), sobol (scrambled quasi-random), cmaes and tpe (Optuna's).
    method: List[str] = field(default_factory=lambda: ["uniform", "sobol", "cmaes", "tpe"])
    budget: int = 100  # simulations per search
    # The last `refine` simulations of each search's budget refine locally: CMA-ES started at the least
    # robust point the method found, with step `refine_sigma` (a fraction of each side of the box).
    # 0: none (the measurement behind the default: docs/falsification.md, "Local refinement").
    refine: int = 0
    refine_sigma: float = 0.05
    repetitions: int = 1  # searches per (spec, radius, method), each with its own seed
    seed: int = 0
    stop: str = "first"  # "first": a search ends at its first falsifying batch; "budget": runs it all
    # The search box.  Initial states: |x(0) - plant.x0|_inf <= r for each r (one search per radius); empty:
    # the configured start.  `box` as montecarlo.box: "plant" or "plant_and_observer" (x̂(0) too).
    radii: List[float] = field(default_factory=list)
    box: str = "plant"
    # Scales of the true plant parameters, {K: [0.8, 1.2]} (true = nominal x scale; needs scenario=mismatch).
    scale: Dict[str, List[float]] = field(default_factory=dict)
    # Ranges of the disturbance's runtime parameters, {amplitude: [0, 1], omega: [0.5, 5], phase: [0, 6.28]}
    # (needs scenario=disturbance), and of the reference's, {amplitude: [0.5, 1.5], omega: [0.5, 2]}.
    disturbance: Dict[str, List[float]] = field(default_factory=dict)
    reference: Dict[str, List[float]] = field(default_factory=dict)
    # Seeds of the scenario's measurement noise, [low, high] (integers, both included; needs scenario=noise):
    # each seed is a noise signal of its own.  Empty: the configured seed.
    noise_seed: List[int] = field(default_factory=list)
    # Simulations per round: a sampler proposes this many, the batch engine runs them on `threads` threads.
    batch: int = 32
    threads: int = 2
    # Where the simulations run: "serial" (this process), "processes" (local worker processes, each with
    # `threads` threads) or "ray" (Ray tasks, at `ray_address` as montecarlo.ray_address); every backend
    # gives the same search.  `workers`: processes or Ray tasks at once, 0 = one per `threads` cores.
    backend: str = "serial"
    workers: int = 0
    ray_address: Optional[str] = None
    # Counterexamples replayed as child runs (each a run folder with its report): the best of each
    # (spec, radius), at most this many per loop.
    replays: int = 8
    # The same searches on other loops, label -> overrides on top of the job's ({eso: [controller=eso]}),
    # each compared with the configured loop (labelled by its controller's name): which scheme's claim is
    # falsified first.  Empty: the configured loop only.
    loops: Dict[str, List[str]] = field(default_factory=dict)


@dataclass
class SemiglobalConfig:
    """``+experiment=semiglobal``: per radius, gains that no inner falsification search of ``budget`` simulations
    falsifies (an outer TPE search over ``gains`` maximising the least robustness the inner search finds)."""

    spec: str = "P3"  # the claim (or formula) the inner searches minimise
    radii: List[float] = _list(0.2, 0.5, 1.0)  # initial-state boxes, as falsify.radii
    box: str = "plant"  # as falsify.box
    # The design gains searched: controller key -> range; empty: the controller option's own `search`.
    gains: Dict[str, SearchRange] = field(default_factory=dict)
    outer_trials: int = 20  # gain settings tried per radius
    start_from_option: bool = True  # trial 0 runs the option's own gains (when inside the ranges)
    method: str = "cmaes"  # the inner falsifier (a falsify.method)
    budget: int = 50  # inner simulations per gain setting
    batch: int = 10
    threads: int = 2
    seed: int = 0


@dataclass
class TuneConfig:
    """A tuning job (``+experiment=tune``): Optuna's TPE over the controller's ``search`` space.

    Minimise the final-window max |s1| subject to max |u| <= ``budget``; a run that does not finish, or
    exceeds the budget, is recorded and never chosen.
    """

    budget: float = MISSING  # [N m] on max |u| over the whole run (the largest input entry on an arm)
    trials: int = 30
    seed: int = 0
    startup_trials: int = 10  # random trials before TPE models the results
    # Trial 0 runs the option's own gains (when they lie in the search space): the search can only improve on them.
    start_from_option: bool = True
    # The search is repeated with seeds seed, seed+1, ...: the report gives the spread of the best over them.
    seeds: int = 3
    # A search whose best improved by more than this fraction over its last quarter of trials is "not converged".
    converged_tol: float = 0.05
    # CMA-ES trials after the TPE ones, started at each seed's best admissible trial (flexlab.jobs.tune.refine); 0: none.
    refine_trials: int = 0
    # Gains enqueued before the search (a larger budget starts from every smaller budget's best): {gain: value}.
    start_from: List[Dict[str, float]] = field(default_factory=list)


@dataclass
class FairCase:
    """One plant of a fair comparison: the comparison experiment whose variants are tuned, and its budgets."""

    label: str = MISSING  # names the case's folder
    experiment: str = MISSING  # a comparison experiment (conf/experiment/<name>.yaml), e.g. baselines
    budgets: List[float] = MISSING  # [N m] max |u|: each variant is tuned once per budget
    overrides: List[str] = field(default_factory=list)  # more overrides for this case's configs


@dataclass
class FairConfig:
    """``+experiment=fair_comparison``: every variant tuned under the same budget and trials, then compared."""

    cases: List[FairCase] = field(default_factory=list)
    trials: int = 30
    seed: int = 0
    seeds: int = 3  # each search repeated over seeds seed .. seed+seeds-1 (tune.seeds)
    startup_trials: int = 10
    converged_tol: float = 0.05  # tune.converged_tol
    refine_trials: int = 0  # tune.refine_trials: CMA-ES trials from each seed's best
    # Applied to every case's configs after its experiment (the fast tuning route, by default).
    overrides: List[str] = field(default_factory=list)


@dataclass
class ComparisonVariant:
    """One controller in a comparison: a label and the config overrides that select it."""

    label: str = MISSING
    overrides: List[str] = field(default_factory=list)


@dataclass
class ComparisonConfig:
    """A single job comparing controllers on one plant and reference (``+experiment=baselines``).

    Every variant is the run's own config plus its ``overrides``; the first
    variant is the one the comparison claims (P7, P8) speak about.
    """

    variants: List[ComparisonVariant] = field(default_factory=list)
    # P8: the true K and MgL are set to nominal * (1 + m) for each m; the design model stays.
    mismatch: List[float] = _list(-0.4, -0.2, -0.1, 0.1, 0.2, 0.4)
    mismatch_params: List[str] = field(default_factory=lambda: ["K", "MgL"])
    tracking_tolerance: float = 0.05  # [rad] on the final-window max |s1|
    publish_dir: Optional[str] = None
    # Scenario options (conf/scenario/) to run the whole comparison in, one after another; empty: the run's own.
    scenarios: List[str] = field(default_factory=list)
    # A YAML file of tuned gains by variant label ({label: {controller.c1: ..., ...}}), e.g. a fair comparison's
    # gains/<case>_budget_<B>.yaml; null: every variant runs its option's gains.
    tuned_gains: Optional[str] = None
    # [N m] the effort budget the gains were tuned to: "best" ranks only variants tuned to it (tuned_gains)
    # or whose max |u| stays within it; the others are shown with their effort relative to it. null: no budget.
    budget: Optional[float] = None


@dataclass
class FlexlabConfig:
    """The whole composed configuration of one run.

    ``plant``, ``scenario``, ``observer``, ``controller`` and ``reference`` are typed by the schema of the
    kind their option chose (:mod:`flexlab.registry`); the other sections are this module's.
    """

    plant: Any = MISSING
    scenario: Any = MISSING  # what a real rig adds: a registered scenario kind (flexlab.model.scenario)
    observer: Any = MISSING
    controller: Any = MISSING
    reference: Any = MISSING
    sim: SimConfig = MISSING
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    claims: ClaimsConfig = field(default_factory=ClaimsConfig)
    run: RunConfig = field(default_factory=RunConfig)
    comparison: Optional[ComparisonConfig] = None  # set: the job is a comparison of variants
    montecarlo: Optional[MonteCarloConfig] = None  # set by +experiment=montecarlo*
    tune: Optional[TuneConfig] = None  # set by +experiment=tune
    fair: Optional[FairConfig] = None  # set by +experiment=fair_comparison
    falsify: Optional[FalsifyConfig] = None  # set by +experiment=falsify
    semiglobal: Optional[SemiglobalConfig] = None  # set by +experiment=semiglobal
    # The user's specifications: name -> a signal temporal logic formula over the loop's logged signals
    # (docs/claims.md, "Specifications"), judged on every simulated run as claim "spec:<name>".
    specs: Dict[str, str] = field(default_factory=dict)
