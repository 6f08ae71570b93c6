"""The two-link arm's closed loop with the ESO controller, written again in plain NumPy from docs/model.md.

The second independent route of the benchmark (beside :mod:`flexlab.bench.numpy_loop`): the plant
from the closed-form D(q), C(q, q'), g(q) of the planar 2-link arm (§8) — not from the kinematics
and Christoffel symbols flexlab derives with CasADi — and the per-joint 5th-order ESO with
u = B0⁻¹ v, B0 = D(0)⁻¹ K J⁻¹ (§6, ``controller.b0: matrix``).  It shares only config values with
flexlab's loop.  State order as :class:`flexlab.sim.ClosedLoop`: the plant joint after joint
(q, q', θ, θ'), then ẑ1..ẑ5 joint after joint.  Supported: a sine reference, the nominal scenario.
"""

from __future__ import annotations

from math import comb

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.control.eso import ESOConfig
from flexlab.model.planar_arm import PlanarArmConfig
from flexlab.model.reference import SineReferenceConfig
from flexlab.model.scenario import NominalScenario

ORDER = 5


def _per_joint(value, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, float), (n,)).copy()


class NumpyArmESO:
    """Right-hand side f(t, X) of the 2-link arm under ESO control (docs/model.md §6, §8)."""

    def __init__(self, cfg: FlexlabConfig):
        plant, c, ref = cfg.plant, cfg.controller, cfg.reference
        if not (isinstance(plant, PlanarArmConfig) and len(plant.m) == 2 and isinstance(c, ESOConfig)
                and isinstance(ref, SineReferenceConfig) and c.beta is None and c.k is None and c.b0 == "matrix"):
            raise TypeError("NumpyArmESO implements the 2-link planar arm, the ESO (bandwidths, b0 matrix) "
                            "and a sine reference only")
        if not isinstance(cfg.scenario, NominalScenario):
            raise TypeError("NumpyArmESO simulates the nominal scenario only")
        self.true = {name: np.asarray(getattr(plant, name), float) for name in ("m", "l", "lc", "I", "J", "k")}
        self.true["g0"] = float(plant.g0)
        self.nominal = {name: self.true[name] if getattr(plant.nominal, name) is None
                        else np.asarray(getattr(plant.nominal, name), float) for name in self.true}
        w0, wc = _per_joint(c.omega0, 2), _per_joint(c.omegac, 2)
        self.beta = np.array([[comb(5, i) * w**i for i in range(1, 6)] for w in w0])  # (joint, 5)
        self.gains = np.array([[comb(4, i) * w ** (4 - i) for i in range(4)] for w in wc])  # (joint, 4)
        n = self.nominal
        self.B0 = np.linalg.solve(self.inertia(np.zeros(2), n), np.diag(n["k"])) @ np.diag(1 / n["J"])
        self.amplitude, self.omega = _per_joint(ref.amplitude, 2), _per_joint(ref.omega, 2)
        self.phase, self.offset = _per_joint(ref.phase, 2), _per_joint(ref.offset, 2)
        zhat0 = np.asarray(c.zhat0, float)
        self.x0 = np.concatenate([plant.x0, zhat0 if zhat0.size == 2 * ORDER else np.tile(zhat0, 2)])

    # -- the plant (docs/model.md §8, closed form) -----------------------------------------------------

    @staticmethod
    def inertia(q: np.ndarray, p: dict) -> np.ndarray:
        """The arm's inertia matrix D(q)."""
        m, l, lc, I = p["m"], p["l"], p["lc"], p["I"]
        c2 = np.cos(q[1])
        d11 = m[0] * lc[0] ** 2 + m[1] * (l[0] ** 2 + lc[1] ** 2 + 2 * l[0] * lc[1] * c2) + I[0] + I[1]
        d12 = m[1] * (lc[1] ** 2 + l[0] * lc[1] * c2) + I[1]
        return np.array([[d11, d12], [d12, m[1] * lc[1] ** 2 + I[1]]])

    @staticmethod
    def coriolis(q: np.ndarray, dq: np.ndarray, p: dict) -> np.ndarray:
        """The Coriolis and centrifugal matrix C(q, q')."""
        h = -p["m"][1] * p["l"][0] * p["lc"][1] * np.sin(q[1])
        return np.array([[h * dq[1], h * (dq[0] + dq[1])], [-h * dq[0], 0.0]])

    @staticmethod
    def gravity(q: np.ndarray, p: dict) -> np.ndarray:
        """The gravity torques g(q)."""
        m, l, lc, g0 = p["m"], p["l"], p["lc"], p["g0"]
        s12 = np.sin(q[0] + q[1])
        return np.array([(m[0] * lc[0] + m[1] * l[0]) * g0 * np.sin(q[0]) + m[1] * lc[1] * g0 * s12,
                         m[1] * lc[1] * g0 * s12])

    # -- the reference and the ESO controller (docs/model.md §6, §7) ------------------------------------

    def reference(self, t: float) -> np.ndarray:
        """yr and its first four derivatives, (5, joint)."""
        phase = self.omega * t + self.phase
        out = np.array([self.amplitude * self.omega**k * np.sin(phase + k * np.pi / 2) for k in range(5)])
        out[0] += self.offset
        return out

    def control(self, t: float, z: np.ndarray) -> np.ndarray:
        """u = B0⁻¹ v, v_j = yr_j'''' − Σ_i k_i (ẑ_i,j − yr_j^(i−1)) − ẑ5,j; z is (joint, 5)."""
        yr = self.reference(t)
        v = yr[4] - np.einsum("ji,ij->j", self.gains, z[:, :4].T - yr[:4]) - z[:, 4]
        return np.linalg.solve(self.B0, v)

    def rhs(self, t: float, X: np.ndarray) -> np.ndarray:
        """The closed loop's derivative: the arm under the ESO law, and the observers."""
        x, z = X[:8].reshape(2, 4), X[8:].reshape(2, ORDER)  # x rows: (q, q', θ, θ') of a joint
        q, dq, th, dth = x.T
        u = self.control(t, z)
        p = self.true
        spring = p["k"] * (th - q)
        ddq = np.linalg.solve(self.inertia(q, p), spring - self.coriolis(q, dq, p) @ dq - self.gravity(q, p))
        ddth = (u - spring) / p["J"]
        plant = np.column_stack([dq, ddq, dth, ddth]).ravel()
        e = q - z[:, 0]  # the innovation y - ẑ1 (y = q: no sensor noise)
        applied = self.B0 @ u
        dz = np.column_stack([z[:, 1] + self.beta[:, 0] * e, z[:, 2] + self.beta[:, 1] * e,
                              z[:, 3] + self.beta[:, 2] * e, z[:, 4] + self.beta[:, 3] * e + applied,
                              self.beta[:, 4] * e]).ravel()
        return np.concatenate([plant, dz])
