"""One CasADi function for the whole closed loop: plant + estimator + controller, from their declarations.

State X = [plant state, Luenberger estimate (when the controller uses the
observer), controller states]; ``p`` = every runtime parameter of the loop
(the plant's true parameters, the nominal model the observer and controller
use, observer gain, reference and controller numbers: see
:mod:`flexlab.model.parameters`), so one built (and compiled) loop serves
every sampled plant and every swept gain of the same structure.

Nothing here names a state by index: sizes, names, units and P3 groups come
from the plant model and the controller's law, and the result's
:class:`LoopLayout` tells every later layer (metrics, claims, figures,
reports) what the loop holds.  The estimator and controller are built on
symbols for the measured output and the applied input (:class:`LoopParts`);
the continuous loop closes them, a digital implementation
(:mod:`flexlab.sim.sampled`) samples and holds them.  What a real rig adds
(noise, disturbance, torque limit, mismatch, sampling) is the ``scenario``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from flexlab.config.schema import DIVERGENCE_BOUNDS, ClaimsConfig, FlexlabConfig
from flexlab.control.base import ESO, LUENBERGER, EstimatePair, LoopSignals
from flexlab.model import disturbance, sensor
from flexlab.model.actuator import ActuatorConfig, saturation
from flexlab.model.disturbance import DisturbanceConfig
from flexlab.model.observer import gain_matrix, observer_rhs, per_block
from flexlab.model.observer_design import observer_gain
from flexlab.model.parameters import Parameters
from flexlab.model.plant import Signal
from flexlab.model.reference import make_reference
from flexlab.model.sampling import SampledScenario
from flexlab.model.sensor import MeasurementNoiseConfig
from flexlab.registry.rules import ConfigError
from flexlab.system import System, resolve


@dataclass(frozen=True)
class LoopLayout:
    """What a loop is made of, by name: what metrics, claims, figures and reports read."""

    plant: str  # the plant preset's name
    plant_kind: str
    controller: str
    estimator: str | None  # "luenberger" | "eso" | None (state feedback)
    outputs: tuple[str, ...]  # true outputs y (what tracking is measured on)
    references: tuple[str, ...]  # yr, one per output
    measured: tuple[str, ...]  # y_meas (what the observer and controller see)
    inputs: tuple[str, ...]  # applied torques u
    commands: tuple[str, ...]  # commanded torques u_cmd
    states: tuple[Signal, ...]  # every loop state with its P3 group
    estimates: tuple[EstimatePair, ...]  # what the estimator in the loop estimates
    plant_states: tuple[Signal, ...]
    input_signals: tuple[Signal, ...]
    output_signals: tuple[Signal, ...]
    steps: tuple[str, ...] = ()  # the controller's design steps (P6)

    @property
    def estimation_errors(self) -> tuple[str, ...]:
        """The logged estimation errors (true − estimate) of the estimator in the loop: what P5 judges."""
        return tuple(pair.error for pair in self.estimates)


@dataclass(frozen=True)
class LoopParts:
    """The loop cut where a digital implementation cuts it: the continuous plant, told the applied input
    ``u_in``, and the estimator + controller (state ``xi``), fed the measured output ``y_meas``.

    Every expression is the one the continuous loop is closed from (it substitutes y_meas = y + n(t),
    u_in = sat(u_cmd)); ``x`` enters the controller's expressions only for a state-feedback law.
    """

    t: ca.SX
    x: ca.SX  # plant state
    xi: ca.SX  # estimator and controller states (x̂, then the law's)
    y_meas: ca.SX  # symbol: what the estimator and controller see
    u_in: ca.SX  # symbol: the applied input (the plant's, and what the estimator is told)
    p: ca.SX
    plant_rhs: ca.SX  # x'(t, x, u_in, p), disturbance included
    output: ca.SX  # y = h(x), the true output
    controller_rhs: ca.SX  # xi'(t, x, xi, y_meas, u_in, p)
    u_cmd: ca.SX  # the law's command (t, x, xi, y_meas, p)
    u_applied: ca.SX  # sat(u_cmd)
    logged: dict[str, ca.SX]  # every logged signal as an expression of (t, x, xi, y_meas, u_in, p)


@dataclass
class ClosedLoop:
    """The assembled loop: symbols, the ODE, the logged signals, the start point, its layout."""

    t: ca.SX
    X: ca.SX
    p: ca.SX
    rhs: ca.SX  # X' as an expression of (t, X, p)
    state_names: list[str]
    signal_names: list[str]
    signals: ca.Function  # (t, X, p) -> all logged signals, one column
    x0: np.ndarray
    p0: np.ndarray  # the runtime parameters' values from the config
    param_names: list[str]  # one per entry of p
    param_slices: dict[str, slice]  # config key -> its entries in p
    u: ca.SX
    logged: dict[str, ca.SX]  # every logged signal as an expression of (t, X, p)
    start: ca.Function  # (x(0), x̂(0), p) -> the whole closed-loop start
    layout: LoopLayout
    system: System
    steps: dict[str, ca.SX] = field(default_factory=dict)  # the controller's design steps (P6)
    error_matrix: ca.SX | None = None  # the ESO's error matrix, as an expression of p
    parts: LoopParts | None = None  # plant and controller apart (a digital implementation samples them)
    sampling: SampledScenario | None = None  # set: simulate the digital implementation, not the ODE
    plant_x0: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the config's plant start
    xhat0: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the config's observer start (if any)

    @property
    def state_groups(self) -> tuple[str, ...]:
        """Each state's P3 group, in state order (what its divergence bound is looked up by)."""
        return tuple(s.group for s in self.layout.states)

    @property
    def ode(self) -> ca.Function:
        """X' = f(t, X, p) as one CasADi function."""
        return ca.Function("closed_loop", [self.t, self.X, self.p], [self.rhs], ["t", "X", "p"], ["Xdot"])

    def start_state(self, x_start, xhat_start=None, p: np.ndarray | None = None) -> np.ndarray:
        """The whole closed-loop start from the plant's (and the observer's) start, controller states
        started as its law says, for the runtime parameters ``p`` (default: the config's)."""
        xhat_start = np.zeros(0) if xhat_start is None else xhat_start
        p = self.p0 if p is None else p
        return np.asarray(self.start(np.asarray(x_start, float), np.asarray(xhat_start, float), p)).ravel()

    def start_for(self, p: np.ndarray) -> np.ndarray:
        """The config's start (plant, observer) with the controller states started for the runtime
        parameters ``p`` (a filter starts on its input, which depends on the gains)."""
        return self.start_state(self.plant_x0, self.xhat0, p)

    def param(self, key: str) -> slice:
        """Where the runtime parameter ``key`` (e.g. ``plant.K``) sits in ``p``."""
        try:
            return self.param_slices[key]
        except KeyError:
            raise KeyError(f"{key!r} is not a runtime parameter of this loop") from None

    def with_params(self, values: dict[str, float], p: np.ndarray | None = None) -> np.ndarray:
        """A copy of ``p`` (default p0) with some parameters set, e.g. ``{"plant.K": 36.0}``."""
        out = np.array(self.p0 if p is None else p, float)
        for key, value in values.items():
            out[self.param(key)] = value
        return out

    def evaluate(self, expr: ca.SX, p: np.ndarray | None = None) -> np.ndarray:
        """A numeric value of an expression of the runtime parameters alone."""
        return np.asarray(ca.Function("at_p", [self.p], [expr])(self.p0 if p is None else p))


def realism(cfg: FlexlabConfig) -> tuple[MeasurementNoiseConfig, ActuatorConfig, DisturbanceConfig]:
    """The scenario's sensor noise, actuator limit and disturbance settings (off where it has none)."""
    scenario = getattr(cfg, "scenario", None)
    return (getattr(scenario, "noise", None) or MeasurementNoiseConfig(),
            getattr(scenario, "actuator", None) or ActuatorConfig(),
            getattr(scenario, "disturbance", None) or DisturbanceConfig())


def sampling(cfg: FlexlabConfig) -> SampledScenario | None:
    """The digital implementation the scenario asks for, or None (continuous time)."""
    scenario = getattr(cfg, "scenario", None)
    return scenario if isinstance(scenario, SampledScenario) else None


def _derived(outputs, prefix: str) -> tuple[str, ...]:
    """Names beside the outputs y, y_1, ...: ``prefix`` + what follows the 'y' (yr, yr_1, y_meas_1 ...)."""
    return tuple(f"{prefix}{o[1:]}" for o in outputs)


@dataclass(frozen=True)
class _Symbols:
    """The loop's time, plant state, the symbols the controller sees and is told, and the plant's parameters."""

    t: ca.SX
    x: ca.SX
    y_true: ca.SX  # y = h(x), the true output
    y_meas: ca.SX  # symbol: what the estimator and controller see
    u_in: ca.SX  # symbol: the applied input
    true: Any  # the plant's true parameters
    nominal: Any  # the nominal model the observer and controller use


@dataclass(frozen=True)
class _Observer:
    """The Luenberger observer in the loop, or none (an empty estimate and no states)."""

    xhat: ca.SX
    form: Any  # the canonical form it is built on (None: no observer)
    L: Any  # its gain, as runtime parameters (None: no observer)
    states: list[Signal]


def build_closed_loop(cfg: FlexlabConfig, runtime_params: bool = True) -> ClosedLoop:
    """Build the symbolic closed loop of a validated config.

    The controller and the observer see the measured output y_meas and are told
    the applied input u_in; the plant receives u_in plus the disturbance.  Both
    are symbols first (the loop's :class:`LoopParts`, which a digital
    implementation samples and holds); the continuous loop then closes them:
    y_meas = y + n(t), u_in = sat(u_cmd).  The logged ``y`` is the true output
    (tracking metrics use it), ``u`` the applied torque.  ``runtime_params=False``
    folds every number into the expressions instead (the same loop, for
    measuring law sizes and for cross-checks); ``p`` is then empty.

    The steps run in this order because the runtime parameters ``p`` are numbered as they are
    first used: plant, reference, actuator, observer gain, controller, disturbance.
    """
    system = resolve(cfg)
    plant, controller = system.plant, system.controller
    P = Parameters(symbolic=runtime_params)
    noise, actuation, disturbed = realism(cfg)
    sym = _symbols(plant, P)
    if noise.std != 0:
        _check_memory(cfg, "scenario.noise.sample_s", noise.sample_s,
                      (cfg.sim.T / noise.sample_s + 2) * plant.n_outputs * 3, "sensor-noise samples")
    yr = make_reference(P.view(cfg.reference, "reference"), plant.n_outputs).derivatives(
        sym.t, controller.reference_order)
    actuator = saturation(P.view(actuation, "scenario.actuator"))
    estimator = controller.estimator()
    observer = _observer(cfg, plant, P, estimator)
    law = _law(cfg, plant, controller, P, sym, yr, observer, actuator)
    u_applied = actuator(law.u)
    forces, d = _disturbance(disturbed, sym.t, P)

    xi = ca.vertcat(observer.xhat, law.state)
    X = ca.vertcat(sym.x, xi)
    plant_rhs = plant.rhs(sym.x, sym.u_in, sym.true, forces)
    observer_rhs_ = [observer_rhs(observer.form, observer.xhat, sym.y_meas, sym.u_in,
                                  gain_matrix(observer.L, observer.form), sym.nominal)] \
        if estimator == LUENBERGER else []
    controller_rhs = ca.vertcat(*observer_rhs_, law.rhs)
    logged, estimates = _logged_signals(plant, sym, yr, observer, law, estimator, plant_rhs, d)
    p = P.symbols
    parts = LoopParts(t=sym.t, x=sym.x, xi=xi, y_meas=sym.y_meas, u_in=sym.u_in, p=p, plant_rhs=plant_rhs,
                      output=sym.y_true, controller_rhs=controller_rhs, u_cmd=law.u, u_applied=u_applied,
                      logged=dict(logged))
    rhs, ctrl_start, logged, steps, u_cont = _close(cfg, plant, sym, noise, u_applied, plant_rhs, controller_rhs,
                                                    law, logged)
    signals_fn = ca.Function("signals", [sym.t, X, p], [ca.vertcat(*logged.values())])
    start = _start_function(sym, observer.xhat, ctrl_start, p)
    layout = _layout(plant, controller, estimator, observer, law, estimates)
    check_signal_bounds(cfg, layout)
    check_divergence_bounds(cfg, layout)
    _check_memory(cfg, "sim.dt", cfg.sim.dt, (cfg.sim.T / cfg.sim.dt + 1) * (X.numel() + len(logged)) * 2,
                  f"numbers on the output grid ({X.numel()} states and {len(logged)} logged signals per sample)")
    xhat0 = per_block(cfg.observer.xhat0, observer.form.blocks, observer.form.block_size, "observer.xhat0").ravel() \
        if estimator == LUENBERGER else np.zeros(0)
    loop = ClosedLoop(
        t=sym.t, X=X, p=p, rhs=rhs, state_names=[s.name for s in layout.states], signal_names=list(logged),
        signals=signals_fn, x0=np.zeros(X.numel()), p0=P.values, param_names=P.names, param_slices=P.slices(),
        u=u_cont, logged=logged, start=start, layout=layout, system=system, steps=steps,
        error_matrix=law.error_matrix, parts=parts, sampling=sampling(cfg),
        plant_x0=plant.x0(), xhat0=xhat0)
    loop.x0 = loop.start_for(loop.p0)
    return loop


def _symbols(plant, P: Parameters) -> _Symbols:
    """Time, the plant's state and output, the measured-output and applied-input symbols, the plant's parameters.

    Why symbols for y_meas and u_in: the estimator and controller are built once on them, and each
    implementation closes them its own way (the continuous loop here, a sampled one in sim.sampled).
    """
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", plant.n_states)
    true, nominal = plant.params(P, nominal=False), plant.params(P, nominal=True)
    y_true = plant.output(x)
    y_meas = ca.SX.sym("y_meas", plant.n_outputs)
    u_in = ca.SX.sym("u_in", plant.n_inputs)
    return _Symbols(t, x, y_true, y_meas, u_in, true, nominal)


def _observer(cfg: FlexlabConfig, plant, P: Parameters, estimator: str | None) -> _Observer:
    """The Luenberger observer when the controller asks for it: its states (group ``estimates``) and its gain.

    The gain is designed from the nominal model (``observer.*``) and enters the loop as runtime
    parameters, so a swept or sampled gain reuses the built loop.
    """
    if estimator != LUENBERGER:
        return _Observer(ca.SX.sym("xhat", 0), None, None, [])
    form = plant.canonical_form(cfg.observer.coupling)
    xhat = ca.SX.sym("xhat", len(form.names))
    L = P.vector("observer.L_used", observer_gain(cfg.observer, form, plant.params(None, nominal=True)).ravel())
    states = [Signal(s.name.replace("x", "xhat", 1), s.unit, f"estimate of {s.label}", "estimates")
              for s in plant.states]
    return _Observer(xhat, form, L, states)


def _law(cfg: FlexlabConfig, plant, controller, P: Parameters, sym: _Symbols, yr, observer: _Observer,
         actuator):
    """The controller's law built on the loop's symbols; refused if its command depends on the applied input.

    Why the refusal: u = f(u_in) with u_in = sat(u) is an algebraic loop that neither the continuous
    nor the sampled implementation can close; only the law's state derivatives may use u_in.
    """
    uses_observer = controller.estimator() == LUENBERGER
    sig = LoopSignals(t=sym.t, y=sym.y_meas, x=sym.x, xhat=observer.xhat if uses_observer else None,
                      yr=yr, plant=plant, nominal=sym.nominal,
                      form=observer.form if uses_observer else None, L=observer.L, actuator=actuator, u_in=sym.u_in)
    law = controller.build(P.view(cfg.controller, "controller"), sig)
    if ca.depends_on(law.u, sym.u_in):
        raise ValueError(f"controller '{controller.name}': its command u depends on the applied input u_in "
                         "(an algebraic loop); only its states' derivatives may use it")
    return law


def _disturbance(disturbed: DisturbanceConfig, t: ca.SX, P: Parameters) -> tuple[dict[str, ca.SX], ca.SX]:
    """The scenario's disturbance torque on its channel (``forces`` for the plant) and the logged ``d`` (0 if off)."""
    if not disturbance.active(disturbed):
        return {}, ca.SX(0)
    d = disturbance.torque(t, P.view(disturbed, "scenario.disturbance"))
    return {disturbed.channel: d}, d


def _logged_signals(plant, sym: _Symbols, yr, observer: _Observer, law, estimator: str | None, plant_rhs: ca.SX,
                    d: ca.SX) -> tuple[dict[str, ca.SX], list[EstimatePair]]:
    """Every logged signal by name, as an expression of (t, x, xi, y_meas, u_in, p), and the estimator's pairs.

    Plant states, the observer's estimates and errors (or the ESO's true quantities and errors, the
    true ones derived along the plant), outputs, measured outputs, references, applied and commanded
    inputs, the disturbance, then the law's internals: what metrics, claims and figures read by name.
    """
    x, y_true = sym.x, sym.y_true
    outputs = tuple(o.name for o in plant.outputs)
    inputs = tuple(i.name for i in plant.inputs)
    logged: dict[str, ca.SX] = {s.name: x[i] for i, s in enumerate(plant.states)}
    estimates: list[EstimatePair] = []
    if estimator == LUENBERGER:
        xhat = observer.xhat
        logged.update({s.name: xhat[i] for i, s in enumerate(observer.states)})
        for i, (s, h) in enumerate(zip(plant.states, observer.states)):
            error = f"e{s.name[1:]}"
            logged[error] = x[i] - xhat[i]
            estimates.append(EstimatePair(h.name, s.name, error, s.unit, s.label))
    elif estimator == ESO:
        estimates = list(law.estimates)
        for pair in estimates:  # along the plant: y depends on x alone, and x' is the plant's
            logged[pair.true] = _output_derivative(y_true[pair.output], pair.derivative, x, plant_rhs, sym.t)
        for pair in estimates:
            logged[pair.error] = logged[pair.true] - law.internals[pair.estimate]
    logged.update({o: y_true[j] for j, o in enumerate(outputs)})
    logged.update({m: sym.y_meas[j] for j, m in enumerate(_derived(outputs, "y_meas"))})
    logged.update({r: yr[0][j] for j, r in enumerate(_derived(outputs, "yr"))})
    logged.update({name: sym.u_in[j] for j, name in enumerate(inputs)})
    logged.update({f"{name}_cmd": law.u[j] for j, name in enumerate(inputs)})
    logged["d"] = d
    logged.update(law.internals)
    return logged, estimates


def _close(cfg: FlexlabConfig, plant, sym: _Symbols, noise: MeasurementNoiseConfig, u_applied: ca.SX,
           plant_rhs: ca.SX, controller_rhs: ca.SX, law, logged: dict[str, ca.SX]):
    """The continuous loop: y_meas = y + n(t) and u_in = sat(u_cmd) substituted into every expression.

    Returns (X', the controller's start expression, the logged signals, the design steps, the applied
    input), each now an expression of (t, X, p).  One substitution for all of them, so they share
    one expression graph.
    """
    y_cont = sym.y_true + sensor.noise(sym.t, noise, cfg.sim.T, plant.n_outputs)
    u_cont = ca.substitute(u_applied, sym.y_meas, y_cont)
    ctrl_start = law.initial_state if law.initial_state is not None else ca.SX.zeros(law.state.numel())
    closed = ca.substitute([ca.vertcat(plant_rhs, controller_rhs), ca.SX(ctrl_start), *logged.values(),
                            *law.steps.values()],
                           [ca.vertcat(sym.y_meas, sym.u_in)], [ca.vertcat(y_cont, u_cont)])
    rhs, ctrl_start = closed[0], closed[1]
    closed_logged = dict(zip(logged, closed[2:2 + len(logged)]))
    steps = dict(zip(law.steps, closed[2 + len(logged):]))
    return rhs, ctrl_start, closed_logged, steps, u_cont


def _start_function(sym: _Symbols, xhat: ca.SX, ctrl_start: ca.SX, p: ca.SX) -> ca.Function:
    """(x(0), x̂(0), p) -> the whole closed-loop start, the controller states started as its law says at t = 0.

    A function of p because a filter starts on its input, which depends on the gains.
    """
    x_start, xhat_start = ca.SX.sym("x_start", sym.x.numel()), ca.SX.sym("xhat_start", xhat.numel())
    ctrl_start = ca.substitute(ca.substitute(ctrl_start, ca.vertcat(sym.x, xhat), ca.vertcat(x_start, xhat_start)),
                               sym.t, 0)
    return ca.Function("start", [x_start, xhat_start, p], [ca.vertcat(x_start, xhat_start, ctrl_start)])


def _layout(plant, controller, estimator: str | None, observer: _Observer, law,
            estimates: list[EstimatePair]) -> LoopLayout:
    """The loop's :class:`LoopLayout`: every name the later layers read, with each state's P3 group."""
    outputs = tuple(o.name for o in plant.outputs)
    inputs = tuple(i.name for i in plant.inputs)
    return LoopLayout(
        plant=plant.name, plant_kind=plant.kind, controller=controller.name, estimator=estimator,
        outputs=outputs, references=_derived(outputs, "yr"), measured=_derived(outputs, "y_meas"),
        inputs=inputs, commands=tuple(f"{i}_cmd" for i in inputs),
        states=(*plant.states, *observer.states, *law.states), estimates=tuple(estimates),
        plant_states=tuple(plant.states), input_signals=tuple(plant.inputs), output_signals=tuple(plant.outputs),
        steps=tuple(law.steps))


def _check_memory(cfg: FlexlabConfig, key: str, value: float, numbers: float, what: str) -> None:
    """Refuse, before the simulation, a run that would hold more than ``sim.memory_budget_mib``."""
    mib = numbers * 8 / 2**20
    if mib > cfg.sim.memory_budget_mib:
        raise ConfigError(key, value, f"needs about {mib:.3g} MiB for {what} with sim.T = {cfg.sim.T:g} s, beyond "
                          f"sim.memory_budget_mib = {cfg.sim.memory_budget_mib:g}")


def check_signal_bounds(cfg: FlexlabConfig, layout: LoopLayout) -> None:
    """Every P3 group of the loop has a bound in ``claims.signal_bounds``, and every bound names a group
    that this loop or the default set has (a misspelled group would otherwise bound nothing)."""
    groups = {s.group for s in layout.states} | {"input"}
    bounds = cfg.claims.signal_bounds
    missing = sorted(g for g in groups if g not in bounds)
    if missing:
        raise ConfigError("claims.signal_bounds", dict(bounds),
                          f"has no bound for the signal group(s) {missing} of this loop's states")
    known = groups | set(ClaimsConfig().signal_bounds)
    unknown = sorted(set(bounds) - known)
    if unknown:
        raise ConfigError(f"claims.signal_bounds.{unknown[0]}", bounds[unknown[0]],
                          f"is not a signal group; the groups are {sorted(known)}")


def check_divergence_bounds(cfg: FlexlabConfig, layout: LoopLayout) -> None:
    """Every group of the loop's states has a bound in ``sim.divergence_bounds`` (unless the one
    ``sim.divergence_bound`` is set), and every bound there names a state group of this loop or the
    default set; the input is no state (P3 bounds it, through ``claims.signal_bounds.input``)."""
    if cfg.sim.divergence_bound is not None:
        return
    groups = {s.group for s in layout.states}
    bounds = cfg.sim.divergence_bounds
    missing = sorted(g for g in groups if g not in bounds)
    if missing:
        raise ConfigError("sim.divergence_bounds", dict(bounds),
                          f"has no bound for the signal group(s) {missing} of this loop's states")
    known = groups | set(DIVERGENCE_BOUNDS)
    unknown = sorted(set(bounds) - known)
    if unknown:
        why = ("the input is not a state: the integration bounds states, P3 bounds the input "
               "(claims.signal_bounds.input)") if unknown[0] == "input" else "is not a group of states"
        raise ConfigError(f"sim.divergence_bounds.{unknown[0]}", bounds[unknown[0]],
                          f"{why}; the groups are {sorted(known)}")


def _output_derivative(y: ca.SX, order: int, X: ca.SX, rhs: ca.SX, t: ca.SX) -> ca.SX:
    """The ``order``-th time derivative of ``y`` along the closed loop X' = rhs(t, X) (exact, by CasADi)."""
    for _ in range(order):
        y = ca.mtimes(ca.jacobian(y, X), rhs) + ca.jacobian(y, t)
    return y
