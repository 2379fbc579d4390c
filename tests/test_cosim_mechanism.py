"""The rapier drive co-simulated in Exudyn from a .bg model: against its kinematic 1D fidelity,
the mechanism's and the whole model's energy balance, loop-breakers per connection."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("exudyn")

from bgdsl.compiler.pipeline import compile_model
from bgdsl.diagnostics import CompileError
from bgdsl.energy.ledger import build_ledger
from bgdsl.runner.simulate import run_variant

HERE = Path(__file__).parent / "models" / "mechanism"
MODEL = HERE / "cosim_rigid.bg"


def cosim_run(macro_step: float, variant: str = "rigid", model: Path = MODEL, **cosim):
    cm = compile_model(model, variant)
    settings = dict(cm.graph.settings)
    settings["cosim"] = {**settings["cosim"], "macro_step": macro_step, **cosim}
    cm = dataclasses.replace(cm, graph=dataclasses.replace(cm.graph, settings=settings))
    run = run_variant(cm, None)
    assert run.ok, run.failure_text()
    return cm, run, build_ledger(cm, run.ode, run.table, run.cosim_energy)


@pytest.fixture(scope="module")
def kinematic():
    run = run_variant(compile_model(MODEL), None)
    assert run.ok
    return run


@pytest.fixture(scope="module")
def rigid():
    return {h: cosim_run(h) for h in (1e-3, 5e-4)}


def _max_rel(run, ref, column):
    t = run.table["time"].to_numpy()
    expected = np.interp(t, ref.table["time"].to_numpy(), ref.table[column].to_numpy())
    return float(np.max(np.abs(run.table[column].to_numpy() - expected)) / np.max(np.abs(expected)))


def test_rigid_cosimulation_agrees_with_the_kinematic_model(kinematic, rigid):
    # Same drive, same shaft end, same joint dampers. The difference is the co-simulation's coupling
    # error (linear extrapolation: O(H²)) plus generalized-α's (the shaft end's 0.1 kHz mode is in
    # Exudyn); measured 1.1 % → 0.21 % in crank speed and 5.0 % → 0.60 % in the crank-bearing load
    # from H = 1 ms to 0.5 ms. The bounds leave 2× margin and demand the convergence.
    errors = {h: (_max_rel(run, kinematic, "mech.crank_speed"), _max_rel(run, kinematic, "mech.joint1.Fr"))
              for h, (_cm, run, _l) in rigid.items()}
    assert errors[5e-4][0] < 5e-3 and errors[5e-4][1] < 2e-2
    assert errors[5e-4][0] < errors[1e-3][0] / 3 and errors[5e-4][1] < errors[1e-3][1] / 3


def test_mechanism_energy_balance_within_half_a_percent_and_better_with_smaller_steps(rigid):
    rel = {}
    for h, (_cm, _run, ledger) in rigid.items():
        unit = ledger.cosim["units"]["mech"]
        # drive work = Δ(kinetic + potential) + friction and damping work + residual
        assert unit["supplied"] == pytest.approx(unit["stored"] + unit["dissipated"] + unit["residual"], rel=1e-12)
        rel[h] = abs(unit["residual"]) / unit["supplied"]
    assert rel[1e-3] < 5e-3
    assert rel[5e-4] < rel[1e-3]


def test_coupling_residual_is_in_the_ledger_and_closes_the_global_balance(rigid):
    _cm, _run, ledger = rigid[5e-4]
    bonds = ledger.cosim["bonds"]
    assert set(bonds) == {"mech.crank", *(f"mech.joint{j}" for j in range(1, 7))}
    for b in bonds.values():
        assert b["residual_J"] == pytest.approx(b["E_model_J"] - b["E_unit_J"], abs=1e-12)
    # supplied = Δstored(1D) + Δstored(3D) + dissipated + coupling residuals + 3D residual: what is
    # left over is the 1D integrator's error (rtol 1e-8) — the global residual is dominated by the
    # coupling and the 3D integrator, both reported
    # the crank's energy goes into the unit, the joints' friction energy out of it
    assert bonds["mech.crank"]["direction"] == 1 and {bonds[f"mech.joint{j}"]["direction"] for j in range(1, 7)} == {-1}
    coupling = sum(b["direction"] * b["residual_J"] for b in bonds.values())
    unit = ledger.cosim["units"]["mech"]
    # the unit's own dissipation (the crank shaft end's damper) is a ledger row of the mechanism
    damping = next(r for r in ledger.elements if r.element == "mech.3D.damping")
    assert damping.dissipated_J == pytest.approx(unit["damping_work"], rel=1e-12) and damping.dissipated_J > 0
    assert damping.category == "mechanisms"
    explained = coupling + unit["residual"]
    assert ledger.balance.residual_J == pytest.approx(explained, abs=1e-4 * ledger.balance.supplied_J)
    assert ledger.balance.relative < 1e-3


def bearing_on_joint6(path: Path, connections: str) -> Path:
    """The test model with a library `Bearing` on joint 6 instead of its damper, its load
    connections given as .bg lines; written to `path`."""
    path.write_text(MODEL.read_text().replace("import mechanism", "import mechanism\nimport machine")
                    .replace("D6 : R(0.01 N*m*s/rad)", 'D6 : Bearing(series = "6206")')
                    .replace("mech.joint6 -> D6", f"mech.joint6 -> D6.shaft\n{connections}"))
    return path


def test_loop_breakers_are_applied_and_listed(tmp_path):
    model = bearing_on_joint6(tmp_path / "loops.bg", "mech.joint6.Fr -> D6.Fr via postprocess\n"
                                                     "mech.joint1.Fr -> D6.Fa via previous")
    for variant, expected in (("rigid", "previous: the value"), (None, "exact (model exchange")):
        cm = compile_model(model, variant)
        applied = {b["connection"]: b["applied"] for b in cm.graph.loop_breakers}
        assert applied["mech.joint1.Fr -> D6.Fa"].startswith(expected)
        assert applied["mech.joint6.Fr -> D6.Fr"].startswith("postprocess")
    _cm, _run, ledger = cosim_run(1e-3, "rigid", model)
    # the bearing ran lossless; its loss was computed afterwards from the recorded speed and load
    assert ledger.postprocessed["D6.r"] > 0
    bearing = next(r for r in ledger.elements if r.element == "D6.r")
    assert bearing.dissipated_J == pytest.approx(0.0, abs=1e-12)


def test_solve_on_a_cosimulated_signal_is_refused(tmp_path):
    model = bearing_on_joint6(tmp_path / "solve.bg", "mech.joint6.Fr -> D6.Fr via solve")
    with pytest.raises(CompileError) as exc:
        compile_model(model, "rigid")
    assert [d.code for d in exc.value.diagnostics if d.is_error] == ["ER018"]
    compile_model(model)  # the kinematic fidelity solves the loop inside the ODE


def test_flexible_reduced_fidelity_runs_and_keeps_the_balance():
    _cm, run, ledger = cosim_run(1e-3, "flexible")
    unit = ledger.cosim["units"]["mech"]
    assert abs(unit["residual"]) / unit["supplied"] < 5e-3  # the same 0.5 % bound as the rigid one
    assert run.table["mech.joint1.Fr"].abs().max() > 0


def test_variable_macro_step_with_error_control(rigid):
    _cm, run, ledger = cosim_run({"adaptive": True, "tol": 1e-3, "min": 1e-4, "max": 5e-3})
    steps = np.diff(np.asarray(run.cosim.master.t))  # the communication grid (the table is on the output grid)
    assert steps.max() > 1.5 * steps.min()  # the controller did change the step
    assert ledger.balance.relative < 5e-3


def test_master_chooses_which_side_steps_first(rigid):
    """`cosim { master = model }` steps the 1D model first (the seed paper's order); the default
    steps the units first. Both run and keep the balance; they are different couplings, so their
    results differ by the coupling error (0.5 ms: a few 1e-3 in the crank speed)."""
    _cm, units_first, _l = rigid[5e-4]
    _cm, model_first, ledger = cosim_run(5e-4, master="model")
    assert units_first.cosim.master.sequence[-1] == "model" and model_first.cosim.master.sequence[0] == "model"
    assert ledger.balance.relative < 1e-3
    a, b = (r.table["mech.crank_speed"].to_numpy() for r in (units_first, model_first))
    assert 0 < np.max(np.abs(a - b)) < 2e-2 * np.max(np.abs(a))
