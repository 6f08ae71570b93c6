"""Structured-config schemas: the typed shape of every Hydra config group.

Each dataclass backs one group in ``conf/``; the YAML options of a group list
their schema first in their defaults list, so a misspelled key or a value of
the wrong type fails when Hydra composes the config, before any work starts.
Physical ranges (positivity, lengths, finiteness) are checked separately by
:func:`flexlab.config.validate.validate`, which names the key and the range.

Defaults are the values of ``shared/spec/equations.md`` §4; every **[choice]**
of the spec is an option here with the spec's reading as default.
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


@dataclass
class PlantConfig:
    """Single-link flexible joint (Spong model), true parameters (spec §1)."""

    name: str = "paper"
    I: float = 1.0  # link inertia [kg m^2]
    J: float = 1.0  # motor inertia [kg m^2]
    K: float = 40.0  # joint stiffness [N m/rad]
    MgL: float = 5.0  # gravity torque coefficient [N m]
    x0: List[float] = _list(0.0, 0.0, 0.0, 0.0)  # [q1, q1', q2, q2']
    nominal: NominalParams = field(default_factory=NominalParams)
    source: str = ""  # where the numbers come from
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    noise: MeasurementNoiseConfig = field(default_factory=MeasurementNoiseConfig)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)


@dataclass
class ObserverConfig:
    """Luenberger observer in the paper's canonical form (spec §2)."""

    name: str = "luenberger"
    L: List[float] = _list(12.0, 40.0, -6.0, -32.0)
    # [choice] "minus_L_in_A": A = [-L | shift], observer adds +L y (spec default);
    # "plus_L_in_A": A = [L3 I3; l4 0], observer adds -L y (every result with L negated).
    sign_convention: str = "minus_L_in_A"
    xhat0: List[float] = _list(0.0, 0.5, 0.5, 0.5)
    # "paper": use L above; "placed": python-control `place` on the linearisation
    # (A0 + dF/dX(0), C) with `poles` (L above is then ignored).
    gain: str = "paper"
    # Distinct real poles of A0 + dF/dX(0) - L C for gain=placed.  Fast enough that
    # A itself is also Hurwitz (slower poles leave A unstable: see the P1 claim).
    poles: List[float] = _list(-16.0, -17.0, -18.0, -19.0)


@dataclass
class RBFConfig:
    """Gaussian RBF network phi_j(Z) = exp(-||Z - c_j||^2 / den), Z = [xhat1, xhat3]."""

    # Explicit centres (N x 2); null = `nodes` centres evenly on the diagonal
    # c_j = [v_j, v_j], v_j spanning `span` (the paper's printed [-3 ... 3]).
    centres: Optional[List[List[float]]] = None
    nodes: int = 7
    span: List[float] = _list(-3.0, 3.0)
    width: float = 0.5  # b
    # [choice] "2b2": den = 2 b^2 (spec default); "b2": den = b^2.
    denominator: str = "2b2"


@dataclass
class NNDSCConfig:
    """The paper's adaptive neural dynamic-surface controller (spec §3)."""

    name: str = "nn_dsc"
    c1: float = 4.5
    c2: float = 3.5
    c3: float = 2.5
    c4: float = 9.0
    # [choice] the printed r2 = r4 = 0.2 read as both adaptation gains gamma and eta.
    gamma2: float = 0.2
    gamma4: float = 0.2
    eta2: float = 0.2
    eta4: float = 0.2
    sigma2: float = 0.01
    sigma4: float = 0.01
    delta2: float = 0.3
    delta4: float = 0.3  # not printed: taken equal to delta2
    # [choice] printed tau1, tau2, tau3 = 0.01, 3, 2 shifted by one index onto
    # the filters of alpha1, alpha2, alpha3 (tau2, tau3, tau4).
    tau2: float = 0.01
    tau3: float = 3.0
    tau4: float = 2.0
    rbf: RBFConfig = field(default_factory=RBFConfig)
    # Initial weights; null = `weight_init` in every entry (the paper: ones).
    W0: Optional[List[float]] = None
    theta0: Optional[List[float]] = None
    weight_init: float = 1.0
    eps2_0: float = 0.01
    eps4_0: float = 0.01
    # [choice] "full": the networks stand in for all of f2, f4 (spec default);
    # "residual": nominal f2, f4 are compensated, the networks learn the mismatch.
    nn_target: str = "full"


@dataclass
class BacksteppingConfig:
    """Backstepping on the nominal model (spec §5); every alpha_i' by CasADi, exactly."""

    name: str = "backstepping"
    k1: float = 4.0
    k2: float = 4.0
    k3: float = 4.0
    k4: float = 4.0
    # "state": the true x (all four states measured); "observer": the Luenberger x̂.
    feedback: str = "state"


@dataclass
class ESOConfig:
    """Extended-state-observer based control (spec §6, Talole et al. 2010)."""

    name: str = "eso"
    omega0: float = 40.0  # observer bandwidth: beta from (s + omega0)^5
    omegac: float = 6.0  # controller bandwidth: k from (s + omegac)^4
    # Explicit gains; null = the bandwidth placement above.
    beta: Optional[List[float]] = None  # [beta1 .. beta5]
    k: Optional[List[float]] = None  # [k1 .. k4], k1 multiplies (ẑ1 - yr)
    zhat0: List[float] = _list(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class SineReferenceConfig:
    """yr(t) = offset + amplitude sin(omega t + phase)."""

    kind: str = "sine"
    amplitude: float = 1.0
    omega: float = 1.0  # [rad/s]
    phase: float = 0.0
    offset: float = 0.0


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
    rtol: float = 1e-9
    atol: float = 1e-11
    max_num_steps: int = 200000
    # A run is `diverged` once any closed-loop state leaves |.| <= bound.
    divergence_bound: float = 1e4
    # Length of one integrator call; the bound is checked between calls, so a
    # runaway stops within one chunk instead of taking the solver to overflow.
    chunk_s: float = 1.0
    # "auto": compile the loop to C with the system compiler (cached on disk,
    # see flexlab.sim.compile) when one is found; "never": CasADi's evaluator.
    compile: str = "auto"


@dataclass
class MetricsConfig:
    final_window_s: float = 5.0  # metrics "..._final" are over [T - window, T]


@dataclass
class ClaimsConfig:
    """Thresholds and options of the claim checks P1-P5 (spec §7)."""

    # P4: |s1| over the final window must stay below this [rad].
    tracking_tol: float = 0.05
    # P5: every |e_i| over the final window must stay below this (rad or rad/s).
    estimation_tol: float = 0.01
    # P3: sup-norm bound per signal group (states, estimates, DSC filters, weight-vector
    # norms, robust-term estimates eps_hat, input u); a group the controller lacks is skipped.
    signal_bounds: Dict[str, float] = field(default_factory=lambda: {
        "states": 50.0, "estimates": 50.0, "filters": 100.0, "weights": 100.0,
        "robust_terms": 100.0, "input": 500.0})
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
    seed: int = 0
    # P2b: the polytopic LMI, maximised over alpha by bisection.
    lmi_solver: str = "CLARABEL"  # CLARABEL | SCS (through cvxpy)
    lmi_alpha_tol: float = 1e-4  # bisection stops when the alpha bracket is this narrow [1/s]
    lmi_max_condition: float = 1e6  # I <= P <= this * I keeps the LMI well conditioned
    # P2c: log||E(t)|| is compared with the certificate only where ||E|| is above this.
    decay_noise_floor: float = 1e-7
    decay_rtol: float = 1e-3  # a simulated rate below alpha (1 - decay_rtol) refutes it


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
    workers: int = 0  # processes; 0 = every core
    flush_every: int = 50  # rows per write to the streamed table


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


@dataclass
class FlexlabConfig:
    """The whole composed configuration of one run."""

    plant: PlantConfig = MISSING
    observer: ObserverConfig = MISSING
    controller: Any = MISSING
    reference: Any = MISSING
    sim: SimConfig = MISSING
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    claims: ClaimsConfig = field(default_factory=ClaimsConfig)
    run: RunConfig = field(default_factory=RunConfig)
    comparison: Optional[ComparisonConfig] = None  # set: the job is a comparison of variants
    montecarlo: Optional[MonteCarloConfig] = None  # set by +experiment=montecarlo*
