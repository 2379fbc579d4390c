"""The loom's parameter table (models/data/loom_parameters.csv, described in docs/loom.md §2) and the
model agree: every `param` of models/loom.bg, and every parameter with a default of the loom's
component libraries (loom_parts.bg, mechanism.bg's RapierDrive), has exactly one row and every row
names such a parameter; a row's value is the parameter's text in the model; every estimate states its
reasoning and a range (low, high) that contains the value; every other kind names its source.

The model files are parsed with bgdsl's own parser, so a value is compared as the model writes it.
"""

from __future__ import annotations

import csv
from functools import cache
from pathlib import Path

import pytest

from bgdsl.source import SourceFile
from bgdsl.syntax import ast
from bgdsl.syntax.parser import parse_source

REPO = Path(__file__).resolve().parents[1]
TABLE = REPO / "models" / "data" / "loom_parameters.csv"
MODEL = REPO / "models" / "loom.bg"
#: Component libraries whose defaults are loom data, by file name (found wherever they live: the
#: libraries may move into the package).
LIBRARIES = {"loom_parts.bg": None, "mechanism.bg": {"RapierDrive"}}
COLUMNS = ["parameter", "value", "unit", "kind", "source", "reasoning", "low", "high"]
#: What a row's `kind` may be: where the value comes from.
KINDS = {
    "paper",        # the seed paper, Croes et al., ISMA 2012
    "catalogue",    # a manufacturer's catalogue
    "standard",     # a standard or a physical constant
    "public data",  # patents, trade data, theses
    "derived",      # computed from other parameters or fixed by the model's own definitions
    "calibrated",   # read from a run of the model itself
    "estimate",     # an engineering estimate: reasoning and a range
    "numerical",    # a numerical choice (smoothing, filters, damping against ringing)
    "default",      # a component default that the model always overrides
}


def _find(name: str) -> Path:
    hits = [p for p in (REPO / "models" / "lib" / name,) if p.exists()] + sorted((REPO / "bgdsl").rglob(name))
    assert hits, f"library {name} not found in the repository"
    return hits[0]


def _module(path: Path) -> ast.Module:
    module, diags = parse_source(SourceFile(str(path), path.read_text(encoding="utf-8")))
    assert module is not None, [str(d) for d in diags]
    return module


@cache
def model_parameters() -> dict[str, ast.Param]:
    """Name → parameter: loom.bg's params, then `Component.param` for every defaulted library param."""
    params = {s.name: s for s in _module(MODEL).body if isinstance(s, ast.Param)}
    for name, components in LIBRARIES.items():
        for stmt in _module(_find(name)).body:
            if isinstance(stmt, ast.Component) and (components is None or stmt.name in components):
                params.update({f"{stmt.name}.{p.name}": p for p in stmt.params if p.value is not None})
    return params


def table() -> list[dict[str, str]]:
    with TABLE.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames == COLUMNS
        return list(reader)


def _literal(param: ast.Param) -> tuple[float, str] | None:
    """(number, unit) of a parameter written as a plain number with an optional unit."""
    value, sign = param.value, 1.0
    if isinstance(value, ast.Neg):
        value, sign = value.operand, -1.0
    if isinstance(value, ast.Number):
        return sign * value.value, value.unit or ""
    return None


def test_every_parameter_has_one_row_and_every_row_a_parameter():
    names = [r["parameter"] for r in table()]
    params = model_parameters()
    duplicates = sorted({n for n in names if names.count(n) > 1})
    assert not duplicates, f"rows given twice: {duplicates}"
    assert not sorted(set(params) - set(names)), f"parameters without a row: {sorted(set(params) - set(names))}"
    assert not sorted(set(names) - set(params)), f"rows of no parameter: {sorted(set(names) - set(params))}"


@pytest.mark.parametrize("row", table(), ids=lambda r: r["parameter"])
def test_row_states_value_unit_and_source(row):
    param = model_parameters().get(row["parameter"])
    if param is None:
        pytest.skip("reported by the row/parameter test")
    assert row["kind"] in KINDS, f"kind {row['kind']!r} is not one of {sorted(KINDS)}"
    assert " ".join(row["value"].split()) == " ".join(param.value.span.text.split()), (
        f"the table says {row['value']!r}, the model {param.value.span.text!r}")
    literal = _literal(param)
    if literal is not None:
        assert row["unit"] == literal[1], f"unit {row['unit']!r}, the model writes {literal[1]!r}"
    if row["kind"] == "estimate":
        assert row["reasoning"].strip(), "an estimate states its reasoning"
        assert row["low"].strip() and row["high"].strip(), "an estimate carries a range (low, high)"
        if literal is not None:
            low, high = float(row["low"]), float(row["high"])
            assert low < high, f"range {low:g} .. {high:g} is empty"
            assert low <= literal[0] <= high, f"value {literal[0]:g} outside its range {low:g} .. {high:g}"
    elif row["kind"] == "numerical":
        assert row["reasoning"].strip(), "a numerical choice states why"
    else:
        assert row["source"].strip(), f"a {row['kind']} value names its source"
