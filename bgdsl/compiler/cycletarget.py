"""A variant's declared cycle against its flat graph: which flow `cycle { angle = …, of = NAME }`
counts, whether the angle has the dimension of that flow's integral, and that `steady` has a cycle.

Contract: `cycle_diagnostics(blocks, graph, scope)` takes the `simulate` settings in the order
they apply (the model's, then the variants' base first), the variant's `BondGraph` and the scope
its values were evaluated in, and returns:
  ER091 at the `of` of the deciding `cycle` when NAME is neither a signal nor an element with one
        flow (a 1-junction or a one-port element);
  ER090 at the `angle` when it does not have the dimension of flow × time of an element's flow
        (an angle for a shaft speed, a length for a linear speed; a signal's unit is not tracked,
        so its cycle angle is taken as given);
  ER092 at `steady` when no cycle is declared for the variant.
The time-series column the cycle integrates is `NAME` (a signal) or `NAME.f` (bgdsl.compiler.columns).
"""

from __future__ import annotations

from collections.abc import Sequence

from bgdsl.compiler.expr import ExprError
from bgdsl.compiler.flatdims import bond_dims
from bgdsl.compiler.scope import ParamScope
from bgdsl.diagnostics import Diagnostic, error
from bgdsl.ir.bondgraph import BondGraph
from bgdsl.names import did_you_mean
from bgdsl.syntax import ast
from bgdsl.units import TIME, Quantity

#: kinds whose flow is one column `X.f` (two-ports have f1/f2, a 0-junction only an effort)
ONE_FLOW_KINDS = frozenset({"1", "Se", "Sf", "MSe", "MSf", "R", "MR", "C", "I"})
_HELP = "name a 1-junction (a shaft speed), a one-port element or a signal"


def _last(blocks: Sequence[Sequence[ast.Setting]], key: str) -> ast.Setting | None:
    found = None
    for block in blocks:
        for s in block:
            if s.key == key:
                found = s
    return found


def cycle_diagnostics(blocks: Sequence[Sequence[ast.Setting]], graph: BondGraph,
                      scope: ParamScope) -> list[Diagnostic]:
    cycle = graph.settings.get("cycle")
    if cycle is None:
        steady = _last(blocks, "steady")
        if steady is not None:
            return [error("ER092", "`steady` needs a declared cycle to compare", steady.key_span,
                          help="declare it beside: `cycle = 0.1 s` or `cycle { angle = 360 deg, of = w_main }`")]
        return []
    if not isinstance(cycle, dict):
        return []
    deciding = _last(blocks, "cycle")
    inner = {s.key: s for s in deciding.value} if deciding is not None and isinstance(deciding.value, tuple) else {}
    name = str(cycle["of"])
    el = graph.elements.get(name)
    of = inner["of"].value if "of" in inner else None
    span = of.span if of is not None and not isinstance(of, tuple) else None
    if name in graph.signals:
        return []
    if el is None or el.kind not in ONE_FLOW_KINDS:
        what = (f"a `{el.kind}` that has no single flow" if el is not None
                else "which is no signal or element of this model")
        choices = [n for n, e in graph.elements.items() if e.kind == "1"] + list(graph.signals)
        return [error("ER091", f"`cycle` counts the flow of `{name}`, {what}", span,
                      help=(did_you_mean(name, choices) if el is None else None) or _HELP)]
    bond = graph.bonds_of()[name]
    flow = bond_dims(graph)[bond[0].index][1] if bond else None
    angle_expr = inner["angle"].value if "angle" in inner else None
    if flow is None or angle_expr is None or isinstance(angle_expr, tuple):
        return []
    try:
        angle = scope.evaluate(angle_expr)
    except ExprError:
        return []
    want = flow * TIME
    if isinstance(angle, Quantity) and angle.dim != want:
        return [error("ER090", f"the `angle` of a cycle of `{name}` should be {want.in_words()} (its flow × time), "
                               f"this is {angle.dim.in_words()}", angle_expr.span,
                      help="a shaft's cycle is an angle (`360 deg`), a linear drive's a length (`0.2 m`)")]
    return []
