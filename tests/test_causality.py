"""Causality assignment and equation generation: one machine fragment per problem, checked end to end.

The cases live in `tests/cases/causality/`. Expectations are comments on the line where the
diagnostic's primary span must start (several may share a line):

    Cb : C(C_)       # E: EC002          an error with this code must point at this line
    i -> R1_         # W: WC002          a warning likewise
    Jl : I(J_l)      # N: NC001          and a note (a dependent storage merged by the compiler)

A case compiles (`compile_model`) to exactly the expected diagnostics — code and line, nothing
more: a case without expectations must compile clean. The same cases are then run through the
installed `bgdsl run` console script, which must render each diagnostic with `file:line:col` and
exit 1 (0 for warning-only cases), never with a traceback. Further tests check what the
expectations cannot say: help texts, the exact solution of a linear algebraic loop (and the
simulation against the closed form), the residual of a nonlinear loop solved by Newton, and
`bgdsl equations` (causality table, equations, `--emit py`).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from bgdsl.codes import CODES
from bgdsl.compiler.equations import Loop
from bgdsl.compiler.pipeline import CompiledModel, compile_model
from bgdsl.diagnostics import CompileError, Diagnostic, render_concise

CASES_DIR = Path(__file__).parent / "cases" / "causality"
BGDSL = Path(sys.executable).with_name("bgdsl")
TRACEBACK = "Traceback (most recent call last)"
_EXPECT = re.compile(r"#\s*(?P<sev>[EWN]):\s*(?P<code>[A-Z]{2}\d{3})\b")
_SEVERITY = {"E": "error", "W": "warning", "N": "note"}

#: Every causality and equation problem must have at least one case.
REQUIRED_CODES = {"EC001", "EC002", "EC003", "EC004", "EC005", "EC006", "EC007", "WC001", "WC002", "NC001"}


@dataclass(frozen=True)
class Case:
    name: str
    path: Path
    expected: tuple[tuple[str, str, int], ...]  # (severity, code, line), sorted

    @property
    def has_errors(self) -> bool:
        return any(sev == "error" for sev, _, _ in self.expected)


def _collect() -> list[Case]:
    cases = []
    for path in sorted(CASES_DIR.glob("*.bg")):
        expected = []
        for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            for m in _EXPECT.finditer(line):
                expected.append((_SEVERITY[m.group("sev")], m.group("code"), lineno))
        cases.append(Case(path.stem, path, tuple(sorted(expected))))
    return cases


CASES = _collect()
CASE = {c.name: c for c in CASES}


@pytest.fixture(scope="module", autouse=True)
def _codegen_cache(tmp_path_factory):
    """Generated code goes to a private cache, not the user's."""
    old = os.environ.get("BGDSL_CACHE")
    os.environ["BGDSL_CACHE"] = str(tmp_path_factory.mktemp("codegen"))
    yield
    if old is None:
        os.environ.pop("BGDSL_CACHE", None)
    else:
        os.environ["BGDSL_CACHE"] = old


def _compile(case: Case) -> tuple[CompiledModel | None, list[Diagnostic]]:
    try:
        cm = compile_model(case.path)
    except CompileError as exc:
        return None, exc.diagnostics
    return cm, list(cm.warnings)


def _diag(name: str, code: str) -> Diagnostic:
    _cm, diags = _compile(CASE[name])
    found = [d for d in diags if d.code == code]
    assert len(found) == 1, [render_concise(d) for d in diags]
    return found[0]


# ---------------------------------------------------------------- the cases and their expectations


def test_cases_are_found():
    assert len(CASES) >= 18, [c.name for c in CASES]
    for case in CASES:
        for _sev, code, _line in case.expected:
            assert code in CODES, f"case {case.name}: unknown code {code}"
    covered = {code for c in CASES for _sev, code, _line in c.expected}
    assert covered >= REQUIRED_CODES, f"no case for {sorted(REQUIRED_CODES - covered)}"
    assert any(not c.expected for c in CASES), "at least one fixed model must compile clean"


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_case(case: Case):
    cm, diags = _compile(case)
    shown = "\n".join(render_concise(d) for d in diags) or "(no diagnostics)"
    for d in diags:
        assert d.span is not None, f"diagnostic without a location: {render_concise(d)}"
        assert Path(d.span.path).resolve() == case.path.resolve(), render_concise(d)
    got = sorted((d.severity.value, d.code, d.span.line) for d in diags)
    want = list(case.expected)
    assert got == want, f"reported:\n{shown}\nexpected: {want}"
    assert (cm is None) == case.has_errors, shown


# ---------------------------------------------------------------- what the expectations cannot say


def test_conflict_effort_sources_names_both():
    d = _diag("conflict_two_effort_sources", "EC003")
    assert "`Bat`" in d.message and "`Psu`" in d.message and "`bus`" in d.message
    assert d.label == "second effort source"
    assert [n.span.line for n in d.notes if n.span] == [8]  # the first source, Bat
    assert "resistance" in d.help


def test_conflict_flow_sources_names_both():
    d = _diag("conflict_two_flow_sources", "EC003")
    assert "`P1`" in d.message and "`P2`" in d.message and "1-junction `line`" in d.message
    assert "effort source" in d.help


@pytest.mark.parametrize(("name", "j_eq"), [("merged_rigid_inertias", 2e-4 + 0.05),
                                           ("merged_gear_inertias", 2e-4 + 10**2 * 0.05)])
def test_rigid_inertias_are_merged_with_a_note(name: str, j_eq: float):
    """Seed paper, figure 2: the load inertia is dependent; the compiler merges it and says so,
    with the inertia the motor shaft sees (TF(i_g): ω_l = i_g·ω_m, so J_m + i_g²·J_l)."""
    d = _diag(name, "NC001")
    assert "`Jl`" in d.message and "inertia" in d.message and "`Jm`" in d.message
    assert f"{j_eq:.6g}" in d.help


def test_nonlinear_dependent_inertia_keeps_ec002_and_its_help():
    d = _diag("derivative_nonlinear_inertia", "EC002")
    assert "`Jl`" in d.message and "inertia" in d.message
    assert "merge" in d.help and "compliance" in d.help
    assert any("`Jm`" in n.message for n in d.notes), d.notes


def test_capacitor_on_effort_source():
    d = _diag("derivative_c_on_source", "EC002")
    assert "compliance `Cb`" in d.message
    assert any("`U`" in n.message for n in d.notes)
    assert "`U`" in d.help


def test_compliance_makes_the_rigid_shaft_explicit():
    cm, diags = _compile(CASE["compliant_shaft_ok"])
    assert cm is not None and not diags
    assert [n for n in cm.state_names if n.endswith((".p", ".q"))] == ["Jm.p", "Ks.q", "Jl.p"]
    assert cm.causal.derivative == () and cm.causal.arbitrary == ()
    assert not any(isinstance(b, Loop) for b in cm.system.blocks)


def test_fixed_port_diagnostics_explain_the_declaration():
    inside = _diag("fixed_port_storage_inside", "EC006")
    assert "`Acc.p`" in inside.message and "effort_in" in inside.message and "`Acc.gas`" in inside.message
    assert [n.span.line for n in inside.notes if n.span] == [9]  # the port declaration
    source = _diag("fixed_port_vs_source", "EC006")
    assert "`V1.a`" in source.message and "effort_in" in source.message and "`Pump`" in source.message
    assert 6 in [n.span.line for n in source.notes if n.span]


def test_signal_loop_names_both_signals():
    d = _diag("loop_signals_only", "EC004")
    assert "`err`" in d.message and "`u`" in d.message
    assert "lowpass" in d.help


# ---------------------------------------------------------------- algebraic loops: the numbers


def _bond(cm: CompiledModel, src: str, dst: str) -> int:
    return next(b.index for b in cm.graph.bonds if (b.src, b.dst) == (src, dst))


def _values(cm: CompiledModel, t: float, states: dict[str, float]) -> dict[str, float]:
    """Every variable at time t, with the given states set (the others at their initial values)."""
    x = cm.x0.copy()
    for name, value in states.items():
        x[cm.state_names.index(name)] = value
    return dict(zip(cm.variables, cm.outputs(t, x), strict=True))


def test_linear_loop_is_solved_exactly():
    cm, _ = _compile(CASE["loop_linear_divider"])
    assert cm is not None
    loops = [b for b in cm.system.blocks if isinstance(b, Loop)]
    assert len(loops) == 1 and loops[0].linear
    u, r1, r2, r3, c = 10.0, 1e3, 3e3, 250.0, 100e-6
    i_v, v_ic = _bond(cm, "i", "v"), _bond(cm, "v", "ic")
    for q in (0.0, 2.5e-4, 7.5e-4, -1e-4):
        vals = _values(cm, 0.1, {"Cl.q": q})
        e_c = q / c
        v = (u / r1 + e_c / r3) / (1 / r1 + 1 / r2 + 1 / r3)  # nodal analysis of the divider node
        assert vals[f"e{i_v}"] == pytest.approx(v, rel=1e-12, abs=1e-12)
        assert vals[f"f{i_v}"] == pytest.approx((u - v) / r1, rel=1e-12, abs=1e-15)
        assert vals[f"f{v_ic}"] == pytest.approx((v - e_c) / r3, rel=1e-12, abs=1e-15)


def test_linear_loop_simulates_to_the_closed_form():
    from bgdsl.runner.simulate import solver_settings
    from solvers.ode import integrate

    cm, _ = _compile(CASE["loop_linear_divider"])
    assert cm is not None
    res = integrate(cm.rhs, cm.x0, solver_settings(dict(cm.graph.settings)), cm.state_names)
    assert res.failure is None
    u, r1, r2, r3, c = 10.0, 1e3, 3e3, 250.0, 100e-6
    v_th, r_th = u * r2 / (r1 + r2), r1 * r2 / (r1 + r2)
    tau = (r_th + r3) * c
    q_exact = c * v_th * (1 - np.exp(-res.t / tau))
    assert res.t[-1] == pytest.approx(0.5)
    q = res.y[cm.state_names.index("Cl.q")]
    assert np.max(np.abs(q - q_exact)) <= 1e-7 * c * v_th


def test_nonlinear_loop_satisfies_its_equations():
    cm, _ = _compile(CASE["loop_nonlinear_divider"])
    assert cm is not None
    loops = [b for b in cm.system.blocks if isinstance(b, Loop)]
    assert len(loops) == 1 and not loops[0].linear
    u, r1, c1, r2, r3, c = 12.0, 2.0, 0.5, 6.0, 1.0, 0.1
    supply, i_v, v_ic = _bond(cm, "U", "i"), _bond(cm, "i", "v"), _bond(cm, "v", "ic")
    for t, q in ((0.0, 0.0), (0.3, 0.2), (1.0, 0.6), (2.0, -0.4), (0.5, 1.5)):
        vals = _values(cm, t, {"Cl.q": q})
        i, v, i_c = vals[f"f{supply}"], vals[f"e{i_v}"], vals[f"f{v_ic}"]
        e_c = q / c
        # the supply voltage splits over the nonlinear resistance and the node (KVL) …
        assert abs(u - (r1 * i + c1 * i**3) - v) <= 1e-9 * u
        # … and the supply current over the load and the capacitor branch (KCL)
        assert abs(i - v / r2 - i_c) <= 1e-9 * abs(i)
        assert abs(i_c - (v - e_c) / r3) <= 1e-9 * abs(i)
        assert vals[f"f{i_v}"] == pytest.approx(i, rel=1e-12)


# ---------------------------------------------------------------- the command line


def _cli(capsys, *args: str | Path) -> tuple[int, str, str]:
    """The CLI's own entry point, in process (the console script calls exactly this)."""
    from bgdsl.cli import main

    capsys.readouterr()
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def _check_rendered(case: Case, rc: int, stdout: str, stderr: str) -> None:
    assert TRACEBACK not in stderr and "internal error" not in stderr, stderr
    assert rc == (1 if case.has_errors else 0), stderr
    if case.has_errors:
        assert stdout == "", "nothing may be simulated after a compile error"
    for sev, code, line in case.expected:
        header = f"{sev}[{code}]:"
        assert header in stderr, stderr
        after = stderr[stderr.index(header):]
        assert re.match(rf"[^\n]*\n  --> {re.escape(str(case.path))}:{line}:\d+\n", after), after[:300]
    shown = re.findall(r"^(?:error|warning|note)\[\w+\]", stderr, flags=re.M)
    assert len(shown) == len(case.expected), stderr


@pytest.mark.parametrize("case", [c for c in CASES if c.expected], ids=[c.name for c in CASES if c.expected])
def test_cli_run_renders_every_diagnostic(case: Case, capsys, tmp_path: Path):
    rc, stdout, stderr = _cli(capsys, "run", case.path, "-o", tmp_path)
    _check_rendered(case, rc, stdout, stderr)


def test_console_script_run(tmp_path: Path):
    """The installed `bgdsl` script itself, on a causality error."""
    env = {k: v for k, v in os.environ.items() if k not in ("NO_COLOR", "FORCE_COLOR")}
    names = ("derivative_c_on_source",)
    procs = [subprocess.Popen([str(BGDSL), "run", str(CASE[n].path), "-o", str(tmp_path)], text=True, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for n in names]
    for name, proc in zip(names, procs, strict=True):
        stdout, stderr = proc.communicate(timeout=60)
        _check_rendered(CASE[name], proc.returncode, stdout, stderr)


def test_cli_equations_shows_causality_and_equations(capsys):
    rc, stdout, stderr = _cli(capsys, "equations", CASE["compliant_shaft_ok"].path)
    assert rc == 0 and stderr == "", stderr
    assert "## causality" in stdout
    table = stdout.split("## causality", 1)[1].split("# model", 1)[0]
    assert re.search(r"bond\s+power\s+effort into\s+line", table)
    for bond in ("motor → w_m", "w_m → Jm", "tq → Ks", "w_l → bl"):
        assert bond in table, table
    assert re.search(r"w_m → Jm\s+Jm\s+19", table), table  # the motor inertia receives effort
    for state in ("d(Jm.p)/dt = Jm.e", "d(Ks.q)/dt = Ks.f", "d(Jl.p)/dt = Jl.e"):
        assert state in stdout
    assert "## assignments" in stdout and "Ks.e = Ks.q / 0.002" in stdout


def test_cli_equations_shows_the_loop_and_its_warning(capsys):
    rc, stdout, stderr = _cli(capsys, "equations", CASE["loop_linear_divider"].path)
    assert rc == 0, stderr
    assert "warning[WC002]" in stderr
    assert "(arbitrary)" in stdout
    assert "algebraic loop (linear, solved exactly)" in stdout


def test_cli_emit_py_is_python(capsys):
    rc, stdout, stderr = _cli(capsys, "equations", "--emit", "py", CASE["loop_nonlinear_divider"].path)
    assert rc == 0, stderr
    assert "warning[WC001]" in stderr and "warning" not in stdout
    code = compile(stdout, "<bgdsl equations --emit py>", "exec")  # compiled, never executed
    assert "rhs" in code.co_names and "outputs" in code.co_names
    assert "rt.solve_newton" in stdout
    cm, _ = _compile(CASE["loop_nonlinear_divider"])
    assert cm is not None and stdout.rstrip("\n") == cm.code.source.rstrip("\n")
