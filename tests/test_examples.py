"""Every model in models/examples/ runs as a user runs it: `bgdsl check`, then `bgdsl run
--all-variants`, with the model's own settings, and every variant closes its energy balance.

The commands run in-process (`bgdsl.cli.main`, as tests/test_reports.py does) to stay fast; the
examples are written to be short. tests/test_cli.py checks them with the installed console script
and tests/test_reports.py holds the default variant of each to the exact ledger's 1e-6; here every
variant is run and judged by what `run` itself wrote into its summary.json: status ok, and a global
and per-component relative residual within the tolerance the ledger states for that run (1e-6 for
the exact ledger, 0.5 % with a co-simulation: bgdsl/constants.py).

The co-simulated example, crank_rocker.bg (docs/cosim.md), is also held to what it is there to
show: its `rigid` variant really runs the mechanism in Exudyn, the mechanism's own balance and the
coupling residual stay small, and it agrees with the single-ODE `kinematic` variant.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bgdsl.cli import EXIT_OK, main
from bgdsl.compiler.check import check_file

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((REPO / "models" / "examples").glob("*.bg"))
COSIM_EXAMPLE = REPO / "models" / "examples" / "crank_rocker.bg"


def _declared_variants(model: Path) -> list[str]:
    """The variants `run --all-variants` must produce: the declared ones, or `default`."""
    program, diags = check_file(model)
    assert program is not None and not any(d.is_error for d in diags), diags
    return list(program.variants) or ["default"]


def _run_all(model: Path, out: Path, capsys) -> dict[str, dict]:
    """`bgdsl check MODEL` and `bgdsl run MODEL --all-variants -o OUT`; each variant's summary."""
    assert main(["check", str(model)]) == EXIT_OK, capsys.readouterr().err
    code = main(["run", str(model), "--all-variants", "-o", str(out)])
    captured = capsys.readouterr()
    assert code == EXIT_OK, captured.out + captured.err
    root = out / model.stem
    return {v: json.loads((root / v / "summary.json").read_text(encoding="utf-8"))
            for v in _declared_variants(model)}


@pytest.fixture(scope="module")
def cosim_summaries(tmp_path_factory) -> dict[str, dict]:
    """crank_rocker.bg run once for the tests of its co-simulation (capsys is function-scoped)."""
    out = tmp_path_factory.mktemp("crank_rocker")
    assert main(["run", str(COSIM_EXAMPLE), "--all-variants", "-o", str(out)]) == EXIT_OK
    return {v: json.loads((out / "crank_rocker" / v / "summary.json").read_text(encoding="utf-8"))
            for v in _declared_variants(COSIM_EXAMPLE)}


def test_the_examples_include_a_cosimulated_model():
    assert COSIM_EXAMPLE in EXAMPLES
    assert len(EXAMPLES) >= 7


@pytest.mark.parametrize("model", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_checks_runs_and_closes_its_balance_in_every_variant(model: Path, tmp_path: Path, capsys):
    summaries = _run_all(model, tmp_path, capsys)
    for variant, s in summaries.items():
        assert s["status"] == "ok", (variant, s["solver"]["message"])
        tol = s["ledger"]["balance_tol"]
        glob = s["balance"]["global"]
        assert glob["ok"] is True and glob["relative"] <= tol, (variant, glob)
        for name, comp in s["balance"]["components"].items():
            assert comp["ok"] is True, (variant, name, comp)
        # the balance is not empty: the model moved energy (a run that did nothing would pass above)
        assert abs(glob["supplied_J"]) + abs(glob["stored_J"]) > 0, (variant, glob)


def test_cosim_example_runs_the_mechanism_in_exudyn(cosim_summaries):
    assert set(cosim_summaries) == {"kinematic", "rigid"}
    kin, rigid = cosim_summaries["kinematic"], cosim_summaries["rigid"]
    assert kin["fidelity"]["mech"]["fidelity"] == "kinematic" and kin["cosim"] is None
    assert rigid["fidelity"]["mech"]["fidelity"] == "rigid"
    cosim = rigid["cosim"]
    assert cosim is not None and cosim["rejected_steps"] == 0
    # 1 ms macro steps over 1 s (the master may split the first step for its extrapolation history)
    assert 1000 <= cosim["macro_steps"] <= 1010
    assert set(cosim["bonds"]) == {"mech.crank", *(f"mech.joint{j}" for j in range(1, 7))}


def test_cosim_example_mechanism_and_coupling_balances(cosim_summaries):
    rigid = cosim_summaries["rigid"]
    cosim, tol = rigid["cosim"], rigid["ledger"]["balance_tol"]
    unit = cosim["units"]["mech"]
    # the unit's own books: drive work = Δstored + friction and damping work + residual (exact identity)
    assert unit["supplied"] == pytest.approx(unit["stored"] + unit["dissipated"] + unit["residual"], rel=1e-9)
    # its residual (generalized-α's numerical dissipation) within the co-simulation's 0.5 % of the
    # energy the mechanism handles; measured 1.6e-3 of the drive work at 1 ms
    handled = abs(unit["supplied"]) + abs(unit["stored"]) + abs(unit["dissipated"])
    assert abs(unit["residual"]) <= tol * handled, unit
    # the energy the exchange created, against everything supplied: measured ~1e-5
    assert abs(cosim["coupling_residual_J"]) <= tol * abs(rigid["balance"]["global"]["supplied_J"]), cosim
    # the bearing on joint 1 dissipates in the 1D ledger what the unit's joint 1 lost to friction
    joint1 = cosim["bonds"]["mech.joint1"]
    assert joint1["E_model_J"] > 0
    assert joint1["E_unit_J"] == pytest.approx(joint1["E_model_J"], rel=tol)


def test_cosim_example_rigid_agrees_with_kinematic(cosim_summaries):
    kin, rigid = cosim_summaries["kinematic"], cosim_summaries["rigid"]
    # Same mechanism, two fidelities: the difference is the coupling error of linear extrapolation
    # at 1 ms plus generalized-α's on the shaft end's 0.1 kHz mode. Measured: supplied and every
    # category but `mechanisms` within 0.01 %; bound 1 %. The mechanism's own dissipation (the
    # shaft-end damper, 9 mJ) is the part of the drive that resolves this mode, measured +5 %;
    # bound 20 %.
    assert rigid["totals"]["supplied_J"] == pytest.approx(kin["totals"]["supplied_J"], rel=1e-2)
    for category in ("motor", "bearings", "gears"):
        assert rigid["by_category"][category]["dissipated_J"] == pytest.approx(
            kin["by_category"][category]["dissipated_J"], rel=1e-2), category
    assert rigid["by_category"]["mechanisms"]["dissipated_J"] == pytest.approx(
        kin["by_category"]["mechanisms"]["dissipated_J"], rel=0.2)
    # the bearing's loss is real: a few W (SKF model of a 6206-2RSH at 300 rpm, 1.9 kN peak)
    assert 1.0 < kin["by_category"]["bearings"]["dissipated_J"] < 10.0
