"""The component catalogue: what `bgdsl components [TYPE] --lib FILE` prints.

Contract: `catalog(lib_path, name)` checks the library (through a one-line model that imports it,
since a library is not checked on its own) and returns (text, diagnostics, found). The text lists
every component type of the file with its category, ports (domain, causality), signals (units,
defaults), parameters (units, defaults; "required" without one) and fidelities (built-in
reference or inline fragment, the default marked), then every registered built-in implementation
with its interface. With `name`, only the component type or built-in of that name (`Bearing`,
`gear.efficiency`); `found` is False when there is none. A missing library file raises
FileNotFoundError (unless `name` is a built-in). Nothing here writes files.
"""

from __future__ import annotations

from pathlib import Path

from bgdsl.compiler.check import check_file
from bgdsl.diagnostics import Diagnostic
from bgdsl.ir.program import ComponentType
from bgdsl.library.registry import Implementation, origins, registry
from bgdsl.source import SourceFile
from bgdsl.syntax import ast


def _text(node) -> str:
    span = getattr(node, "span", None)
    return " ".join(span.text.split()) if span is not None else "?"


def _param(p: ast.Param) -> str:
    unit = f" : {p.unit.text}" if p.unit is not None else ""
    return f"{p.name}{unit} = {_text(p.value)}" if p.value is not None else f"{p.name}{unit} (required)"


def _signal(s: ast.SignalDecl) -> str:
    unit = f" : {s.unit.text}" if s.unit is not None else ""
    default = f" = {_text(s.default)}" if s.default is not None else ""
    return f"{s.name}{unit}{default}"


def describe_type(ct: ComponentType) -> str:
    d = ct.decl
    head = f"{ct.name}" + (f" — {d.doc}" if d.doc else "") + f"   [category: {ct.category}]"
    lines = [head]
    ports = [f"{p.name} : {p.domain}" + (f" {p.causality}" if p.causality else " (free causality)")
             for p in d.ports]
    lines.append("  ports:      " + (", ".join(ports) or "none"))
    if d.inputs:
        lines.append("  inputs:     " + ", ".join(_signal(s) for s in d.inputs))
    outputs = [s for s in d.signals if s.direction == "output"]
    if outputs:
        lines.append("  outputs:    " + ", ".join(_signal(s) for s in outputs))
    if d.params:
        lines.append("  params:     " + ", ".join(_param(p) for p in d.params))
    lines.append("  fidelities:")
    for fid in ct.fidelities.values():
        mark = " (default)" if fid.name == ct.default else ""
        if isinstance(fid.impl, ast.BuiltinRef):
            what = _text(fid.impl)
        else:
            n = sum(1 for s in fid.impl.body if isinstance(s, ast.Element))
            what = f"inline fragment ({n} element{'s' if n != 1 else ''})"
        lines.append(f"    {fid.name}{mark}: {what}")
    return "\n".join(lines)


def describe_impl(impl: Implementation) -> str:
    lines = [f"{impl.name}" + (f" — {impl.doc}" if impl.doc else ""), f"  from:    {origins()[impl.name]}"]
    ports = [f"{n} : {p.domain}" + (f" {p.causality}" if p.causality else "") for n, p in impl.ports.items()]
    lines.append("  ports:   " + (", ".join(ports) or "none"))
    if impl.inputs:
        lines.append("  inputs:  " + ", ".join(impl.inputs))
    if impl.outputs:
        lines.append("  outputs: " + ", ".join(impl.outputs))
    if impl.params:
        lines.append("  params:  " + ", ".join(p + (" (required)" if p in impl.required else "")
                                              for p in impl.params))
    if impl.power_terms:
        lines.append("  power:   " + ", ".join(impl.power_terms))
    return "\n".join(lines)


def load_library(lib_path: str | Path) -> tuple[dict[str, ComponentType], list[Diagnostic]]:
    """The component types declared in `lib_path` (a library or a model file) and the diagnostics."""
    path = Path(lib_path)
    probe = path.parent / f".{path.stem}.components.bg"
    text = f'model components_of_{"".join(c if c.isalnum() else "_" for c in path.stem)}\nimport "{path.name}"\n'
    program, diags = check_file(probe, source=SourceFile(str(probe), text))
    if program is None or any(d.code == "ER010" for d in diags):  # a model, not a library
        program, diags = check_file(path)
    if program is None:
        return {}, diags
    own = {n: c for n, c in program.components.items()
           if Path(c.decl.span.source.path).resolve() == path.resolve()}
    return own, diags


def catalog(lib_path: str | Path, name: str | None = None) -> tuple[str, list[Diagnostic], bool]:
    impls = registry()
    if not Path(lib_path).is_file():
        if name is not None and name in impls:  # a built-in needs no library file
            return describe_impl(impls[name]), [], True
        raise FileNotFoundError(str(lib_path))
    types, diags = load_library(lib_path)
    if name is not None:
        if name in types:
            return describe_type(types[name]), diags, True
        if name in impls:
            return describe_impl(impls[name]), diags, True
        return "", diags, False
    out = [f"# component types in {lib_path}", ""]
    for ct in types.values():
        out += [describe_type(ct), ""]
    if not types:
        out += ["(none)", ""]
    out += ["# built-in implementations (registry)", ""]
    for impl_name in sorted(impls):
        out += [describe_impl(impls[impl_name]), ""]
    return "\n".join(out).rstrip() + "\n", diags, True
