"""Which flow a `cycle { angle = …, of = NAME }` counts: checked against one variant's flat graph.

Contract: `cycle_target_diagnostics(blocks, settings, elements, signals)` returns ER091 at the
`of` of the setting that decides the cycle (the nearest variant's, else the model's) when NAME is
neither a signal nor an element with one flow (a 1-junction or a one-port element); nothing when
the cycle is a period or none is declared. The time-series column it names is `NAME` (a signal) or
`NAME.f` (bgdsl.compiler.columns), which `bgdsl.energy.cycles` integrates.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from bgdsl.diagnostics import Diagnostic, error
from bgdsl.names import did_you_mean
from bgdsl.syntax import ast

#: kinds whose flow is one column `X.f` (two-ports have f1/f2, a 0-junction only an effort)
ONE_FLOW_KINDS = frozenset({"1", "Se", "Sf", "MSe", "MSf", "R", "MR", "C", "I"})


def _deciding(blocks: Sequence[Sequence[ast.Setting]]) -> ast.Setting | None:
    """The `of` setting of the last `cycle` block (blocks: the model's first, then the variants'
    base first), or None when the deciding `cycle` is a period."""
    found: ast.Setting | None = None
    for block in blocks:
        for s in block:
            if s.key == "cycle":
                found = next((x for x in s.value if x.key == "of"), None) if isinstance(s.value, tuple) else None
    return found


def cycle_target_diagnostics(blocks: Sequence[Sequence[ast.Setting]], settings: Mapping[str, object],
                             elements: Mapping[str, object], signals: Mapping[str, object]) -> list[Diagnostic]:
    cycle = settings.get("cycle")
    if not isinstance(cycle, dict) or "of" not in cycle:
        return []
    name = str(cycle["of"])
    el = elements.get(name)
    if name in signals or (el is not None and getattr(el, "kind", "") in ONE_FLOW_KINDS):
        return []
    where = _deciding(blocks)
    span = where.value.span if where is not None else None
    if el is not None:
        return [error("ER091", f"`cycle` counts the flow of `{name}`, a `{el.kind}` that has no single flow",
                      span, help="name a 1-junction (a shaft speed), a one-port element or a signal")]
    choices = [n for n, e in elements.items() if getattr(e, "kind", "") == "1"] + list(signals)
    return [error("ER091", f"`cycle` counts the flow of `{name}`, which is no signal or element of this model",
                  span, help=did_you_mean(name, choices)
                  or "name a 1-junction (a shaft speed), a one-port element or a signal")]
