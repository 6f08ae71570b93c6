"""Size of a controller's step laws as CasADi expressions (claim P6).

For each step's law (α1, α2, α3, u) of a built closed loop this counts, on
CasADi's SX graph after common-subexpression elimination (``casadi.cse``):

- ``nodes``: the nodes of the law's graph alone (inputs and constants included);
- ``ops``: its operations (every instruction but inputs, outputs and constants);
- ``raw_ops``: its operations on the graph exactly as built (no elimination),
  which is what symbolic differentiation hands over;
- ``marginal_ops``: the operations step i adds to what steps 1..i-1 already
  computed, i.e. ops of the joint graph [α1..αi] minus ops of [α1..α(i-1)].

The marginal count is the cost of a design step given the earlier ones: for
backstepping it holds the derivative α(i-1)' of everything before, for DSC a
fixed template plus a first-order filter.  The laws are measured as an
implementer would write them down: on the loop built with every number folded
in (``build_closed_loop(cfg, runtime_params=False)``), as functions of t and
the closed-loop state, so every controller is measured on the same footing.
The steps are the ones the controller declares (its ``steps``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from flexlab.config.schema import FlexlabConfig
from flexlab.sim.closed_loop import ClosedLoop, build_closed_loop

_NOT_OPERATIONS = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}


@dataclass(frozen=True)
class StepSize:
    """The size of one step's law on CasADi's graph (the counts above)."""
    step: str
    nodes: int
    ops: int
    raw_ops: int
    marginal_ops: int


def _function(loop: ClosedLoop, exprs: list[ca.SX], eliminate: bool = True) -> ca.Function:
    joint = ca.vertcat(*exprs)
    return ca.Function("law", [loop.t, loop.X, loop.p], [ca.cse(joint) if eliminate else joint])


def operation_count(f: ca.Function) -> int:
    """Instructions of an SX function that are operations (not inputs, outputs or constants)."""
    return sum(1 for k in range(f.n_instructions()) if f.instruction_id(k) not in _NOT_OPERATIONS)


def law_sizes(cfg: FlexlabConfig) -> list[StepSize]:
    """Nodes, operations and marginal operations of each declared step law, in design order."""
    loop = build_closed_loop(cfg, runtime_params=False)
    sizes, previous_ops, so_far = [], 0, []
    for name, expr in loop.steps.items():
        alone = _function(loop, [expr])
        so_far.append(expr)
        joint_ops = operation_count(_function(loop, so_far))
        raw = operation_count(_function(loop, [expr], eliminate=False))
        sizes.append(StepSize(name, alone.n_nodes(), operation_count(alone), raw, joint_ops - previous_ops))
        previous_ops = joint_ops
    return sizes
