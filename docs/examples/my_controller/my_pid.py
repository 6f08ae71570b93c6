"""A user's controller for flexlab: PD on the motor side with gravity compensation, plus integral action.

For a flexible-joint arm (link angles q, motor angles θ, joint stiffness K, gravity torque g(q)):

    θd = yr + K⁻¹ g(yr)                        the motor angle that holds the link at yr
    ξ' = yr − y                                integral of the measured tracking error
    u  = g(yr) + kp (θd − θ̂) + kd (ẏr − θ̂') + ki ξ

θ̂, θ̂' are the Luenberger observer's estimates (``feedback: observer``) or the
true motor states (``feedback: state``).  Importing this module registers the
controller (``FLEXLAB_PLUGINS=my_pid``); its YAML option is conf/controller/my_pid.yaml.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
from omegaconf import MISSING

from flexlab.control.base import LUENBERGER, Controller, ControllerLaw
from flexlab.model.flexible_joint import FlexibleJointArm
from flexlab.model.plant import Signal
from flexlab.registry import register_controller
from flexlab.registry.rules import nonnegative, one_of, positive


@dataclass
class MyPIDConfig:
    """The keys of ``controller`` when controller=my_pid; the values live in the YAML option."""

    name: str = "my_pid"
    kp: float = MISSING  # [N m/rad] on the motor angle error
    kd: float = MISSING  # [N m s/rad] on the motor velocity error
    ki: float = MISSING  # [N m/(rad s)] on the integral of the tracking error
    feedback: str = "observer"  # observer: the Luenberger estimate x̂; state: the true x


@register_controller
class MyPID(Controller):
    name = "my_pid"
    schema = MyPIDConfig
    reference_order = 1  # the law uses yr and ẏr
    rules = [positive("kp"), positive("kd"), nonnegative("ki"), one_of("feedback", ["observer", "state"])]

    @classmethod
    def supports(cls, plant):
        if not isinstance(plant, FlexibleJointArm):
            return "it needs a flexible-joint arm's motor states, stiffness and gravity torque"
        return None

    def estimator(self):
        return LUENBERGER if self.cfg.feedback == "observer" else None

    def describe(self):
        c = self.cfg
        return f"my PID, kp = {c.kp}, kd = {c.kd}, ki = {c.ki}, feedback = {c.feedback}"

    def build(self, c, sig):
        plant, p = sig.plant, sig.nominal  # the controller knows the nominal parameters only
        X = sig.xhat if c.feedback == "observer" else sig.x
        theta, dtheta = plant.coordinate(X, 2), plant.coordinate(X, 3)  # every joint's θ and θ'
        yr, dyr = sig.yr[0], sig.yr[1]
        n = plant.n_outputs
        xi = ca.SX.sym("xi", n)  # the controller's own state: one integral per joint
        g_r = plant.gravity(yr, p)
        theta_d = yr + g_r / plant.stiffness(p)
        u = g_r + c.kp * (theta_d - theta) + c.kd * (dyr - dtheta) + c.ki * xi
        states = [Signal(f"xi{plant.suffix(j)}", "rad s", "integral of $y_r - y$", "filters") for j in range(n)]
        internals = {}  # logged in the time series (the controller's states are logged only if named here)
        for j in range(n):
            internals[f"xi{plant.suffix(j)}"], internals[f"theta_d{plant.suffix(j)}"] = xi[j], theta_d[j]
        steps = {"theta_d": theta_d, "u": u}  # its design steps, measured in a comparison (P6's table)
        return ControllerLaw(xi, states, yr - sig.y, u, internals, steps)
