"""The component catalogue: what `bgdsl components [TYPE] --lib FILE` prints.

Contract: `catalog(lib_paths, name, style)` checks each library file (through a one-line model that
imports it, since a library is not checked on its own) and returns (text, diagnostics, found). The
text lists, library by library, every component type with its category, ports (domain, causality),
signals and parameters (units, defaults, "required" without one, meanings from the doc strings) and
fidelities (the implementation and what it computes, the default marked), then every registered
built-in implementation with its interface and parameter specs (bgdsl.library.tables renders them
as plain text, rich tables or markdown). With `name`, only the component type or built-in of that
name (`Bearing`, `gear.efficiency`); `found` is False when there is none. A missing library file
raises FileNotFoundError (unless `name` is a built-in). Nothing here writes files.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from bgdsl.compiler.check import check_file
from bgdsl.compiler.search_path import STDLIB_DIR, STDLIB_VERSION
from bgdsl.diagnostics import Diagnostic
from bgdsl.ir.program import ComponentType
from bgdsl.ir.registry import Implementation, registry
from bgdsl.library.tables import impl_sheet, render, type_sheet
from bgdsl.source import SourceFile


def _library_label(path: Path) -> str:
    """`machine (standard library 0.1.0)` or the file's path."""
    if path.resolve().parent == STDLIB_DIR:
        return f"{path.stem} (standard library {STDLIB_VERSION})"
    return str(path)


def describe_type(ct: ComponentType, style: str = "plain") -> str:
    """A component type's ports, signals, parameters and fidelities as tables."""
    return render([type_sheet(ct, registry())], style)


def describe_impl(impl: Implementation, style: str = "plain") -> str:
    """A built-in implementation's ports, signals and parameters as tables."""
    return render([impl_sheet(impl)], style)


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


def catalog(lib_paths: str | Path | Sequence[str | Path], name: str | None = None, style: str = "plain",
            width: int | None = None) -> tuple[str, list[Diagnostic], bool]:
    """The catalogue of the libraries `lib_paths` (and the registry) as text in `style`."""
    impls = registry()
    paths = [Path(lib_paths)] if isinstance(lib_paths, str | Path) else [Path(p) for p in lib_paths]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        if name is not None and name in impls:  # a built-in needs no library file
            return render([impl_sheet(impls[name])], style, width), [], True
        raise FileNotFoundError(str(missing[0]))
    diags: list[Diagnostic] = []
    by_lib: list[tuple[Path, dict[str, ComponentType]]] = []
    for path in paths:
        types, found_diags = load_library(path)
        diags += found_diags
        by_lib.append((path, types))
    if name is not None:
        for path, types in by_lib:
            if name in types:
                return render([type_sheet(types[name], impls, _library_label(path))], style, width), diags, True
        if name in impls:
            return render([impl_sheet(impls[name])], style, width), diags, True
        return "", diags, False
    out: list[str] = []
    for path, types in by_lib:
        out.append(_heading(f"component types of {_library_label(path)}", style))
        sheets = [type_sheet(ct, impls) for ct in types.values()]
        out.append(render(sheets, style, width) if sheets else "(none)\n")
    out.append(_heading("built-in implementations (registry)", style))
    out.append(render([impl_sheet(impls[n]) for n in sorted(impls)], style, width))
    return "\n".join(out).rstrip() + "\n", diags, True


def _heading(text: str, style: str) -> str:
    return f"## {text}\n" if style == "markdown" else f"# {text}\n"
