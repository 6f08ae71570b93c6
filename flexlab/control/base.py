"""What every controller declares, receives and returns.

A controller is a class registered with :func:`flexlab.registry.register_controller`.
It declares

- the plants it supports (:meth:`Controller.supports`, a reason when it does not),
- the estimator it needs in the loop (:meth:`Controller.estimator`: the
  Luenberger observer, its own ESO, or none = state feedback),
- how many derivatives of the reference it needs (``reference_order``),
- its role in claim P6 (``complexity_role``: ``"dsc"``, ``"backstepping"`` or none),

and builds its law from symbolic loop signals (:class:`LoopSignals`) into a
:class:`ControllerLaw`: its states with their P3 groups, their derivatives,
the input u, the internals worth logging, its design steps (P6) and its start.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar

import casadi as ca

from flexlab.model.observer import LuenbergerObserver
from flexlab.model.parameters import ParamView
from flexlab.model.plant import CanonicalForm, PlantModel, PlantParams, Signal

LUENBERGER, ESO = LuenbergerObserver.name, "eso"  # what estimator() names: the observer group's, or the law's own


@dataclass(frozen=True)
class LoopSignals:
    """Symbols a controller may use; ``x`` (the true state) is for state-feedback laws only.

    ``y`` is the *measured* output (with the configured sensor noise); ``xhat``
    the Luenberger estimate when the controller asked for the observer, ``form``
    the canonical form it is built on and ``L`` its gain per block (block after
    block, minus_L_in_A convention);
    ``actuator`` maps a commanded torque to the applied one (the configured
    saturation); ``u_in`` is the applied input as the loop tells it to the
    estimator (a symbol: the saturated command in continuous time, the held
    sample in a digital implementation), for laws whose internal model uses the
    input (the ESO): :meth:`applied` gives it.
    """

    t: ca.SX
    y: ca.SX
    x: ca.SX
    xhat: ca.SX | None
    yr: list  # [yr, yr', ...] (each an n_out vector) up to the order the controller declared
    plant: PlantModel
    nominal: PlantParams
    form: CanonicalForm | None = None
    L: Any = None
    actuator: Callable[[ca.SX], ca.SX] = lambda u: u
    u_in: ca.SX | None = None

    def applied(self, u: ca.SX) -> ca.SX:
        """The input the plant receives while the law commands ``u``: ``u_in`` when the loop provides it."""
        return self.u_in if self.u_in is not None else self.actuator(u)

    @property
    def e1(self) -> ca.SX:
        """Output estimation error y − C x̂ (measured), one entry per output."""
        return self.y - ca.mtimes(ca.DM(self.form.C), self.xhat)

    def gain(self, block: int) -> list:
        """The observer gains l_1 .. l_4 of one block (joint)."""
        size = self.form.block_size
        return [self.L[block * size + i] for i in range(size)]


@dataclass(frozen=True)
class EstimatePair:
    """What an estimator estimates: the estimate's state, the true quantity, their difference."""

    estimate: str  # name of the estimate (a loop state)
    true: str  # name of the logged true quantity
    error: str  # name of the logged error true − estimate
    unit: str = ""
    label: str = ""
    output: int = 0  # for a derivative target: which output ...
    derivative: int | None = None  # ... and which time derivative of it (None: a plant state named ``true``)


@dataclass
class ControllerLaw:
    """A controller as expressions: states, their derivatives, u, internals, design steps, start."""

    state: ca.SX
    states: list[Signal]  # one per entry of ``state``, each with its P3 group
    rhs: ca.SX
    u: ca.SX  # the commanded input, one entry per plant input
    internals: dict[str, ca.SX] = field(default_factory=dict)
    steps: dict[str, ca.SX] = field(default_factory=dict)  # design steps in order (P6)
    # The start of the controller states, as expressions of the loop's symbols at t = 0
    # (t, x, x̂, the runtime parameters); None: all zeros.
    initial_state: ca.SX | None = None
    # The controller's own estimator (the ESO): what it estimates, and the matrix of its
    # linear error dynamics (claim P1 tests it for Hurwitz).
    estimates: list[EstimatePair] = field(default_factory=list)
    error_matrix: ca.SX | None = None


class Controller:
    """Base of every controller; subclasses set the class attributes and implement :meth:`build`."""

    name: ClassVar[str] = ""
    schema: ClassVar[type] = object
    rules: ClassVar[list] = []
    reference_order: ClassVar[int] = 0
    complexity_role: ClassVar[str | None] = None
    # Config fields (dotted below the controller) that take one number or one number per joint.
    per_joint: ClassVar[tuple[str, ...]] = ()

    def __init__(self, cfg):
        self.cfg = cfg

    @classmethod
    def supports(cls, plant: PlantModel) -> str | None:
        """None if this controller can run on ``plant``; otherwise why not (one line)."""
        return None

    def estimator(self) -> str | None:
        """The estimator in the loop: ``"luenberger"`` (the loop adds the observer), ``"eso"`` (its own), None."""
        return None

    def build(self, c: ParamView, sig: LoopSignals) -> ControllerLaw:
        """The law, with the controller's numbers ``c`` as runtime parameters."""
        raise NotImplementedError

    def describe(self) -> str:
        """One line for reports: the controller and its main settings."""
        return self.name
