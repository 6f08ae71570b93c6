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

import casadi as ca
import numpy as np

from flexlab.config.schema import (
    ActuatorConfig, ClaimsConfig, DisturbanceConfig, FlexlabConfig, MeasurementNoiseConfig, SampledScenario)
from flexlab.config.validate import ConfigError
from flexlab.control.base import ESO, LUENBERGER, EstimatePair, LoopSignals
from flexlab.model import disturbance, sensor
from flexlab.model.actuator import saturation
from flexlab.model.observer import gain_matrix, observer_rhs, per_block
from flexlab.model.observer_design import observer_gain
from flexlab.model.parameters import Parameters
from flexlab.model.plant import Signal
from flexlab.model.reference import make_reference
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
    def ode(self) -> ca.Function:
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
    """
    system = resolve(cfg)
    plant, controller = system.plant, system.controller
    P = Parameters(symbolic=runtime_params)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", plant.n_states)
    true, nominal = plant.params(P, nominal=False), plant.params(P, nominal=True)
    y_true = plant.output(x)
    noise, actuation, disturbed = realism(cfg)
    if noise.std != 0:
        _check_memory(cfg, "scenario.noise.sample_s", noise.sample_s,
                      (cfg.sim.T / noise.sample_s + 2) * plant.n_outputs * 3, "sensor-noise samples")
    y_meas = ca.SX.sym("y_meas", plant.n_outputs)
    u_in = ca.SX.sym("u_in", plant.n_inputs)
    reference = make_reference(P.view(cfg.reference, "reference"), plant.n_outputs)
    yr = reference.derivatives(t, controller.reference_order)
    actuator = saturation(P.view(actuation, "scenario.actuator"))

    estimator = controller.estimator()
    xhat = ca.SX.sym("xhat", 0)
    L = form = None
    observer_states: list[Signal] = []
    if estimator == LUENBERGER:
        form = plant.canonical_form(cfg.observer.coupling)
        xhat = ca.SX.sym("xhat", len(form.names))
        L = P.vector("observer.L_used", observer_gain(cfg.observer, form, plant.params(None, nominal=True)).ravel())
        observer_states = [Signal(s.name.replace("x", "xhat", 1), s.unit, f"estimate of {s.label}", "estimates")
                           for s in plant.states]
    sig = LoopSignals(t=t, y=y_meas, x=x, xhat=xhat if estimator == LUENBERGER else None,
                      yr=yr, plant=plant, nominal=nominal, form=form if estimator == LUENBERGER else None,
                      L=L, actuator=actuator, u_in=u_in)
    law = controller.build(P.view(cfg.controller, f"controller"), sig)
    if ca.depends_on(law.u, u_in):
        raise ValueError(f"controller '{controller.name}': its command u depends on the applied input u_in "
                         "(an algebraic loop); only its states' derivatives may use it")
    u_applied = actuator(law.u)
    forces = {}
    if disturbance.active(disturbed):
        d = disturbance.torque(t, P.view(disturbed, "scenario.disturbance"))
        forces[disturbed.channel] = d
    else:
        d = ca.SX(0)

    xi = ca.vertcat(xhat, law.state)
    X = ca.vertcat(x, xi)
    plant_rhs = plant.rhs(x, u_in, true, forces)
    parts_rhs = [observer_rhs(form, xhat, y_meas, u_in, gain_matrix(L, form), nominal)] \
        if estimator == LUENBERGER else []
    controller_rhs = ca.vertcat(*parts_rhs, law.rhs)

    outputs = tuple(o.name for o in plant.outputs)
    inputs = tuple(i.name for i in plant.inputs)
    logged: dict[str, ca.SX] = {s.name: x[i] for i, s in enumerate(plant.states)}
    estimates: list[EstimatePair] = []
    if estimator == LUENBERGER:
        logged.update({s.name: xhat[i] for i, s in enumerate(observer_states)})
        for i, (s, h) in enumerate(zip(plant.states, observer_states)):
            error = f"e{s.name[1:]}"
            logged[error] = x[i] - xhat[i]
            estimates.append(EstimatePair(h.name, s.name, error, s.unit, s.label))
    elif estimator == ESO:
        estimates = list(law.estimates)
        for pair in estimates:  # along the plant: y depends on x alone, and x' is the plant's
            logged[pair.true] = _output_derivative(y_true[pair.output], pair.derivative, x, plant_rhs, t)
        for pair in estimates:
            logged[pair.error] = logged[pair.true] - law.internals[pair.estimate]
    logged.update({o: y_true[j] for j, o in enumerate(outputs)})
    logged.update({m: y_meas[j] for j, m in enumerate(_derived(outputs, "y_meas"))})
    logged.update({r: yr[0][j] for j, r in enumerate(_derived(outputs, "yr"))})
    logged.update({name: u_in[j] for j, name in enumerate(inputs)})
    logged.update({f"{name}_cmd": law.u[j] for j, name in enumerate(inputs)})
    logged["d"] = d
    logged.update(law.internals)
    p = P.symbols
    parts = LoopParts(t=t, x=x, xi=xi, y_meas=y_meas, u_in=u_in, p=p, plant_rhs=plant_rhs, output=y_true,
                      controller_rhs=controller_rhs, u_cmd=law.u, u_applied=u_applied, logged=dict(logged))

    # The continuous loop: the controller sees y + n(t) and the plant (and the estimator) get sat(u_cmd).
    y_cont = y_true + sensor.noise(t, noise, cfg.sim.T, plant.n_outputs)
    u_cont = ca.substitute(u_applied, y_meas, y_cont)
    ctrl_start = law.initial_state if law.initial_state is not None else ca.SX.zeros(law.state.numel())
    closed = ca.substitute([ca.vertcat(plant_rhs, controller_rhs), ca.SX(ctrl_start), *logged.values(),
                            *law.steps.values()],
                           [ca.vertcat(y_meas, u_in)], [ca.vertcat(y_cont, u_cont)])
    rhs, ctrl_start = closed[0], closed[1]
    logged = dict(zip(logged, closed[2:2 + len(logged)]))
    steps = dict(zip(law.steps, closed[2 + len(logged):]))
    signals_fn = ca.Function("signals", [t, X, p], [ca.vertcat(*logged.values())])

    x_start, xhat_start = ca.SX.sym("x_start", x.numel()), ca.SX.sym("xhat_start", xhat.numel())
    ctrl_start = ca.substitute(ca.substitute(ctrl_start, ca.vertcat(x, xhat), ca.vertcat(x_start, xhat_start)), t, 0)
    start = ca.Function("start", [x_start, xhat_start, p], [ca.vertcat(x_start, xhat_start, ctrl_start)])

    layout = LoopLayout(
        plant=plant.name, plant_kind=plant.kind, controller=controller.name, estimator=estimator,
        outputs=outputs, references=_derived(outputs, "yr"), measured=_derived(outputs, "y_meas"),
        inputs=inputs, commands=tuple(f"{i}_cmd" for i in inputs),
        states=(*plant.states, *observer_states, *law.states), estimates=tuple(estimates),
        plant_states=tuple(plant.states), input_signals=tuple(plant.inputs), output_signals=tuple(plant.outputs),
        steps=tuple(law.steps))
    check_signal_bounds(cfg, layout)
    _check_memory(cfg, "sim.dt", cfg.sim.dt, (cfg.sim.T / cfg.sim.dt + 1) * (X.numel() + len(logged)) * 2,
                  f"numbers on the output grid ({X.numel()} states and {len(logged)} logged signals per sample)")
    xhat0 = per_block(cfg.observer.xhat0, form.blocks, form.block_size, "observer.xhat0").ravel() \
        if estimator == LUENBERGER else np.zeros(0)
    loop = ClosedLoop(
        t=t, X=X, p=p, rhs=rhs, state_names=[s.name for s in layout.states], signal_names=list(logged),
        signals=signals_fn, x0=np.zeros(X.numel()), p0=P.values, param_names=P.names, param_slices=P.slices(),
        u=u_cont, logged=logged, start=start, layout=layout, system=system, steps=steps,
        error_matrix=law.error_matrix, parts=parts, sampling=sampling(cfg),
        plant_x0=plant.x0(), xhat0=xhat0)
    loop.x0 = loop.start_for(loop.p0)
    return loop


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


def _output_derivative(y: ca.SX, order: int, X: ca.SX, rhs: ca.SX, t: ca.SX) -> ca.SX:
    """The ``order``-th time derivative of ``y`` along the closed loop X' = rhs(t, X) (exact, by CasADi)."""
    for _ in range(order):
        y = ca.mtimes(ca.jacobian(y, X), rhs) + ca.jacobian(y, t)
    return y
