"""`run --set NAME=VALUE`: parameter overrides from the command line (and from study files).

Contract: `parse_sets(texts)` reads each `NAME=VALUE` (NAME a model parameter or `inst.param`;
VALUE a .bg expression with units, `700 rpm`, or text: `2Z`, `"6206-2RS1"`) into `ast.Set` items,
or returns ER095 diagnostics for text that is not of that form. `with_sets(program, items)` is
the program with those items as a last variant applied over whichever variant is compiled (the
elaborator reads `Program.cli_variants`), so a `--set` behaves exactly like a `set` line of the
variant. `check_sets(program, graph, items)` returns the diagnostics for names that match nothing
(ER096 unknown parameter, ER097 unknown instance, with a did-you-mean) — checked after
elaboration, where every nested instance and its parameters are known.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import replace

from bgdsl.diagnostics import Diagnostic, error
from bgdsl.names import did_you_mean
from bgdsl.syntax import ast

_NAME = re.compile(r"[A-Za-z_][A-Za-z_0-9]*(\.[A-Za-z_][A-Za-z_0-9]*)*")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")
#: The variant name the overrides are filed under (not a name a model can declare: it has a dash).
CLI_VARIANT = "--set"


def _parse_one(name: str, value: str) -> ast.Set | None:
    from bgdsl.source import SourceFile
    from bgdsl.syntax.parser import parse_source

    text = f"model cli\nvariant cli\n  set {name} = {value}\nend\n"
    module, diags = parse_source(SourceFile(f"<--set {name}={value}>", text))
    if module is None or any(d.is_error for d in diags):
        return None
    variants = [s for s in module.body if isinstance(s, ast.Variant)]
    items = [i for i in variants[0].items if isinstance(i, ast.Set)] if variants else []
    return items[0] if len(items) == 1 else None


def parse_set(text: str, param_names: Sequence[str] = ()) -> ast.Set | Diagnostic:
    """One `NAME=VALUE`. An unquoted value that is not an expression (`2Z`, `6206-2RS1`), or a
    lone word that names no parameter of the model (`IE4`), is taken as text — what a person
    means by `--set sealed=2Z`."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not _NAME.fullmatch(name) or not value or "\n" in value:
        return error("ER095", f"`--set {text}`: write NAME=VALUE (a model parameter or inst.param)",
                     help="e.g. --set n_op=650 rpm, --set motor.ie_class=IE4, --set 'sealed=\"2Z\"'")
    quoted = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if _IDENT.fullmatch(value) and value not in param_names and value not in ("pi", "e"):
        value = quoted
    item = _parse_one(name, value)
    if not value.startswith('"') and (item is None or (" " not in value and not _units_known(item.value))):
        item = _parse_one(name, quoted)  # `2Z`, `6206-2RS1`: a designation, not a number with a unit
    if item is None:
        return error("ER095", f"`--set {text}`: cannot read the value `{value}`",
                     help="write a number with a unit (650 rpm), an expression of parameters, or text")
    return item


def _units_known(expr) -> bool:
    """Whether every unit written in `expr` is one the language knows."""
    from bgdsl.units import UnitError, parse_unit

    for node in _walk(expr):
        if isinstance(node, ast.Number) and node.unit:
            try:
                parse_unit(node.unit)
            except UnitError:
                return False
    return True


def _walk(expr):
    yield expr
    for child in getattr(expr, "__slots__", ()):
        value = getattr(expr, child, None)
        for v in value if isinstance(value, tuple) else (value,):
            if hasattr(v, "span") and not isinstance(v, str):
                yield from _walk(v)


def parse_sets(texts: Sequence[str], param_names: Sequence[str] = ()) -> tuple[list[ast.Set], list[Diagnostic]]:
    items: list[ast.Set] = []
    diags: list[Diagnostic] = []
    for t in texts:
        got = parse_set(t, param_names)
        if isinstance(got, Diagnostic):
            diags.append(got)
        else:
            items.append(got)
    return items, diags


def with_sets(program, items: Sequence[ast.Set]):
    """`program` with `items` applied after any variant (unchanged when there are none)."""
    if not items:
        return program
    span = items[0].span
    variant = ast.Variant(CLI_VARIANT, None, None, tuple(items), span, span, None)
    return replace(program, cli_variants=(variant,))


def set_text(item: ast.Set) -> str:
    """The override as the user can read it: `n_op = 650 rpm`."""
    return " ".join(item.span.text.split()).removeprefix("set ").strip()


def check_sets(program, graph, items: Sequence[ast.Set]) -> list[Diagnostic]:
    """ER096/ER097 for `--set` names that match no parameter or instance of the elaborated model
    (`graph` None: only the model parameters are checked, before elaboration)."""
    out = []
    for item in items:
        parts = item.target.parts
        shown = set_text(item)
        if len(parts) == 1:
            if parts[0] not in program.params:
                hint = did_you_mean(parts[0], program.params)
                out.append(error("ER096", f"`--set {shown}`: model `{program.name}` has no parameter `{parts[0]}`",
                                 help=hint or "`bgdsl check` lists the parameters; an instance's is inst.param"))
            continue
        if graph is None:
            continue
        inst, pname = ".".join(parts[:-1]), parts[-1]
        if inst not in graph.instances:
            hint = did_you_mean(inst, graph.instances)
            out.append(error("ER097", f"`--set {shown}`: the model has no instance `{inst}`",
                             help=hint or "write inst.param with an instance of the model"))
        elif pname not in graph.instances[inst].params:
            hint = did_you_mean(pname, graph.instances[inst].params)
            out.append(error("ER096", f"`--set {shown}`: instance `{inst}` "
                             f"({graph.instances[inst].type_name}) has no parameter `{pname}`",
                             help=hint or f"its parameters: {', '.join(graph.instances[inst].params)}"))
    return out
