"""One CasADi function for the whole closed loop: plant + observer + controller.

State X = [x (4), x̂ (4), controller states]; parameters p = the true plant
[I, J, K, MgL], so one built loop serves every sampled plant.  The observer
and the controller use the nominal model, fixed at build time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.config.validate import ConfigError
from flexlab.control import LoopSignals, controller_module
from flexlab.model import disturbance, sensor
from flexlab.model.actuator import saturation
from flexlab.model.observer import observer_rhs
from flexlab.model.observer_design import observer_gain
from flexlab.model.plant import PARAM_NAMES, STATE_NAMES, nominal_params, params_from_vector, plant_rhs, true_params
from flexlab.model.reference import make_reference

ESTIMATE_NAMES = tuple(f"xhat{i + 1}" for i in range(4))


@dataclass
class ClosedLoop:
    """The assembled loop: symbols, the ODE, the logged signals, the start point."""

    t: ca.SX
    X: ca.SX
    p: ca.SX
    rhs: ca.SX  # X' as an expression of (t, X, p)
    state_names: list[str]
    signal_names: list[str]
    signals: ca.Function  # (t, X, p) -> all logged signals, one column
    x0: np.ndarray
    p0: np.ndarray  # true plant parameters from the config
    u: ca.SX
    logged: dict[str, ca.SX]  # every logged signal as an expression of (t, X, p)
    # (x(0), x̂(0)) -> the whole closed-loop start, controller states started as its law says
    start_state: Callable[[np.ndarray, np.ndarray], np.ndarray]
    param_names: list[str] = field(default_factory=lambda: list(PARAM_NAMES))  # the entries of p

    @property
    def ode(self) -> ca.Function:
        return ca.Function("closed_loop", [self.t, self.X, self.p], [self.rhs], ["t", "X", "p"], ["Xdot"])


def check_reference_order(cfg: FlexlabConfig) -> None:
    """Refuse a reference that cannot provide the derivatives the controller needs."""
    needed = controller_module(cfg.controller).REFERENCE_ORDER
    provided = make_reference(cfg.reference).max_order
    if needed > provided:
        raise ConfigError("reference.kind", cfg.reference.kind,
                          f"provides yr derivatives up to order {provided}, but controller "
                          f"'{cfg.controller.name}' needs order {needed}")


def build_closed_loop(cfg: FlexlabConfig) -> ClosedLoop:
    """Build the symbolic closed loop of a validated config.

    The controller and the observer see the measured output y_meas = q1 + n(t)
    and command u_cmd; the plant receives the applied torque sat(u_cmd) plus the
    disturbance.  The logged ``y`` is the true q1 (tracking metrics use it),
    ``u`` the applied torque.
    """
    check_reference_order(cfg)
    module = controller_module(cfg.controller)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 4)
    xhat = ca.SX.sym("xhat", 4)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    y_meas = x[0] + sensor.noise(t, cfg.plant.noise, cfg.sim.T)
    nominal = nominal_params(cfg.plant)
    L = observer_gain(cfg.observer, nominal)
    reference = make_reference(cfg.reference)
    actuator = saturation(cfg.plant.actuator)
    signals = LoopSignals(t=t, y=y_meas, x=x, xhat=xhat, yr=reference.derivatives(t, module.REFERENCE_ORDER),
                          nominal=nominal, L=L, actuator=actuator)
    law = module.build(cfg.controller, signals)
    u = actuator(law.u)
    d_link, d_motor = disturbance.generalized_forces(t, cfg.plant.disturbance)

    X = ca.vertcat(x, xhat, law.state)
    rhs = ca.vertcat(plant_rhs(x, u + d_motor, params_from_vector(p), d_link),
                     observer_rhs(xhat, y_meas, u, L, nominal),
                     law.rhs)
    logged = {
        **{n: x[i] for i, n in enumerate(STATE_NAMES)},
        **{n: xhat[i] for i, n in enumerate(ESTIMATE_NAMES)},
        **{f"e{i + 1}": x[i] - xhat[i] for i in range(4)},
        "y": x[0], "y_meas": y_meas, "yr": signals.yr[0], "u": u, "u_cmd": law.u,
        "d": disturbance.torque(t, cfg.plant.disturbance),
        **law.internals,
    }
    signals_fn = ca.Function("signals", [t, X, p], [ca.vertcat(*logged.values())])

    at_start: dict[int, ca.Function] = {}  # expression id -> its function of (t, x, x̂, controller state)

    def start_state(x_start: np.ndarray, xhat_start: np.ndarray) -> np.ndarray:
        x_start, xhat_start = np.asarray(x_start, float), np.asarray(xhat_start, float)

        def evaluate(expr: ca.SX, state_value: np.ndarray) -> np.ndarray:
            if id(expr) not in at_start:
                at_start[id(expr)] = ca.Function("at_start", [t, x, xhat, law.state], [expr])
            return np.asarray(at_start[id(expr)](0.0, x_start, xhat_start, state_value)).ravel()

        return np.concatenate([x_start, xhat_start, law.initial_state(evaluate)])

    x0 = start_state(cfg.plant.x0, cfg.observer.xhat0)
    return ClosedLoop(
        t=t, X=X, p=p, rhs=rhs,
        state_names=[*STATE_NAMES, *ESTIMATE_NAMES, *law.state_names],
        signal_names=list(logged), signals=signals_fn,
        x0=x0, p0=np.asarray(true_params(cfg.plant), float), u=u, logged=logged, start_state=start_state,
    )
