"""Every model in models/examples/ runs as a user runs it: `bgdsl check`, then `bgdsl run
--all-variants`, with the model's own settings, and every variant closes its energy balance.

The commands run in-process (`bgdsl.cli.main`, as tests/test_reports.py does) to stay fast; the
examples are written to be short. tests/test_cli.py checks them with the installed console script
and tests/test_reports.py holds the default variant of each to the exact ledger's 1e-6; here every
variant is run and judged by what `run` itself wrote into its summary.json: status ok, and a global
and per-component relative residual within the tolerance the ledger states for that run (1e-6 for
the exact ledger, 0.5 % with a co-simulation: bgdsl/constants.py); a variant that ran as one ODE
is held to 1e-6 even in a model whose `cosim` block widens the stated tolerance.

The co-simulated example, crank_rocker.bg (docs/cosim.md), is also held to what it is there to
show: its `rigid` variant really runs the mechanism in Exudyn, the mechanism's own balance and the
coupling residual stay small, and it agrees with the single-ODE `kinematic` variant.
"""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bgdsl.cli import EXIT_OK, main
from bgdsl.compiler.check import check_file
from bgdsl.constants import BALANCE_TOL_EXACT
from bgdsl.library.bearing import skf_moment

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((REPO / "models" / "examples").glob("*.bg"))
COSIM_EXAMPLE = REPO / "models" / "examples" / "crank_rocker.bg"


@dataclass(frozen=True)
class ExampleRun:
    """What `bgdsl check` and `bgdsl run --all-variants` of one example left behind."""

    check_code: int
    run_code: int
    messages: str  # their stdout and stderr
    folder: Path  # OUT/<model>/
    variants: tuple[str, ...]  # what --all-variants must run: `default`, then the declared variants

    def summary(self, variant: str) -> dict:
        return json.loads((self.folder / variant / "summary.json").read_text(encoding="utf-8"))


def _all_variants(model: Path) -> tuple[str, ...]:
    program, diags = check_file(model)
    assert program is not None and not any(d.is_error for d in diags), diags
    return ("default", *program.variants)


@pytest.fixture(scope="module")
def example_run(tmp_path_factory) -> Callable[[Path], ExampleRun]:
    """Runs each example once per module (the co-simulated one serves several tests)."""
    done: dict[Path, ExampleRun] = {}

    def run(model: Path) -> ExampleRun:
        if model not in done:
            out = tmp_path_factory.mktemp(model.stem)
            text = io.StringIO()
            with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
                check_code = main(["check", str(model)])
                run_code = main(["run", str(model), "--all-variants", "-o", str(out)])
            done[model] = ExampleRun(check_code, run_code, text.getvalue(), out / model.stem,
                                     _all_variants(model))
        return done[model]

    return run


@pytest.fixture(scope="module")
def cosim_out(example_run) -> Path:
    """crank_rocker's output folder, after a successful run of all its variants."""
    run = example_run(COSIM_EXAMPLE)
    assert run.check_code == run.run_code == EXIT_OK, run.messages
    return run.folder


@pytest.fixture(scope="module")
def cosim_summaries(example_run, cosim_out: Path) -> dict[str, dict]:
    run = example_run(COSIM_EXAMPLE)
    return {v: run.summary(v) for v in run.variants}


def test_the_examples_include_a_cosimulated_model():
    assert COSIM_EXAMPLE in EXAMPLES
    assert len(EXAMPLES) >= 7


@pytest.mark.parametrize("model", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_checks_runs_and_closes_its_balance_in_every_variant(model: Path, example_run):
    run = example_run(model)
    assert run.check_code == EXIT_OK, run.messages
    assert run.run_code == EXIT_OK, run.messages
    for variant in run.variants:
        s = run.summary(variant)
        assert s["status"] == "ok", (variant, s["solver"]["message"])
        tol = s["ledger"]["balance_tol"]
        glob = s["balance"]["global"]
        assert glob["ok"] is True and glob["relative"] <= tol, (variant, glob)
        for name, comp in s["balance"]["components"].items():
            assert comp["ok"] is True, (variant, name, comp)
        if s["cosim"] is None and s["ledger"]["method"] == "exact":
            # one ODE, no coupling error: held to the exact ledger's bound even where the model's
            # `cosim` block makes summary.json state the co-simulation's 0.5 % (crank_rocker's
            # single-ODE variants; measured 1.6e-8)
            assert glob["relative"] <= BALANCE_TOL_EXACT, (variant, glob)
        # the balance is not empty: the model moved energy (a run that did nothing would pass above)
        assert abs(glob["supplied_J"]) + abs(glob["stored_J"]) > 0, (variant, glob)


def test_cosim_example_runs_the_mechanism_in_exudyn(cosim_summaries):
    assert set(cosim_summaries) == {"default", "kinematic", "rigid", "shielded"}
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
    # energy the mechanism handles; measured 4.4e-4 of the drive work at 1 ms
    handled = abs(unit["supplied"]) + abs(unit["stored"]) + abs(unit["dissipated"])
    assert abs(unit["residual"]) <= tol * handled, unit
    # the energy the exchange created, against everything supplied: measured 5e-6
    assert abs(cosim["coupling_residual_J"]) <= tol * abs(rigid["balance"]["global"]["supplied_J"]), cosim
    # the bearing on joint 1 dissipates in the 1D ledger what the unit's joint 1 lost to friction
    # (they differ by the coupling error on that bond: measured 2e-5 relative)
    joint1 = cosim["bonds"]["mech.joint1"]
    assert joint1["E_model_J"] > 0
    assert joint1["E_unit_J"] == pytest.approx(joint1["E_model_J"], rel=tol)


def test_cosim_example_rigid_agrees_with_kinematic(cosim_summaries):
    kin, rigid = cosim_summaries["kinematic"], cosim_summaries["rigid"]
    # Same mechanism, two fidelities: the difference is the coupling error of linear extrapolation
    # at 1 ms plus generalized-α's on the shaft end's 0.1 kHz mode. Measured: supplied and every
    # category but `mechanisms` within 0.01 %; bound 1 %. The mechanism's own dissipation (the
    # shaft-end damper, 10 mJ) is the part of the drive that resolves this mode, measured +2.4 %;
    # bound 20 %.
    assert rigid["totals"]["supplied_J"] == pytest.approx(kin["totals"]["supplied_J"], rel=1e-2)
    for category in ("motor", "bearings", "gears"):
        assert rigid["by_category"][category]["dissipated_J"] == pytest.approx(
            kin["by_category"][category]["dissipated_J"], rel=1e-2), category
    assert rigid["by_category"]["mechanisms"]["dissipated_J"] == pytest.approx(
        kin["by_category"]["mechanisms"]["dissipated_J"], rel=0.2)


def test_cosim_example_shields_save_the_seal_friction(cosim_out: Path, cosim_summaries):
    """`shielded` swaps B1's contact seals (-2RSH) for shields (-2Z). In the SKF model the seal
    moment does not depend on load or speed, and shields have none, so the bearing loss must fall
    by M_seal(6206-2RSH) times the angle joint 1 turned, ∫|ω| dt."""
    t = pd.read_csv(cosim_out / "kinematic" / "timeseries.csv", usecols=["time", "mech.joint1.f"])
    time, speed = t["time"].to_numpy(), np.abs(t["mech.joint1.f"].to_numpy())
    angle = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(time)))  # trapezoid rule
    omega = angle / float(time[-1])
    m_seal = (skf_moment("6206-2RSH", omega, 0.0).M_seal - skf_moment("6206-2Z", omega, 0.0).M_seal)
    assert m_seal > 0
    saved = (cosim_summaries["kinematic"]["by_category"]["bearings"]["dissipated_J"]
             - cosim_summaries["shielded"]["by_category"]["bearings"]["dissipated_J"])
    # What else changes is second order: the lower friction changes the speed, hence the loads and
    # the rolling and sliding moments, a little (and the trapezoid rule on the 1 ms output grid is
    # ~1e-6 of the angle). Measured agreement 1.3e-4; bound 1 %.
    assert saved == pytest.approx(m_seal * angle, rel=1e-2)
