"""`run --set NAME=VALUE` (issue #15, item 7): parameters and `inst.param` overridden from the
command line, with units as in the language and diagnostics for names that match nothing.

Reference: the free mass-spring-damper (models/examples/msd.bg, q0 = 0.1 m, b = 2 N·s/m, 5 s)
dissipates ½·k·q0² less what is left at t_end (e^(-10) of it, < 5e-5 J at k = 200 N/m).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bgdsl.cli import EXIT_MODEL, EXIT_OK, main
from bgdsl.compiler.overrides import parse_set
from bgdsl.diagnostics import Diagnostic
from bgdsl.syntax import ast

REPO = Path(__file__).resolve().parents[1]
MSD = REPO / "models" / "examples" / "msd.bg"
BEARING = Path(__file__).resolve().parent / "models" / "bearing_drive.bg"


def test_set_changes_the_run(tmp_path):
    assert main(["run", str(MSD), "--set", "k=200 N/m", "-o", str(tmp_path)]) == EXIT_OK
    doc = json.loads((tmp_path / "msd" / "default" / "summary.json").read_text(encoding="utf-8"))
    assert doc["variant"]["cli_set"] == ["k = 200 N/m"]
    # ½ · 200 N/m · (0.1 m)² = 1 J, less the < 5e-5 J the oscillator still holds at 5 s
    assert doc["totals"]["dissipated_J"] == pytest.approx(1.0, abs=5e-5)
    report = (tmp_path / "msd" / "default" / "report.md").read_text(encoding="utf-8")
    assert "`--set k = 200 N/m`" in report


@pytest.mark.parametrize(("args", "code", "hint"), [
    (["--set", "kk=200 N/m"], "ER096", "did you mean `k`?"),
    (["--set", "k"], "ER095", "NAME=VALUE"),
    (["--set", "k=2 kg"], "EU002", "dimension"),
])
def test_bad_set_is_a_diagnostic(tmp_path, capsys, args, code, hint):
    assert main(["run", str(MSD), *args, "-o", str(tmp_path), "--messages", "concise"]) == EXIT_MODEL
    err = capsys.readouterr().err
    assert code in err and hint in err and "Traceback" not in err


def test_set_unknown_instance(tmp_path, capsys):
    code = main(["run", str(BEARING), "--set", "Bx.series=6206", "-o", str(tmp_path), "--messages", "concise"])
    err = capsys.readouterr().err
    assert code == EXIT_MODEL and "ER097" in err and "did you mean `B`?" in err


def test_set_instance_text_parameter(tmp_path):
    assert main(["run", str(BEARING), "--set", 'B.series="6206"', "-o", str(tmp_path)]) == EXIT_OK
    doc = json.loads((tmp_path / "bearing_drive" / "default" / "summary.json").read_text(encoding="utf-8"))
    assert doc["fidelity"]["B"]["params"]["series"] == "6206"


@pytest.mark.parametrize(("text", "expected"), [
    ("sealed=2Z", "2Z"),                 # not a number with a known unit: a designation
    ("B1.series=6206-2RS1", "6206-2RS1"),
    ("motor.ie_class=IE4", "IE4"),       # a lone word that names no parameter
])
def test_unquoted_designations_are_text(text, expected):
    item = parse_set(text, ["n_op"])
    assert isinstance(item, ast.Set) and isinstance(item.value, ast.String) and item.value.value == expected


def test_expressions_stay_expressions():
    item = parse_set("w=0.8 * n_op", ["n_op"])
    assert isinstance(item, ast.Set) and isinstance(item.value, ast.BinOp)
    assert isinstance(parse_set("=3", []), Diagnostic)


def test_plain_run_logs_one_result_per_variant(tmp_path, capsys):
    # not a terminal (as in CI): no progress display, only each variant's result lines
    assert main(["run", str(MSD), "-o", str(tmp_path)]) == EXIT_OK
    captured = capsys.readouterr()
    assert captured.err == ""
    assert [line.split(":")[0] for line in captured.out.splitlines() if not line.startswith(" ")] == ["msd/default"]


def test_set_unknown_instance_parameter(tmp_path, capsys):
    code = main(["run", str(BEARING), "--set", "B.serie=6206", "-o", str(tmp_path), "--messages", "concise"])
    err = capsys.readouterr().err
    assert code == EXIT_MODEL and "ER096" in err and "did you mean `series`?" in err
