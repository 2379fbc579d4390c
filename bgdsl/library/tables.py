"""The tables of `bgdsl components`: a component type or a built-in implementation as rows, and
three ways to print them.

Contract: `type_sheet(ct, impls)` and `impl_sheet(impl)` turn a declared component type (its ports,
signals, parameters and fidelities, with the doc strings of the declarations) or a registered
implementation (its ports, signals and `ParamSpec`s) into a `Sheet`: a title, a one-line summary and
titled tables of strings. `render(sheets, style)` prints them as "plain" text (aligned columns, for
pipes and tests), "rich" (boxed tables for a terminal) or "markdown" (what docs/library.md embeds).
Nothing here reads files or checks models.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from bgdsl.ir.program import ComponentType
from bgdsl.ir.registry import Implementation, origins
from bgdsl.syntax import ast

STYLES = ("plain", "rich", "markdown")


@dataclass(frozen=True)
class Table:
    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Sheet:
    """One component type or implementation: `title` (its name), `summary` (doc, category …)."""

    title: str
    summary: str
    tables: tuple[Table, ...]


def _text(node) -> str:
    """The source text of a node, on one line (defaults are shown as the user wrote them)."""
    span = getattr(node, "span", None)
    return " ".join(span.text.split()) if span is not None else ""


def _unit(node) -> str:
    return node.unit.text if node.unit is not None else ""


def _causality(causality: str | None) -> str:
    return causality or "free"


def _fidelity_row(ct: ComponentType, fid: ast.Fidelity, impls: Mapping[str, Implementation]) -> tuple[str, ...]:
    name = fid.name + (" (default)" if fid.name == ct.default else "")
    if isinstance(fid.impl, ast.BuiltinRef):
        ref = fid.impl.dotted
        impl = impls.get(ref)
        return name, ref, impl.doc if impl is not None else "(not registered)"
    n = sum(1 for s in fid.impl.body if isinstance(s, ast.Element))
    return name, "inline fragment", f"{n} element{'s' if n != 1 else ''} written in the library"


def type_sheet(ct: ComponentType, impls: Mapping[str, Implementation], library: str = "") -> Sheet:
    """The sheet of a declared component type; `library` names where it comes from."""
    d = ct.decl
    summary = (d.doc or "") + f" [category: {ct.category}" + (f"; {library}" if library else "") + "]"
    tables = [Table("ports", ("port", "domain", "causality", "meaning"),
                    tuple((p.name, p.domain, _causality(p.causality), p.doc or "") for p in d.ports))]
    tables.append(Table("signals", ("signal", "direction", "unit", "default", "meaning"),
                        tuple((s.name, s.direction, _unit(s), _text(s.default) if s.default is not None else "",
                               s.doc or "") for s in d.signals)))
    tables.append(Table("parameters", ("parameter", "unit", "default", "meaning"),
                        tuple((p.name, _unit(p), _text(p.value) if p.value is not None else "required",
                               p.doc or "") for p in d.params)))
    tables.append(Table("fidelities", ("fidelity", "implementation", "what it computes"),
                        tuple(_fidelity_row(ct, f, impls) for f in ct.fidelities.values())))
    return Sheet(ct.name, summary.strip(), tuple(t for t in tables if t.rows))


def impl_sheet(impl: Implementation) -> Sheet:
    """The sheet of a registered built-in implementation."""
    signals = [(n, "input") for n in impl.inputs] + [(n, "output") for n in impl.outputs]
    tables = [
        Table("ports", ("port", "domain", "causality"),
              tuple((n, p.domain, _causality(p.causality)) for n, p in impl.ports.items())),
        Table("signals", ("signal", "direction"), tuple(signals)),
        Table("parameters", ("parameter", "unit", "default", "meaning"),
              tuple((s.name, s.unit, "required" if s.name in impl.required else s.default, s.meaning)
                    for s in impl.specs.values())),
    ]
    power = f" [power: {', '.join(impl.power_terms)}]" if impl.power_terms else ""
    origin = f" [from: {origins().get(impl.name, 'built-in')}]"
    return Sheet(impl.name, (impl.doc + power + origin).strip(), tuple(t for t in tables if t.rows))


# ---------------------------------------------------------------- rendering


def _plain(sheet: Sheet) -> str:
    lines = [f"{sheet.title} — {sheet.summary}" if sheet.summary else sheet.title]
    for table in sheet.tables:
        widths = [max(len(r[i]) for r in (table.header, *table.rows)) for i in range(len(table.header))]
        lines.append(f"  {table.title}:")
        for row in (table.header, *table.rows):
            # the last column (the meaning) is not padded: no trailing blanks
            cells = [c.ljust(w) for c, w in zip(row[:-1], widths[:-1])] + [row[-1]]
            lines.append("    " + "  ".join(cells).rstrip())
    return "\n".join(lines)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ") if text else ""


def _markdown(sheet: Sheet) -> str:
    lines = [f"**{sheet.title}** — {sheet.summary}" if sheet.summary else f"**{sheet.title}**", ""]
    for table in sheet.tables:
        lines.append(f"*{table.title}*")
        lines.append("")
        lines.append("| " + " | ".join(table.header) + " |")
        lines.append("|" + "---|" * len(table.header))
        for row in table.rows:
            cells = [f"`{row[0]}`", *(_md_cell(c) for c in row[1:])]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines).rstrip()


def _rich(sheets: Sequence[Sheet], width: int | None) -> str:
    from rich.console import Console
    from rich.table import Table as RichTable

    buf = io.StringIO()
    console = Console(file=buf, force_terminal=True, width=width, highlight=False)
    for sheet in sheets:
        console.print(f"[bold]{sheet.title}[/bold] — {sheet.summary}" if sheet.summary else f"[bold]{sheet.title}")
        for table in sheet.tables:
            rt = RichTable(title=table.title, title_justify="left", expand=False)
            for i, head in enumerate(table.header):
                rt.add_column(head, overflow="fold", style="cyan" if i == 0 else None)
            for row in table.rows:
                rt.add_row(*row)
            console.print(rt)
        console.print()
    return buf.getvalue()


def render(sheets: Iterable[Sheet], style: str = "plain", width: int | None = None) -> str:
    """The sheets as text in `style` (one of STYLES); `width` is the terminal width for "rich"."""
    sheets = list(sheets)
    if style == "rich":
        return _rich(sheets, width)
    one = _markdown if style == "markdown" else _plain
    return "\n\n".join(one(s) for s in sheets) + "\n"
