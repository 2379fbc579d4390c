"""Regression tests of issue #21 (items 1, 3, nesting) and #16 (item 2): what `check` accepts runs.

The positions of the run-time checks themselves are case files in tests/cases/frontend
(`runtime_*.bg`, `constant_overflow.bg`); here: the command line's exit codes for the reproducers,
the loom with a one-word typo, long flat sums against deep nesting, non-finite constants in
generated code, and the one list of functions behind checker and both code generators.
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import pytest

from bgdsl.cli import main
from bgdsl.compiler.check import check_file
from bgdsl.compiler.codegen import emit_expr, py_float, py_floats
from bgdsl.compiler.expr import FUNCTIONS
from bgdsl.compiler.pipeline import compile_program
from bgdsl.diagnostics import CompileError
from bgdsl.ir import bondgraph as bg
from bgdsl.native.cgen import _const, emit

MODELS = Path(__file__).resolve().parent.parent / "models"
COMMON_C = Path(__file__).resolve().parent.parent / "bgdsl" / "native" / "kernels" / "00_common.c"

SPRING = "model f\nM : I(1 kg)\nK : C(0.01 m/N)\nv : 1\nv -> M\nv -> K\n"


def _write(tmp_path: Path, text: str, name: str = "m.bg") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _errors(path: Path) -> list[tuple[str, int, int]]:
    _program, diags = check_file(path)
    return [(d.code, d.span.line, d.span.column) for d in diags if d.is_error]


@pytest.mark.parametrize("text, code, line, col", [
    (SPRING + "signal a = sinn(t)\n", "EU003", 7, 12),                        # issue 21, item 1
    (SPRING + "S : Se(e = 1 V + t)\nv2 : 1\nS -> v2\nv2 -> N\nN : I(1 kg)\n", "EU002", 7, 12),  # 16
    (SPRING + "S : Se(e = exp(-t))\nv2 : 1\nS -> v2\nv2 -> N\nN : I(1 kg)\n", "EU002", 7, 16),  # 16
    ("model g\nparam big = 1e308 * 10\nM : I(1 kg)\nS : Se(big)\nv : 1\nS -> v\nv -> M\n", "EU003", 2, 13),
])
def test_reproducers_exit_1_at_check_and_run(tmp_path: Path, capsys, text: str, code: str, line: int,
                                              col: int):
    """Each reproducer was check-clean and `run` exited 70; now both exit 1 with the diagnostic."""
    path = _write(tmp_path, text)
    assert _errors(path) == [(code, line, col)]
    assert main(["check", str(path), "--format", "concise"]) == 1
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--messages", "concise"]) == 1
    err = capsys.readouterr().err
    assert f"m.bg:{line}:{col}: error[{code}]" in err
    assert "Traceback" not in err


def test_a_typo_in_the_loom_is_found_by_check(tmp_path: Path):
    """`hypot` → `tanhh` in one loom signal: EU003 at the call, with the right suggestion."""
    text = (MODELS / "loom.bg").read_text(encoding="utf-8")
    m = re.search(r"hypot\(motor\.T_shaft", text)
    assert m is not None
    mutant = text[:m.start()] + "tanhh" + text[m.start() + len("hypot"):]
    models = tmp_path / "models"  # a copy: the loom imports its libraries relative to itself
    shutil.copytree(MODELS, models)
    path = models / "loom.bg"
    path.write_text(mutant, encoding="utf-8")
    line = text.count("\n", 0, m.start()) + 1
    col = m.start() - text.rfind("\n", 0, m.start())
    _program, diags = check_file(path)
    errors = [d for d in diags if d.is_error]
    assert [(d.code, d.span.line, d.span.column) for d in errors] == [("EU003", line, col)]
    assert "did you mean `tanh`" in (errors[0].help or "")


@pytest.mark.parametrize("op, n", [("+", 489), ("+", 5000), ("-", 3000), ("*", 3000), ("/", 3000)])
def test_flat_chains_of_thousands_of_terms_check_and_compile(tmp_path: Path, op: str, n: int):
    """A flat sum of 489 terms was "nested too deeply" at 1:1. Long chains are balanced, so they
    check and compile; the value is the chain's, to round-off (1e-12 relative: thousands of
    regrouped additions of numbers near 1)."""
    terms = f" {op} ".join(["1.0001"] * n)
    path = _write(tmp_path, f"model s\nM : I(1 kg)\nS : Se(e = ({terms}) * 1 N)\nv : 1\nS -> v\nv -> M\n"
                            f"param x = {terms}\n")
    program, diags = check_file(path)
    assert [d for d in diags if d.is_error] == []
    expected = {"+": n * 1.0001, "-": 1.0001 - (n - 1) * 1.0001, "*": 1.0001 ** n,
                "/": 1.0001 ** (2 - n)}[op]
    from bgdsl.compiler.scope import ParamScope

    assert ParamScope(dict(program.params)).value("x").value == pytest.approx(expected, rel=1e-12)
    compiled = compile_program(program)
    assert compiled.system is not None


def test_short_chains_keep_the_order_they_were_written_in(tmp_path: Path):
    """Below the balancing length a sum is evaluated left to right, bit for bit: 1e16 + 1 + 1 … is
    1e16 left to right (each 1 is lost), but 1e16 + 2 if the ones were added first."""
    path = _write(tmp_path, "model o\nparam x = 1e16 + 1 + 1 + 1 + 1\n")
    program, diags = check_file(path)
    assert diags == []
    from bgdsl.compiler.scope import ParamScope

    assert ParamScope(dict(program.params)).value("x").value == 1e16


def test_truly_deep_nesting_is_refused_at_its_line(tmp_path: Path):
    path = _write(tmp_path, "model d\n# nested calls\nparam x = " + "sin(" * 600 + "1" + ")" * 600 + "\n")
    errors = _errors(path)
    assert [(c, line) for c, line, _ in errors] == [("ES001", 3)]


def test_non_finite_constants_never_reach_generated_code_as_bare_names():
    assert py_float(math.inf) == "math.inf"
    assert py_float(-math.inf) == "(-math.inf)"
    assert py_float(math.nan) == "math.nan"
    assert py_floats([1.0, math.inf]) == "(1.0, math.inf)"
    assert py_floats([2.0]) == "(2.0,)"
    text = emit_expr(bg.FBin("*", bg.FConst(math.inf), bg.FTime()), None)
    assert eval(compile(text, "<test>", "eval"), {"math": math, "t": 2.0}) == math.inf
    assert _const(math.inf) == "INFINITY" and _const(math.nan) == "NAN"


@pytest.mark.parametrize("where", [
    "S : Se(e = a * 1e10 * (1 + 0*t / 1 s))",   # folded into a run-time expression
    "param b = a * 1e10\nS : Se(b)",           # a parameter evaluated with the new value
])
def test_overflow_from_a_set_value_is_a_diagnostic_not_inf(tmp_path: Path, where: str):
    """Values the front end never saw (sweep points) are folded with the same check."""
    from bgdsl.units import Quantity, parse_unit

    path = _write(tmp_path, f"model h\nparam a = 2 N\nM : I(1 kg)\n{where}\nv : 1\nS -> v\nv -> M\n")
    program, diags = check_file(path)
    assert diags == []
    with pytest.raises(CompileError) as exc:
        compile_program(program, sets={"a": Quantity(1e300, parse_unit("N")[1])})
    assert [d.code for d in exc.value.diagnostics] == ["EU003"]


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_every_function_has_a_python_and_a_c_form(name: str):
    """One list: the Python text evaluates to the checker's own implementation, and the C text
    calls libm or a helper the native kernels' common part defines."""
    spec = FUNCTIONS[name]
    n = max(spec.min_args, min(2, spec.max_args))  # min/max: two, to see the C fold
    args = tuple(bg.FConst(v) for v in (0.3, 0.7)[:n])
    py = emit_expr(bg.FCall(name, args), None)
    from bgdsl import runtime as rt

    got = eval(compile(py, "<test>", "eval"), {"math": math, "rt": rt})
    assert got == spec.impl(*(a.value for a in args))
    c = emit(bg.FCall(name, args), None)
    fn = c.split("(", 1)[0]
    libm = {"sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "log", "log10",
            "sqrt", "floor", "ceil", "atan2", "fabs"}
    assert fn in libm or re.search(rf"\bdouble {fn}\s*\(", COMMON_C.read_text(encoding="utf-8")), c
