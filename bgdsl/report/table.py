"""Markdown tables shared by the report sections."""

from __future__ import annotations

from bgdsl.escape import markdown_text


def md_table(header: list[str], rows: list[list[str]], align: str = "") -> list[str]:
    """A Markdown table; `align`: one letter per column, l(eft), r(ight) or c(entre) (default:
    the first column left, the others right)."""
    align = align or "l" + "r" * (len(header) - 1)
    marks = {"l": "---", "r": "---:", "c": ":---:"}
    return ["| " + " | ".join(header) + " |", "| " + " | ".join(marks[a] for a in align) + " |",
            *["| " + " | ".join(r) + " |" for r in rows]]


def md_cell(text: str) -> str:
    """Text from a model or a solver, shown literally and safe inside a table cell (bgdsl.escape)."""
    return markdown_text(text)
