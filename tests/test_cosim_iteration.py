"""The iterated macro step of solvers.cosim (issue 19, item 3): two linear units in an algebraic loop
(direct feedthrough in both directions, loop gain −0.81; benchmarks/cosim_loop.py defines them and
their monolithic solution, expm(M·t)·z0).

Without iteration this loop does not initialise in the default 100 passes, and blows up with linear
and quadratic extrapolation; iterated it converges at every extrapolation degree k with global
order k + 1 against the monolithic solution.
"""

from __future__ import annotations

import importlib.util
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solvers.cosim import (
    CosimUnit,
    CouplingConvergenceError,
    FixedStep,
    Initialization,
    Iteration,
    Master,
    RollbackUnsupported,
    VariableStep,
)
from solvers.cosim.iteration import Accelerator

_SPEC = importlib.util.spec_from_file_location(
    "cosim_loop", Path(__file__).resolve().parents[1] / "benchmarks" / "cosim_loop.py")
assert _SPEC is not None and _SPEC.loader is not None
loop = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(loop)


def master(k: int = 1, **kw) -> Master:
    return Master(list(loop.loop_units()), loop.CONNECTIONS, extrapolation=k, **kw)


# --- the reproducer, as it was -----------------------------------------------------------------------


def test_without_iteration_the_loop_does_not_start_and_blows_up_with_extrapolation() -> None:
    r = master(0, allow_algebraic_loops=True).run(0.0, 1.0, FixedStep(0.01))
    assert not r.ok and r.failure is not None and r.failure.phase == "initialize"
    assert "100 fixed-point passes" in r.failure.message and r.failure.signal in ("A.y", "B.y")
    assert isinstance(r.failure.error, CouplingConvergenceError)
    # The pass limit is a setting now: 0.81^n < 1e-12 needs n ≈ 132.
    ok = master(0, allow_algebraic_loops=True, init=Initialization(max_iter=300)).run(0.0, 1.0, FixedStep(0.01))
    assert ok.ok and np.max(np.abs(ok.signals["A.y"])) < 1.0
    for k in (1, 2):  # the extrapolated loop has an eigenvalue of modulus ≈ 2 per step
        r = master(k, allow_algebraic_loops=True, init=Initialization(max_iter=300)).run(0.0, 1.0, FixedStep(0.01))
        assert np.max(np.abs(r.signals["A.y"])) > 1e20


# --- iterated -----------------------------------------------------------------------------------------


def test_initialisation_solves_the_loop_in_a_few_sweeps() -> None:
    r = master(1, iteration=Iteration("iqn_ils", tol=1e-12)).run(0.0, 0.02, FixedStep(0.01))
    assert r.ok
    s = 1.0 - loop.GAIN  # y_A = (x_A + d_A·x_B)/(1 − g), y_B = (x_B + d_B·x_A)/(1 − g) at x = (1, 0)
    assert r.signals["A.y"][0] == pytest.approx(1.0 / s, rel=1e-12)
    assert r.signals["B.y"][0] == pytest.approx(loop.D_B / s, rel=1e-12)


#: The three coarser macro steps of the benchmark's table (the finer ones only confirm the order and
#: cost most of the time).
STEPS = (0.04, 0.02, 0.01)


@pytest.fixture(scope="module")
def orders() -> dict:
    return loop.order_table(STEPS)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_iterated_loop_converges_with_order_k_plus_1(orders, k: int) -> None:
    """Fitted over H = 40, 20, 10 ms (measured 0.97, 1.97, 2.95). Band ±0.1: the fit is slightly
    below k + 1 because the coarsest step is not yet asymptotic (the local orders rise towards
    k + 1 with smaller H: 0.96 → 0.99, 1.96 → 2.00, 2.94 → 2.99 down to 2.5 ms)."""
    errors, sweeps, order = orders[k]
    assert abs(order - (k + 1)) <= 0.1, (errors, order)
    assert all(b < a for a, b in zip(errors, errors[1:]))
    # IQN-ILS on a linear loop of one unknown signal: the first sweep, one secant update that is
    # exact, and the sweep that confirms it.
    assert max(sweeps) <= 4


@pytest.mark.parametrize("method, relaxation", [("iqn_ils", 1.0), ("aitken", 1.0), ("fixed_point", 0.5)])
@pytest.mark.parametrize("scheme", ["gauss_seidel", "jacobi"])
def test_every_method_reaches_the_same_converged_solution(method: str, relaxation: float, scheme: str) -> None:
    """The converged coupling does not depend on how it was reached: every method ends at the same
    solution to the iteration tolerance's order (1e-12 relative → 1e-9 absolute over 50 steps).
    With Gauss-Seidel (one unknown, gain g = −0.81) constant relaxation ω = 0.5 contracts by
    |1 − ω(1 − g)| = 0.095 per sweep. With Jacobi both signals are unknown and the sweep's
    eigenvalues are ±√g = ±0.9i: one scalar ω can do no better than |1 − ω(1 − 0.9i)| ≥ 0.67 per
    sweep (≈ 50 sweeps to 1e-13), while IQN-ILS needs 4 — what docs/cosim.md recommends."""
    ref = master(2, scheme="gauss_seidel", iteration=Iteration("iqn_ils", tol=1e-13)).run(0.0, 0.5, FixedStep(0.01))
    it = Iteration(method, tol=1e-13, relaxation=relaxation, max_iter=100)
    r = master(2, scheme=scheme, iteration=it).run(0.0, 0.5, FixedStep(0.01))
    assert r.ok and ref.ok
    if scheme == "gauss_seidel":
        np.testing.assert_allclose(r.signals["A.y"], ref.signals["A.y"], rtol=0, atol=1e-9)
    else:  # Jacobi iterates both signals, to the same fixed point
        np.testing.assert_allclose(r.signals["B.y"], ref.signals["B.y"], rtol=0, atol=1e-9)
    assert np.all(r.iterations >= 2) and r.iteration == method
    if scheme == "jacobi":
        assert np.mean(r.iterations) <= 4 if method == "iqn_ils" else np.mean(r.iterations) > 20


def test_non_convergence_names_the_unit_the_signal_and_the_time() -> None:
    """Plain fixed point (ω = 1) contracts by only |g| = 0.81 per sweep: 30 sweeps leave 2e-3."""
    it = Iteration("fixed_point", tol=1e-10, max_iter=30)
    r = master(1, iteration=it, init=Initialization(max_iter=300)).run(0.0, 1.0, FixedStep(0.01))
    f = r.failure
    assert f is not None and f.phase == "iterate" and f.reason == "coupling did not converge"
    assert f.unit == "B" and f.signal == "B.y" and f.t_reached == 0.0
    assert "30 sweeps" in f.message and "t = 0 s" in f.message
    err = f.error
    assert isinstance(err, CouplingConvergenceError) and err.iterations == 30 and err.residual > err.bound
    with pytest.raises(CouplingConvergenceError, match=r"B\.y"):
        r.raise_for_failure()
    # the result holds what was reached: t0 only
    assert list(r.t) == [0.0] and r.stats.macro_steps == 0


class _NoRollback(CosimUnit):
    name, inputs, outputs = "plain", ("u",), ("y",)
    feedthrough = frozenset({("u", "y")})

    def initialize(self, t0, inputs):
        return {"y": 0.5 * inputs["u"]}

    def do_step(self, t, h, inputs):
        self.u = inputs["u"](h)

    def get_outputs(self):
        return {"y": 0.5 * self.u}


def test_iteration_refuses_a_unit_that_cannot_roll_back() -> None:
    a, _ = loop.loop_units()
    with pytest.raises(RollbackUnsupported, match="'plain'") as exc:
        Master([a, _NoRollback()], ["A.y -> plain.u", "plain.y -> A.u"], iteration=Iteration("aitken"))
    assert exc.value.units == ("plain",)
    Master([a, _NoRollback()], ["A.y -> plain.u", "plain.y -> A.u"], allow_algebraic_loops=True)  # not iterated: ok


def test_iteration_with_error_controlled_steps() -> None:
    """Variable macro steps with rejection (every unit rolls back) and iteration together: the
    error stays within what the tolerance asks (E2 of the converged step, rtol 1e-5 on signals
    of size ≈ 0.5 → ≈ 1e-5 per step; over ≈ 100 steps of a decaying oscillation the global error
    stays below 1e-4), and the loop is solved at every step."""
    r = master(2, iteration=Iteration("iqn_ils", tol=1e-12)).run(0.0, 1.0, VariableStep(rtol=1e-5, atol=1e-8))
    assert r.ok and r.t[-1] == 1.0
    ref = loop.exact_outputs(r.t)
    assert np.max(np.abs(r.signals["A.y"] - ref[0])) < 1e-4
    # a start-up sub-step of ≈ 1 µs moves the signals by less than the tolerance: one sweep is
    # converged there; every step of a useful length needs the loop solved
    assert np.all(r.iterations[r.h > 1e-3] >= 2)


def test_iteration_settings_are_validated() -> None:
    for bad in ({"method": "newton"}, {"tol": 0.0}, {"tol": 1.5}, {"max_iter": 0}, {"max_iter": 2.5},
                {"relaxation": 0.0}, {"relaxation": 1.5}, {"atol": -1.0}):
        with pytest.raises(ValueError):
            Iteration(**{"method": "aitken", **bad})
    for bad in ({"max_iter": 0}, {"tol": 0.0}):
        with pytest.raises(ValueError):
            Initialization(**bad)


def test_update_rules_on_a_linear_map() -> None:
    """F(x) = G·x + c with ρ(G) < 1: Aitken is exact for a scalar after two updates; IQN-ILS for
    n unknowns after n + 1 sweeps (the secant model then spans the space); fixed point contracts."""
    g, c = 0.9, 2.0  # fixed point x* = c / (1 − g) = 20
    acc = Accelerator("aitken", 1.0)
    x = 0.0
    for _ in range(3):
        x = float(acc.update(np.array([x]), np.array([g * x + c]))[0])
    assert x == pytest.approx(20.0, rel=1e-12)
    gm = np.array([[0.5, 0.4], [-0.3, 0.6]])
    cv = np.array([1.0, -2.0])
    star = np.linalg.solve(np.eye(2) - gm, cv)
    acc = Accelerator("iqn_ils", 1.0)
    xv = np.zeros(2)
    for _ in range(3):
        xv = acc.update(xv, gm @ xv + cv)
    np.testing.assert_allclose(xv, star, rtol=1e-12)
    acc = Accelerator("fixed_point", 1.0)
    xv = np.zeros(2)
    for _ in range(200):
        xv = acc.update(xv, gm @ xv + cv)
    np.testing.assert_allclose(xv, star, rtol=1e-10)
    assert math.isfinite(float(acc.update(xv, xv)[0]))  # a zero residual is a fixed point


def test_the_python_api_example_of_the_docs_runs(tmp_path: Path) -> None:
    """docs/cosim.md, *The master's Python API*: the example runs as written and prints its result."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "cosim.md").read_text()
    section = doc.split("## The master's Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None
    script = tmp_path / "example.py"
    script.write_text(code.group(1))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=False,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 0, proc.stderr
    assert "sweeps per macro step" in proc.stdout


def _stiff_pair(k_rate: float) -> list:
    """A: y = −u (feedthrough, no dynamics); B: ẋ = K·u, output x (no feedthrough); u_A = x,
    u_B = y_A, so ẋ = −K·x, x = e^(−K·t). Iterated with sequence (A, B), a sweep maps the guess of x
    at the step's end to x(0) − K·∫(interpolated guess): with linear interpolation its slope is
    −K·H/2, so plain fixed point converges only for H < 2/K."""
    from solvers.cosim import OdeUnit

    a = OdeUnit("A", lambda t, x, u: [0.0], [0.0], inputs=("u",), outputs=("y",),
                output_map=lambda t, x, u: [-u[0]], state_names=("z",))
    b = OdeUnit("B", lambda t, x, u: [k_rate * u[0]], [1.0], inputs=("u",), outputs=("x",), state_names=("x",))
    return [a, b]


def test_a_step_that_does_not_converge_is_retried_shorter_when_steps_may_be_rejected() -> None:
    rate = 100.0
    it = Iteration("fixed_point", tol=1e-10, max_iter=30)
    fixed = Master(_stiff_pair(rate), ["A.y -> B.u", "B.x -> A.u"], iteration=it).run(0.0, 0.2, FixedStep(0.05))
    assert fixed.failure is not None and fixed.failure.phase == "iterate" and fixed.failure.signal == "B.x"
    r = Master(_stiff_pair(rate), ["A.y -> B.u", "B.x -> A.u"], iteration=it).run(
        0.0, 0.2, VariableStep(rtol=1e-3, atol=1e-6, h_initial=1e-3))
    assert r.ok and r.t[-1] == 0.2
    assert any(math.isinf(x.error) for x in r.rejected)  # not converged in 30 sweeps: retried, not failed
    assert np.all(rate * r.h / 2 < 1)  # every accepted step is one the iteration can converge on
    # the error controller's rtol 1e-3 on a signal decaying from 1: measured 1.9e-5
    assert np.max(np.abs(r.signals["B.x"] - np.exp(-rate * r.t))) < 1e-3
