"""The simulated time a long run has reached is told to the progress display: the Python
integrator and the co-simulation master call `on_step(t)` at every accepted step, in order, ending
at t_end, and the runner's hook keeps the last value (bgdsl.runner.progress.SIMULATED)."""

from __future__ import annotations

from bgdsl.compiler.pipeline import compile_model
from bgdsl.runner.progress import SIMULATED
from bgdsl.runner.simulate import run_variant
from solvers.cosim import FixedStep, Master, OdeUnit
from solvers.ode import SolverSettings, integrate


def test_integrate_tells_every_accepted_step():
    seen: list[float] = []
    settings = SolverSettings(method="RK45", t_start=0.0, t_end=2.0, output_step=0.1)
    res = integrate(lambda t, y: -y, [1.0], settings, on_step=seen.append)
    assert len(seen) == res.stats.n_steps and seen == sorted(seen) and seen[-1] == 2.0


def test_master_tells_every_communication_point():
    unit = OdeUnit("u", lambda t, x, u: -x, [1.0], outputs=("x",), state_names=("x",))
    seen: list[float] = []
    result = Master([unit], []).run(0.0, 1.0, FixedStep(0.1), on_step=seen.append)
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) == len(result.t) - 1


def test_a_python_run_leaves_its_end_time_for_the_display(tmp_path):
    path = tmp_path / "m.bg"
    path.write_text('model m\nM : I(1 kg, p0 = 1 N*s)\nD : R(2 N*s/m)\nv : 1\nv -> M\nv -> D\n'
                    'simulate { t_end = 0.5 s, output_step = 10 ms, method = "LSODA" }\n', encoding="utf-8")
    SIMULATED["t"] = None
    run_variant(compile_model(path), None)
    assert SIMULATED["t"] == 0.5
