"""What every layer may know about a plant: one model object shared by simulator, observer and controller.

In the spirit of do-mpc's model: a plant declares its states, inputs, outputs
and parameters (names, units), gives its right-hand side as CasADi
expressions for the *true* parameters (what the simulation integrates) and
for the *nominal* ones (what an observer or a controller may know), its
output map, its start state, and — where it has one — the canonical form a
Luenberger observer is designed in.  Nothing outside a plant's own module
indexes its state vector by number: closed loop, metrics, claims, figures,
Monte Carlo and comparison read names, sizes, units and signal groups from
here.

A plant kind is one subclass registered with :func:`flexlab.registry.register_plant`
under its ``kind`` (the ``plant.kind`` config value), with its config schema and
rules in its own module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import casadi as ca
import numpy as np

from flexlab.model.parameters import Parameters


@dataclass(frozen=True)
class Signal:
    """A named quantity of the loop: its unit, a label for figures, its P3 group (for states)."""

    name: str
    unit: str = ""
    label: str = ""
    group: str | None = None

    def axis(self) -> str:
        """'label [unit]' for an axis."""
        text = self.label or self.name
        return f"{text} [{self.unit}]" if self.unit else text


@dataclass(frozen=True)
class CanonicalForm:
    """X' = A0 X + F(X) + B u with y = C X: the coordinates a Luenberger observer is designed in.

    The observer X̂' = A X̂ + L y + F(X̂) + B u with A = A0 − L C uses the
    nominal parameters in F and B (``nominal`` is the set it was built with).
    ``F`` and ``B`` are functions of (X, params) so the observer, its design
    and its certificate all take them from the same place.
    """

    A0: np.ndarray  # (n, n) the part of A that does not depend on L
    C: np.ndarray  # (n_out, n)
    F: Any  # (X: SX, params) -> SX (n)
    B: Any  # (params) -> SX (n x n_in)
    blocks: int  # one block of coordinates per output (per joint); L has one column per block
    block_size: int  # coordinates per block: the gain of output j fills rows j*block_size ... of column j
    names: tuple[str, ...]  # the coordinates, in order (for the operating box and reports)


class PlantModel:
    """A plant kind: declarations plus CasADi expressions.  Subclasses fill in the class attributes.

    ``kind``, ``schema`` and ``rules`` are what :func:`flexlab.registry.register_plant` registers.
    ``disturbance_channels``: where a disturbance torque may act, the keys :meth:`rhs` reads from its
    ``disturbance`` mapping; ``scenario.disturbance.channel`` must be one of them.
    """

    kind: ClassVar[str] = ""
    schema: ClassVar[type] = object
    rules: ClassVar[list] = []
    disturbance_channels: ClassVar[tuple[str, ...]] = ("input",)

    def __init__(self, cfg):
        self.cfg = cfg

    # -- declarations (subclasses set these in __init__ or as properties) --------------------------------

    states: tuple[Signal, ...] = ()
    inputs: tuple[Signal, ...] = ()
    outputs: tuple[Signal, ...] = ()
    param_names: tuple[str, ...] = ()
    param_units: Mapping[str, str] = {}

    @property
    def name(self) -> str:
        """The preset's name (``plant.name``)."""
        return self.cfg.name

    @property
    def n_states(self) -> int:
        """How many states the plant has (what every later layer sizes by, never a literal)."""
        return len(self.states)

    @property
    def n_inputs(self) -> int:
        """How many inputs u has."""
        return len(self.inputs)

    @property
    def n_outputs(self) -> int:
        """How many outputs y has (one reference per output)."""
        return len(self.outputs)

    # -- parameters ------------------------------------------------------------------------------------------

    def true_values(self) -> dict[str, float]:
        """The true parameters from the config: what the simulation integrates."""
        return {n: getattr(self.cfg, n) for n in self.param_names}

    def nominal_values(self) -> dict[str, float]:
        """The designer's model: each ``plant.nominal`` entry, or the true value where it is null."""
        nominal = getattr(self.cfg, "nominal", None)
        true = self.true_values()
        return {n: (getattr(nominal, n) if nominal is not None and getattr(nominal, n) is not None else true[n])
                for n in self.param_names}

    def params(self, P: Parameters | None, nominal: bool) -> "PlantParams":
        """True (``plant.<name>``) or nominal (``plant.nominal.<name>``) parameters as symbols or numbers."""
        values = self.nominal_values() if nominal else self.true_values()
        prefix = "plant.nominal" if nominal else "plant"
        if P is None:
            return PlantParams({n: float(v) if np.isscalar(v) else ca.DM(v) for n, v in values.items()})
        return PlantParams({n: (P.scalar(f"{prefix}.{n}", v) if np.isscalar(v) else P.vector(f"{prefix}.{n}", v))
                            for n, v in values.items()})

    # -- dynamics (subclasses) ---------------------------------------------------------------------------------

    def rhs(self, x: ca.SX, u: ca.SX, p: "PlantParams", disturbance: Mapping[str, ca.SX] | None = None) -> ca.SX:
        """x' = f(x, u) with parameters ``p``; ``disturbance``: channel -> generalised force."""
        raise NotImplementedError

    def output(self, x: ca.SX) -> ca.SX:
        """y = h(x): what the sensors measure (before noise)."""
        raise NotImplementedError

    def x0(self) -> np.ndarray:
        """The configured start state."""
        return np.asarray(self.cfg.x0, float)

    def canonical_form(self, coupling: str = "full") -> CanonicalForm | None:
        """The observer's canonical form (``coupling``: how much of the model F holds, for several joints),
        or None: this plant has none (no Luenberger observer for it)."""
        return None

    def state_signal(self, name: str) -> Signal:
        """The declared state called ``name``."""
        return next(s for s in self.states if s.name == name)


class PlantParams(dict):
    """Parameter name -> symbol or number, readable as attributes (``p.K``)."""

    def __getattr__(self, name: str):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None
