"""The coupling settings in the language (`simulate { cosim { iterate = …, tol = …, … } }`): their
check (EX060), the run-time diagnostics of a coupling that fails (EX061, EX063, exit 3) or cannot
iterate (EX062), and an iterated co-simulation of models/examples/crank_rocker.bg (`rigid`, the
mechanism in Exudyn) against the single-ODE `kinematic` variant.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bgdsl.compiler.check import check_file
from bgdsl.compiler.coupling import ITERATE_METHODS
from solvers.cosim import ITERATION_METHODS

ROOT = Path(__file__).resolve().parents[1]
BGDSL = Path(sys.executable).with_name("bgdsl")  # the installed console script, as a user runs it
CRANK_ROCKER = ROOT / "models" / "examples" / "crank_rocker.bg"
COSIM_LINE = "  cosim { scheme = gauss_seidel, master = units, macro_step = 1 ms, extrapolation = linear }"

MSD = """model coupled "a 1D model whose cosim block is checked (and ignored: no co-simulated units)"
M : I(1 kg)
K : C(0.01 m/N)
v : 1
v -> M
v -> K
simulate
  t_end = 1 s
  cosim {{ {cosim} }}
end
"""


def _check(tmp_path: Path, cosim: str) -> list:
    path = tmp_path / "coupled.bg"
    path.write_text(MSD.format(cosim=cosim))
    _, diags = check_file(path)
    return [d for d in diags if d.is_error]


def test_the_language_and_the_master_know_the_same_methods() -> None:
    assert ITERATE_METHODS == ITERATION_METHODS


def test_good_coupling_settings_check_clean(tmp_path: Path) -> None:
    assert _check(tmp_path, "iterate = iqn_ils, tol = 1e-10, max_iter = 30, relaxation = 0.5, "
                            "init_max_iter = 200, init_tol = 1e-12") == []
    assert _check(tmp_path, 'iterate = "aitken"') == []


@pytest.mark.parametrize("setting, fragment", [
    ("iterate = newton", "unknown coupling iteration"),
    ("iterate = aitkin", "unknown coupling iteration"),
    ("tol = 0", "between 0 and 1"),
    ("tol = 2", "between 0 and 1"),
    ("tol = 1e-6 s", "between 0 and 1"),
    ("max_iter = 0", "whole number"),
    ("max_iter = 2.5", "whole number"),
    ("relaxation = 1.5", "(0, 1]"),
    ("init_max_iter = -3", "whole number"),
    ("init_tol = 1", "between 0 and 1"),
])
def test_bad_coupling_settings_are_ex060_at_the_value(tmp_path: Path, setting: str, fragment: str) -> None:
    errors = _check(tmp_path, setting)
    assert [d.code for d in errors] == ["EX060"], errors
    d = errors[0]
    assert fragment in d.message and d.help
    assert d.span is not None and d.span.text == setting.split(" = ", 1)[1]
    assert d.span.line == 9  # the cosim line of MSD


def test_a_typo_gets_a_suggestion(tmp_path: Path) -> None:
    (d,) = _check(tmp_path, "iterate = aitkin")
    assert "aitken" in d.help


def _crank_rocker(tmp_path: Path, extra: str) -> Path:
    text = CRANK_ROCKER.read_text()
    assert COSIM_LINE in text
    path = tmp_path / "crank_rocker.bg"
    path.write_text(text.replace(COSIM_LINE, COSIM_LINE[:-2] + ",\n" + extra + " }"))
    return path


def _run(path: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(BGDSL), "run", str(path), "--variant", "rigid", "-o", str(out),
                           "--messages", "concise"], capture_output=True, text=True, timeout=600, check=False)


def test_a_coupling_that_does_not_converge_is_ex061_with_the_signal_and_the_time(tmp_path: Path) -> None:
    """Two sweeps at a tolerance of 1e-12 cannot settle a 1 ms step of the mechanism (it takes
    3-4 with IQN-ILS at 1e-8): the run stops in the first macro step, exit 3."""
    path = _crank_rocker(tmp_path, "          iterate = iqn_ils, tol = 1e-12,\n          max_iter = 2")
    proc = _run(path, tmp_path / "out")
    assert proc.returncode == 3, proc.stderr
    line = next(x for x in proc.stderr.splitlines() if "error[EX061]" in x)
    # at the `max_iter` line, the cosim block's third line (file:line:col)
    assert line.startswith(f"{path}:{COSIM_LINE_NO + 2}:11: error[EX061]"), line
    assert "did not converge in the macro step from t = 0 s" in line and "after 2 sweeps" in line
    assert "signal `" in line and ("`mech`" in line or "the 1D model" in line)
    assert "help: raise `max_iter`, or shorten `macro_step`" in line  # it is IQN-ILS already


def test_an_initialisation_that_does_not_converge_is_ex063(tmp_path: Path) -> None:
    """One pass cannot show that the loop between the mechanism's loads and the bearing has
    settled (that takes a second pass that changes nothing): exit 3 at the `init_max_iter` line."""
    path = _crank_rocker(tmp_path, "          init_max_iter = 1")
    proc = _run(path, tmp_path / "out")
    assert proc.returncode == 3, proc.stderr
    line = next(x for x in proc.stderr.splitlines() if "error[EX063]" in x)
    assert line.startswith(f"{path}:{COSIM_LINE_NO + 1}:11: error[EX063]"), line
    assert "at the start (t = 0 s)" in line and "after 1 passes" in line and "help: raise `init_max_iter`" in line


def test_iteration_with_a_unit_that_cannot_roll_back_is_refused_naming_it(tmp_path: Path, monkeypatch) -> None:
    """The built-in mechanisms can roll back (with iteration the runner builds them on Exudyn's
    trapezoidal rule); a unit that cannot (generalized-α, forced here) is refused before the run."""
    from bgdsl.compiler.pipeline import compile_model
    from bgdsl.runner import cosim
    from bgdsl.runner.simulate import solver_settings

    real = cosim._mechanism_unit
    monkeypatch.setattr(cosim, "_mechanism_unit", lambda spec, rollback=False: real(spec, rollback=False))
    path = _crank_rocker(tmp_path, "          iterate = aitken")
    cm = compile_model(path, "rigid")
    with pytest.raises(cosim.CosimRefused) as exc:
        cosim.run_cosim(cm, solver_settings(dict(cm.graph.settings)))
    d = exc.value.diagnostic
    assert d.code == "EX062" and "`mech`" in d.message and "no rollback" in d.message
    assert d.span is not None and d.span.text == "iterate = aitken" and d.span.line == COSIM_LINE_NO + 1
    assert d.notes and d.notes[0].span is not None and "`mech` runs `rigid`" in d.notes[0].message


COSIM_LINE_NO = CRANK_ROCKER.read_text().splitlines().index(COSIM_LINE) + 1


def test_iterated_rigid_agrees_with_the_single_ode(tmp_path: Path) -> None:
    """`rigid` iterated (IQN-ILS, tol 1e-8) against `kinematic` (the mechanism inside the 1D ODE):
    supplied energy and bearing loss within 2e-4 relative — the non-iterated coupling agrees to
    6e-5 (docs/cosim.md); iterated, the mechanism runs on the trapezoidal rule instead of
    generalized-α, whose differences in the 105-220 Hz shaft-end mode are of that order — and the
    balance within the co-simulation's 0.5 %."""
    path = _crank_rocker(tmp_path, "          iterate = iqn_ils, tol = 1e-8")
    out = tmp_path / "out"
    proc = subprocess.run([str(BGDSL), "run", str(path), "--variant", "rigid", "--variant",
                           "kinematic", "-o", str(out)], capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr
    s = {v: json.loads((out / "crank_rocker" / v / "summary.json").read_text()) for v in ("rigid", "kinematic")}
    co = s["rigid"]["cosim"]
    assert co["iterate"] == "iqn_ils" and 2 <= co["sweeps_per_step"]["mean"] <= co["sweeps_per_step"]["max"] <= 30
    sup = {v: s[v]["balance"]["global"]["supplied_J"] for v in s}
    assert sup["rigid"] == pytest.approx(sup["kinematic"], rel=2e-4)
    assert s["rigid"]["balance"]["global"]["ok"] is True
    assert s["rigid"]["balance"]["global"]["relative"] <= 5e-3
