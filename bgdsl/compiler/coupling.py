"""The coupling settings of a co-simulation, `simulate { cosim { iterate = …, tol = …, … } }`:
what each key takes, its check at `check` time (EX060), and where a key was written (for the
run-time diagnostics of a coupling that failed).

Contract: `check_coupling_setting` returns diagnostics and changes nothing; `setting_span` finds
the span of the `cosim` key that is in force for a variant (the variant's own, nearest first, else
the model's). The method names are those of solvers.cosim.iteration.ITERATION_METHODS (a test
keeps the two in step: the compiler does not import the solvers).
"""

from __future__ import annotations

from collections.abc import Iterable

from bgdsl.compiler.expr import ExprError
from bgdsl.compiler.scope import ParamScope
from bgdsl.diagnostics import Diagnostic, error
from bgdsl.ir.program import Program
from bgdsl.names import did_you_mean
from bgdsl.source import Span
from bgdsl.syntax import ast
from bgdsl.units import Quantity

#: `iterate` values: no iteration (default), constant relaxation, Aitken's dynamic relaxation, the
#: interface quasi-Newton method IQN-ILS (docs/cosim.md).
ITERATE_METHODS = ("none", "fixed_point", "aitken", "iqn_ils")

#: key → (kind, what it must be, an example). Kinds: "method"; "fraction": a plain number in (0, 1);
#: "relaxation": a plain number in (0, 1]; "count": a whole number ≥ 1.
COUPLING_KEYS: dict[str, tuple[str, str, str]] = {
    "iterate": ("method", f"one of {', '.join(ITERATE_METHODS)}", "iterate = iqn_ils"),
    "tol": ("fraction", "a plain number between 0 and 1 (a relative tolerance)", "tol = 1e-10"),
    "max_iter": ("count", "a whole number ≥ 1 (sweeps per macro step)", "max_iter = 30"),
    "relaxation": ("relaxation", "a plain number in (0, 1]", "relaxation = 0.5"),
    "init_max_iter": ("count", "a whole number ≥ 1 (passes at the start)", "init_max_iter = 200"),
    "init_tol": ("fraction", "a plain number between 0 and 1 (a relative tolerance)", "init_tol = 1e-12"),
}


def check_coupling_setting(s: ast.Setting, scope: ParamScope) -> list[Diagnostic]:
    """EX060 for a coupling key whose value is not what `COUPLING_KEYS` says."""
    kind, want, example = COUPLING_KEYS[s.key]
    value = s.value
    if isinstance(value, tuple):
        return [error("EX060", f"`{s.key}` takes a value, not a block", s.span, help=f"write `{example}`")]
    if kind == "method":
        text = value.dotted if isinstance(value, ast.Ref) else (value.value if isinstance(value, ast.String) else None)
        if text in ITERATE_METHODS:
            return []
        return [error("EX060", f"unknown coupling iteration `{value.span.text}`", value.span,
                      help=did_you_mean(str(text), ITERATE_METHODS) or f"`iterate` is {want}")]
    try:
        q = scope.evaluate(value)
    except ExprError as exc:
        return [error(exc.code, exc.message, exc.span, help=exc.help)]
    number = q.value if isinstance(q, Quantity) and q.dim.is_dimensionless else None
    ok = number is not None and (
        (kind == "fraction" and 0 < number < 1)
        or (kind == "relaxation" and 0 < number <= 1)
        or (kind == "count" and number >= 1 and float(number).is_integer())
    )
    if ok:
        return []
    return [error("EX060", f"`{s.key}` must be {want}, not `{value.span.text}`", value.span,
                  help=f"for example `{example}`")]


def setting_span(program: Program, variant: str | None, key: str, block: str = "cosim") -> Span | None:
    """Where `block { key = … }` was written for this variant (the setting in force), else where the
    block itself was, else None."""
    layers: list[Iterable[ast.Setting]] = []
    if variant not in (None, "default") and variant in program.variants:
        for v in reversed(program.variant_chain(variant)):  # the derived variant first
            layers += [item.settings for item in v.items if isinstance(item, ast.Simulate)]
    layers.append(program.simulate)
    fallback: Span | None = None
    for settings in layers:
        for s in settings:
            if s.key == block and isinstance(s.value, tuple):
                for inner in s.value:
                    if inner.key == key:
                        return inner.span
                fallback = fallback or s.span
    return fallback
