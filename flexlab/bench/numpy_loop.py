"""The paper's closed loop written again, in plain NumPy, straight from docs/model.md.

An independent route for the benchmark and the cross-check tests: it shares
only the *config values* with flexlab's CasADi assembly, not a line of the
model, the observer, the controller or the filter start.  State order is the
same as :class:`flexlab.sim.ClosedLoop` — [x (4), x̂ (4), z2, z3, z4, Ŵ (N),
ε̂2, θ̂ (N), ε̂4] — so trajectories can be compared entry by entry.
Only what the paper experiment needs is supported: the NN-DSC controller and
a sine reference.
"""

from __future__ import annotations

import math

import numpy as np

from flexlab.config.schema import FlexlabConfig
from flexlab.control.nn_dsc import NNDSCConfig
from flexlab.model.reference import SineReferenceConfig


class NumpyLoop:
    """Right-hand side f(t, X) of the closed loop for fixed true parameters [I, J, K, MgL]."""

    def __init__(self, cfg: FlexlabConfig, p: np.ndarray | None = None):
        c = cfg.controller
        if not isinstance(c, NNDSCConfig) or not isinstance(cfg.reference, SineReferenceConfig):
            raise TypeError("NumpyLoop implements the NN-DSC controller with a sine reference only")
        self.c, self.ref = c, cfg.reference
        plant = cfg.plant
        self.p = np.array([plant.I, plant.J, plant.K, plant.MgL], float) if p is None else np.asarray(p, float)
        nominal = [getattr(plant.nominal, n) for n in ("I", "J", "K", "MgL")]
        self.nominal = [v if v is not None else getattr(plant, n) for v, n in zip(nominal, ("I", "J", "K", "MgL"))]
        L = np.asarray(cfg.observer.L, float)
        self.L = L if cfg.observer.sign_convention == "minus_L_in_A" else -L
        rbf = c.rbf
        if rbf.centres is not None:
            self.centres = np.asarray(rbf.centres, float)
        else:
            v = np.linspace(rbf.span[0], rbf.span[1], rbf.nodes)
            self.centres = np.column_stack([v, v])
        self.den = 2 * rbf.width**2 if rbf.denominator == "2b2" else rbf.width**2
        self.n = len(self.centres)
        self.x0 = self._start(cfg)

    # -- pieces of the model -------------------------------------------------------------------------

    def reference(self, t: float) -> tuple[float, float]:
        """The reference yr and its derivative at ``t``."""
        r = self.ref
        phase = r.omega * t + r.phase
        return r.offset + r.amplitude * math.sin(phase), r.amplitude * r.omega * math.cos(phase)

    def _F_nominal(self, xh: np.ndarray) -> tuple[float, float]:
        """f2, f4 of the canonical form (docs/model.md §2) with the nominal parameters."""
        I, J, K, MgL = self.nominal
        f2 = -(MgL / I) * math.sin(xh[0]) - (K / I) * (xh[0] - xh[2] + (I / K) * xh[2])
        f4 = (K / J) * (xh[0] - xh[2])
        return f2, f4

    def _law(self, t: float, X: np.ndarray):
        """Everything the controller computes at (t, X): u and the controller's derivatives."""
        c, n, L = self.c, self.n, self.L
        x, xh = X[0:4], X[4:8]
        z2, z3, z4 = X[8], X[9], X[10]
        W, eps2 = X[11:11 + n], X[11 + n]
        theta, eps4 = X[12 + n:12 + 2 * n], X[12 + 2 * n]
        yr, dyr = self.reference(t)
        y = x[0]
        e1 = y - xh[0]
        d = (xh[0] - self.centres[:, 0]) ** 2 + (xh[2] - self.centres[:, 1]) ** 2
        phi = np.exp(-d / self.den)
        f2_known, f4_known = self._F_nominal(xh) if c.nn_target == "residual" else (0.0, 0.0)

        s1 = y - yr
        alpha1 = -c.c1 * s1 + dyr
        dz2 = (alpha1 - z2) / c.tau2
        s2 = xh[1] - z2
        th2 = math.tanh(s2 / c.delta2)
        alpha2 = -c.c2 * s2 - s1 - f2_known - W @ phi - eps2 * th2 - L[1] * e1 + dz2
        dz3 = (alpha2 - z3) / c.tau3
        s3 = xh[2] - z3
        alpha3 = -c.c3 * s3 - s2 - L[2] * e1 + dz3
        dz4 = (alpha3 - z4) / c.tau4
        s4 = xh[3] - z4
        th4 = math.tanh(s4 / c.delta4)
        u = self.nominal[1] * (-c.c4 * s4 - s3 - f4_known - theta @ phi - eps4 * th4 - L[3] * e1 + dz4)
        dW = c.gamma2 * (s2 * phi - c.sigma2 * W)
        deps2 = c.eta2 * (s2 * th2 - c.sigma2 * eps2)
        dtheta = c.gamma4 * (s4 * phi - c.sigma4 * theta)
        deps4 = c.eta4 * (s4 * th4 - c.sigma4 * eps4)
        return u, (alpha1, alpha2, alpha3), np.concatenate([[dz2, dz3, dz4], dW, [deps2], dtheta, [deps4]])

    def rhs(self, t: float, X: np.ndarray) -> np.ndarray:
        """X' = [plant (true parameters), observer (nominal), controller]."""
        I, J, K, MgL = self.p
        x, xh = X[0:4], X[4:8]
        u, _, dctrl = self._law(t, X)
        spring = K * (x[0] - x[2])
        dx = [x[1], (-MgL * math.sin(x[0]) - spring) / I, x[3], (spring + u) / J]
        # Observer X̂' = A X̂ + L y + F(X̂) + B u, A = [-L | shift]
        f2, f4 = self._F_nominal(xh)
        L = self.L
        dxh = [-L[0] * xh[0] + xh[1] + L[0] * x[0],
               -L[1] * xh[0] + xh[2] + L[1] * x[0] + f2,
               -L[2] * xh[0] + xh[3] + L[2] * x[0],
               -L[3] * xh[0] + L[3] * x[0] + f4 + u / self.nominal[1]]
        return np.concatenate([dx, dxh, dctrl])

    def _start(self, cfg: FlexlabConfig) -> np.ndarray:
        """x(0), x̂(0), then z2 = α1(0), z3 = α2(0) (with that z2), z4 = α3(0) (docs/model.md §3)."""
        c, n = self.c, self.n
        W0 = np.full(n, c.weight_init) if c.W0 is None else np.asarray(c.W0, float)
        th0 = np.full(n, c.weight_init) if c.theta0 is None else np.asarray(c.theta0, float)
        X = np.concatenate([cfg.plant.x0, cfg.observer.xhat0, [0.0, 0.0, 0.0], W0, [c.eps2_0], th0, [c.eps4_0]])
        for k in range(3):
            X[8 + k] = self._law(0.0, X)[1][k]
        return X
