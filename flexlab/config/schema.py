"""Structured-config schemas: the typed shape of every Hydra config group.

Each dataclass backs one group in ``conf/``; the YAML options of a group list
their schema first in their defaults list, so a misspelled key or a value of
the wrong type fails when Hydra composes the config, before any work starts.
Physical ranges (positivity, lengths, finiteness) are checked separately by
:func:`flexlab.config.validate.validate`, which names the key and the range.

The numbers of a plant, observer or controller live in its YAML option
(``conf/<group>/<option>.yaml``), so a schema field without a meaningful
default is ``MISSING``.  Every **[choice]** the paper leaves open
(docs/model.md) is an option here, with the reading flexlab takes as default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from omegaconf import MISSING


def _list(*values: float):
    return field(default_factory=lambda: list(values))


@dataclass
class NominalParams:
    """Model the observer and controllers believe in; ``null`` = the true value."""

    I: Optional[float] = None
    J: Optional[float] = None
    K: Optional[float] = None
    MgL: Optional[float] = None


@dataclass
class DisturbanceConfig:
    """Bounded torque d(t) = constant + amplitude sin(omega t + phase), unknown to the controllers.

    ``channel: motor`` adds d to the input torque (J q2'' - K(q1 - q2) = u + d);
    ``channel: link`` acts on the link (I q1'' + MgL sin q1 + K(q1 - q2) = d).
    """

    constant: float = 0.0  # [N m]
    amplitude: float = 0.0  # [N m]
    omega: float = 1.0  # [rad/s]
    phase: float = 0.0
    channel: str = "motor"  # motor | link


@dataclass
class MeasurementNoiseConfig:
    """Seeded noise on y = q1: Gaussian samples every ``sample_s``, linearly interpolated.

    A fixed function of t (drawn once from ``seed``), so the closed loop stays
    a deterministic ODE; ``std: 0`` turns it off.
    """

    std: float = 0.0  # [rad]
    seed: int = 0
    sample_s: float = 0.01  # [s]


@dataclass
class ActuatorConfig:
    """Optional torque limit: u_applied = sat(u_cmd); ``limit: null`` = no saturation.

    ``hard``: clip to [-limit, limit]; ``smooth``: limit * tanh(u_cmd / limit).
    """

    limit: Optional[float] = None  # [N m]
    kind: str = "hard"  # hard | smooth


# -- scenarios: what a real rig adds to the designed loop (conf/scenario/, docs/model.md §9) ------------------
# One option of the ``scenario`` group per run; each has its own schema, so a key of another scenario
# (``scenario=noise scenario.rate_hz=1000``) fails at composition, naming the key.


@dataclass
class NominalScenario:
    """The loop as designed: exact measurement, no disturbance, no torque limit, continuous time."""

    name: str = "nominal"


@dataclass
class NoiseScenario:
    """Seeded measurement noise on every output (``noise``: see MeasurementNoiseConfig)."""

    name: str = "noise"
    noise: MeasurementNoiseConfig = field(default_factory=MeasurementNoiseConfig)


@dataclass
class DisturbanceScenario:
    """A bounded torque d(t) on the true plant, unknown to every controller."""

    name: str = "disturbance"
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)


@dataclass
class SaturationScenario:
    """A torque limit between the controller and the plant."""

    name: str = "saturation"
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)


@dataclass
class MismatchScenario:
    """True plant ≠ design model: true parameter = the plant option's value × ``scale[name]``.

    The observer and the controllers keep the option's values (unless ``plant.nominal`` says otherwise);
    names are the plant's parameter names (single link: I, J, K, MgL; arm: m, l, lc, I, J, k, g0).
    """

    name: str = "mismatch"
    scale: Dict[str, float] = field(default_factory=dict)


@dataclass
class SampledScenario:
    """A digital implementation: observer and controller run at ``rate_hz`` on the sampled, quantised
    output, u is held between samples (zero-order hold); the plant stays continuous.

    The estimator and controller states advance by forward Euler at the sample rate (docs/model.md §9).
    ``counts_per_rev``: encoder counts per revolution (the output is rounded to 2π/counts; null: exact);
    ``delay``: u computed from sample k is applied from sample k+1 on (one-sample computation delay).
    Structure, not runtime parameters: they decide the simulation's grid and its rounding.
    """

    name: str = "sampled"
    rate_hz: float = 1000.0
    counts_per_rev: Optional[int] = 4096
    delay: bool = False
    # The method that integrates the plant between samples (null: sim.integrator).  A one-step method keeps
    # its order from the first step; a multistep one (cvodes, bdf, adams) restarts at order 1 at every
    # sample, and its error then accumulates over rate_hz * T restarts.
    segment_integrator: Optional[str] = "dopri5"


SCENARIOS = (NominalScenario, NoiseScenario, DisturbanceScenario, SaturationScenario, MismatchScenario,
             SampledScenario)


@dataclass
class SingleLinkConfig:
    """Single-link flexible joint (Spong model), true parameters (docs/model.md §1).

    The values live in the plant options (``conf/plant/*.yaml``), not here.
    """

    kind: str = "single_link"
    name: str = MISSING  # the preset (the option's name)
    I: float = MISSING  # link inertia [kg m^2]
    J: float = MISSING  # motor inertia [kg m^2]
    K: float = MISSING  # joint stiffness [N m/rad]
    MgL: float = MISSING  # gravity torque coefficient [N m]
    x0: List[float] = _list(0.0, 0.0, 0.0, 0.0)  # [q1, q1', q2, q2']
    nominal: NominalParams = field(default_factory=NominalParams)
    source: str = ""  # where the numbers come from


@dataclass
class PlanarArmNominal:
    """The model the observer and controllers believe in; ``null`` = the true value (per key)."""

    m: Optional[List[float]] = None
    l: Optional[List[float]] = None
    lc: Optional[List[float]] = None
    I: Optional[List[float]] = None
    J: Optional[List[float]] = None
    k: Optional[List[float]] = None
    g0: Optional[float] = None


@dataclass
class PlanarArmConfig:
    """An n-link planar arm in a vertical plane with flexible joints (Spong's model, docs/model.md §7).

    One entry per link/joint in each list; angles from the downward vertical.
    """

    kind: str = "planar_arm"
    name: str = MISSING
    m: List[float] = MISSING  # link masses [kg]
    l: List[float] = MISSING  # link lengths [m]
    lc: List[float] = MISSING  # joint to the link's centre of mass [m]
    I: List[float] = MISSING  # link inertias about their centres of mass [kg m^2]
    J: List[float] = MISSING  # motor inertias [kg m^2]
    k: List[float] = MISSING  # joint stiffnesses [N m/rad]
    g0: float = 9.81  # gravity [m/s^2]
    x0: List[float] = MISSING  # per joint (q, q', θ, θ'), joint after joint
    nominal: PlanarArmNominal = field(default_factory=PlanarArmNominal)
    source: str = ""


@dataclass
class ObserverConfig:
    """Luenberger observer in the plant's canonical form (docs/model.md §2)."""

    name: str = "luenberger"
    L: Any = MISSING  # [l1, l2, l3, l4], used for every joint, or one such list per joint
    # [choice] "minus_L_in_A": A = [-L | shift], observer adds +L y (the default);
    # "plus_L_in_A": A = [L3 I3; l4 0], observer adds -L y (every result with L negated).
    sign_convention: str = "minus_L_in_A"
    xhat0: Any = MISSING  # [x̂1, x̂2, x̂3, x̂4](0), for every joint, or one such list per joint
    # "paper": use L above; "placed": python-control `place` on the linearisation
    # (A0 + dF/dX(0), C) with `poles` (L above is then ignored).
    gain: str = "paper"
    # Distinct real poles of A0 + dF/dX(0) - L C for gain=placed.  Fast enough that
    # A itself is also Hurwitz (slower poles leave A unstable: see the P1 claim).
    poles: List[float] = _list(-16.0, -17.0, -18.0, -19.0)
    # [choice] on an arm, the known nonlinearity F of each joint's block: "full" (the whole nominal
    # model, D(x̂1)^-1 (K (x̂3 - x̂1) - C x̂2 - g) - x̂3) | "decentralised" (the joint's own states only,
    # with D_ii(0), the other joints' terms dropped).
    coupling: str = "full"
    # The plant option these values were designed for (null: any plant); another plant is refused.
    tuned_for: Optional[str] = None


@dataclass
class SearchRange:
    """One gain's range in a tuning search (``+experiment=tune``): [low, high], sampled on a log scale or not."""

    low: float = MISSING
    high: float = MISSING
    log: bool = False


def _search():
    return field(default_factory=dict)


@dataclass
class RBFConfig:
    """Gaussian RBF network phi_j(Z) = exp(-||Z - c_j||^2 / den), Z = [xhat1, xhat3]."""

    # Explicit centres (N x 2); null = `nodes` centres evenly on the diagonal
    # c_j = [v_j, v_j], v_j spanning `span` (the paper's printed [-3 ... 3]).
    # On an arm: the same centres for every joint, or one list of centres per joint.
    centres: Optional[Any] = None
    nodes: int = 7
    span: List[float] = _list(-3.0, 3.0)
    width: Any = 0.5  # b: one number, or one per joint
    # [choice] "2b2": den = 2 b^2 (the default); "b2": den = b^2.
    denominator: str = "2b2"


@dataclass
class NNDSCConfig:
    """The paper's adaptive neural dynamic-surface controller (docs/model.md §3)."""

    name: str = "nn_dsc"
    # Gains, filter constants and robust terms: one number (every joint) or one per joint.
    c1: Any = MISSING
    c2: Any = MISSING
    c3: Any = MISSING
    c4: Any = MISSING
    # [choice] the printed r2 = r4 = 0.2 read as both adaptation gains gamma and eta.
    gamma2: Any = MISSING
    gamma4: Any = MISSING
    eta2: Any = MISSING
    eta4: Any = MISSING
    sigma2: Any = MISSING
    sigma4: Any = MISSING
    delta2: Any = MISSING
    delta4: Any = MISSING  # not printed: taken equal to delta2
    # [choice] printed tau1, tau2, tau3 = 0.01, 3, 2 shifted by one index onto
    # the filters of alpha1, alpha2, alpha3 (tau2, tau3, tau4).
    tau2: Any = MISSING
    tau3: Any = MISSING
    tau4: Any = MISSING
    rbf: RBFConfig = field(default_factory=RBFConfig)
    # Initial weights; null = `weight_init` in every entry (the paper: ones).
    W0: Optional[List[float]] = None
    theta0: Optional[List[float]] = None
    weight_init: float = 1.0
    eps2_0: Any = MISSING
    eps4_0: Any = MISSING
    # [choice] "full": the networks stand in for all of f2, f4 (the default);
    # "residual": nominal f2, f4 are compensated, the networks learn the mismatch.
    nn_target: str = "full"
    # [choice] RBF inputs on an arm: "own" (x̂1, x̂3 of the joint, as in the paper) | "all" (every joint's).
    rbf_inputs: str = "own"
    tuned_for: Optional[str] = None  # the plant option these gains were tuned for (null: any)
    # The gains +experiment=tune searches: key of this controller -> its range (empty: not tunable).
    search: Dict[str, SearchRange] = _search()


@dataclass
class BacksteppingConfig:
    """Backstepping on the nominal model (docs/model.md §5); every alpha_i' by CasADi, exactly."""

    name: str = "backstepping"
    k1: Any = MISSING  # one number, or one per joint
    k2: Any = MISSING
    k3: Any = MISSING
    k4: Any = MISSING
    # "state": the true x (all four states measured); "observer": the Luenberger x̂.
    feedback: str = "state"
    tuned_for: Optional[str] = None  # the plant option these gains were tuned for (null: any)
    # The gains +experiment=tune searches: key of this controller -> its range (empty: not tunable).
    search: Dict[str, SearchRange] = _search()


@dataclass
class ESOConfig:
    """Extended-state-observer based control (docs/model.md §6, Talole et al. 2010)."""

    name: str = "eso"
    omega0: Any = MISSING  # observer bandwidth: beta from (s + omega0)^5 (one number, or one per joint)
    omegac: Any = MISSING  # controller bandwidth: k from (s + omegac)^4 (one number, or one per joint)
    # Explicit gains; null = the bandwidth placement above.
    beta: Optional[List[float]] = None  # [beta1 .. beta5]
    k: Optional[List[float]] = None  # [k1 .. k4], k1 multiplies (ẑ1 - yr)
    zhat0: List[float] = _list(0.0, 0.0, 0.0, 0.0, 0.0)  # ẑ1..ẑ5(0): five (every joint) or five per joint
    # [choice] on an arm: "matrix" B0 = D(0)^-1 K J^-1 | "diagonal" K_i / (D_ii(0) J_i) per joint.
    b0: str = "matrix"
    tuned_for: Optional[str] = None  # the plant option these gains were tuned for (null: any)
    # The gains +experiment=tune searches: key of this controller -> its range (empty: not tunable).
    search: Dict[str, SearchRange] = _search()


@dataclass
class SineReferenceConfig:
    """yr(t) = offset + amplitude sin(omega t + phase)."""

    kind: str = "sine"
    # Each: one number (every output), or one per output (joint).
    amplitude: Any = 1.0
    omega: Any = 1.0  # [rad/s]
    phase: Any = 0.0
    offset: Any = 0.0


@dataclass
class MultisineReferenceConfig:
    """yr(t) = offset + sum_k amplitudes[k] sin(omegas[k] t + phases[k]): smooth, all derivatives bounded."""

    kind: str = "multisine"
    amplitudes: List[float] = _list(0.6, 0.3, 0.1)
    omegas: List[float] = _list(0.5, 1.3, 2.1)  # [rad/s]
    phases: Optional[List[float]] = None  # null = zeros
    offset: float = 0.0


@dataclass
class SmoothStepReferenceConfig:
    """A step from ``initial`` to ``final`` over [t_start, t_start + duration].

    The transition is the smoothstep polynomial of degree 2 n + 1 with
    n = ``continuity``: yr and its first n derivatives are continuous and
    bounded, the (n+1)-th jumps, so the reference provides order n exactly.
    """

    kind: str = "smooth_step"
    initial: float = 0.0
    final: float = 1.0
    t_start: float = 1.0  # [s]
    duration: float = 2.0  # [s]
    continuity: int = 4


SUNDIALS_INTEGRATORS = ("cvodes", "idas")  # through CasADi; no compiler needed
COMPILED_INTEGRATORS = ("dopri5", "adams", "bdf")  # flexlab's own C drivers (flexlab.sim.native)


@dataclass
class SimConfig:
    """Integration of the closed loop and the output grid."""

    T: float = 20.0  # [choice] horizon not printed in the paper [s]
    dt: float = 0.01  # output grid step [s]
    # cvodes | idas (SUNDIALS via CasADi) | dopri5 | adams | bdf (compiled C drivers, need a C compiler)
    integrator: str = "cvodes"
    # Linear solver of the integrator's Newton iterations (a CasADi linsol plugin):
    # "lapacklu" (dense LU, fastest on this 27-state loop), "csparse", "qr".
    linear_solver: str = "lapacklu"
    # Tolerances of the adaptive integrators, at most LOOSEST_RTOL / LOOSEST_ATOL: looser
    # ones move the reported metrics in their third significant digit (rtol 1e-3 shifts the
    # paper run's final-window max|s1| by 0.8 %, 1e-4 by 0.3 %, 1e-5 by 0.04 %).
    rtol: float = 1e-9
    atol: float = 1e-11
    # Step attempts per chunk_s of the horizon, for every integrator (SUNDIALS: per chunk call).
    max_num_steps: int = 200000
    # A run is `diverged` once any closed-loop state leaves |.| <= bound.
    divergence_bound: float = 1e4
    # Length of one integrator call; the bound is checked between calls, so a
    # runaway stops within one chunk instead of taking the solver to overflow.
    chunk_s: float = 1.0
    # "auto": compile the loop to C with the system compiler (cached on disk,
    # see flexlab.sim.compile) when one is found; "never": CasADi's evaluator.
    compile: str = "auto"
    # Memory a run may hold for its output grid (states and logged signals) and its sensor-noise
    # samples; a horizon, grid or noise step beyond it is refused before the simulation [MiB].
    memory_budget_mib: float = 2048.0
    # null, or an integrator that repeats the run at rtol / 100, atol / 100: every claim judged again
    # and the headline metrics compared (flexlab.claims.crosscheck); a verdict that differs is "fragile".
    crosscheck: Optional[str] = None


LOOSEST_RTOL, LOOSEST_ATOL = 1e-4, 1e-6


@dataclass
class MetricsConfig:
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
    # In a multirun, skip a job whose folder already holds a complete result
    # for the same config hash (rerunning a killed sweep finishes it).
    resume: bool = True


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
    startup_trials: int = 10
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


@dataclass
class FlexlabConfig:
    """The whole composed configuration of one run."""

    plant: Any = MISSING
    scenario: Any = MISSING  # what a real rig adds: nominal | noise | disturbance | saturation | mismatch | sampled
    observer: ObserverConfig = MISSING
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
    # The user's specifications: name -> a signal temporal logic formula over the loop's logged signals
    # (docs/claims.md, "Specifications"), judged on every simulated run as claim "spec:<name>".
    specs: Dict[str, str] = field(default_factory=dict)
