"""Energy reports (bgdsl.report) and the `run` / `draw` commands that write them.

Numbers are checked against closed forms: RC charging (models/examples/rc.bg), the free
mass-spring-damper (models/examples/msd.bg) and a lossless Se → TF → GY → TF → {C, I} chain
(tests/models/lossless_chain.bg). The exact ledger must close the balance to ≤ 1e-6 relative on
every reference model; the postprocessed one (Σ P·Δt on the output grid) must report its balance
error and see it shrink, roughly first order, as the output step shrinks. The files: energy.csv
has exactly the documented columns, summary.json the documented keys, report.md every category,
the PNGs are real images, `run --all-variants` writes the comparison, `draw` an SVG (or the .dot
with a message when no renderer exists). The CLI runs in-process (`bgdsl.cli.main`) to stay fast.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bgdsl.cli import EXIT_MODEL, EXIT_OK, EXIT_SIM, EXIT_USAGE, main
from bgdsl.compiler.pipeline import compile_model
from bgdsl.constants import BALANCE_TOL_EXACT, BALANCE_TOL_POSTPROCESS
from bgdsl.energy.ledger import build_ledger
from bgdsl.report import ENERGY_COLUMNS, SUMMARY_KEYS, write_variant_reports
from bgdsl.runner.simulate import run_variant

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "models" / "examples"
MODELS = Path(__file__).resolve().parent / "models"
LOSSLESS = MODELS / "lossless_chain.bg"

#: docs/outputs.md, energy.csv: exactly these columns, in this order.
DOCUMENTED_ENERGY_COLUMNS = ["element", "component", "category", "kind", "role", "supplied_J", "stored_J",
                             "dissipated_J", "transferred_J", "activity_J", "mean_power_W"]
FIGURES = ("energy_share.png", "power.png", "sankey.png")

# RC charging, rc.bg: V = 10 V, R = 100 Ω, C = 1 mF, τ = RC = 0.1 s, t_end = 1 s = 10 τ.
RC_V, RC_R, RC_C = 10.0, 100.0, 1e-3
# Free mass-spring-damper, msd.bg: m = 1 kg, k = 100 N/m, b = 2 N·s/m, x0 = 0.1 m, t_end = 5 s.
MSD_M, MSD_K, MSD_B, MSD_X0 = 1.0, 100.0, 2.0, 0.1


def cli(capsys, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def reports(path: Path, out: Path, variant: str | None = None, ledger: bool | None = None,
            overrides: dict | None = None):
    """Compile, run, build the ledger and write the reports, as `bgdsl run` does."""
    cm = compile_model(path, variant, ledger=ledger)
    run = run_variant(cm, out, overrides)
    ledger_ = build_ledger(cm, run.ode, run.table)
    summary = write_variant_reports(cm, run, ledger_, run.directory)
    return cm, run, ledger_, summary


@pytest.fixture(scope="module")
def rc(tmp_path_factory):
    return reports(EXAMPLES / "rc.bg", tmp_path_factory.mktemp("rc"))


@pytest.fixture(scope="module")
def drivetrain_all(tmp_path_factory):
    """`bgdsl run drivetrain.bg --all-variants` (in-process): (exit code, stdout, output root)."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("drivetrain") / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["run", str(EXAMPLES / "drivetrain.bg"), "--all-variants", "-o", str(out)])
    return code, stdout.getvalue() + stderr.getvalue(), out


def energy(directory: Path) -> pd.DataFrame:
    return pd.read_csv(directory / "energy.csv", keep_default_na=False).set_index("element")


# ====================================================================== closed forms


def test_energy_csv_has_exactly_the_documented_columns(rc):
    _cm, run, _ledger, _summary = rc
    df = pd.read_csv(run.directory / "energy.csv")
    assert list(df.columns) == DOCUMENTED_ENERGY_COLUMNS == list(ENERGY_COLUMNS)
    assert sorted(df["element"]) == ["Cp", "Rs", "U"]  # junctions carry no energy, so no row


def test_rc_charging_energies_match_the_closed_form(rc):
    _cm, run, ledger, _summary = rc
    t_end = ledger.t_end
    assert t_end >= 10 * RC_R * RC_C
    decay = math.exp(-t_end / (RC_R * RC_C))
    # i = (V/R) e^{−t/τ}: the source supplies ∫V i dt = C V² (1 − e^{−T/τ}); the capacitor stores
    # ½ C u² = ½ C V² (1 − e^{−T/τ})²; the resistor dissipates ∫R i² dt = ½ C V² (1 − e^{−2T/τ}).
    # At T = 10 τ: 0.1 J·(1 − 4.5e-5), 0.05 J·(1 − 9.1e-5), 0.05 J·(1 − 2.1e-9).
    supplied = RC_C * RC_V**2 * (1 - decay)
    stored = 0.5 * RC_C * RC_V**2 * (1 - decay) ** 2
    dissipated = 0.5 * RC_C * RC_V**2 * (1 - decay**2)
    df = energy(run.directory)
    # Radau at rtol 1e-10 integrates the energies with the model; 1e-8 relative covers that and
    # the 12 significant digits of the CSV.
    assert df.loc["U", "supplied_J"] == pytest.approx(supplied, rel=1e-8)
    assert df.loc["Cp", "stored_J"] == pytest.approx(stored, rel=1e-8)
    assert df.loc["Rs", "dissipated_J"] == pytest.approx(dissipated, rel=1e-8)
    assert df.loc["Rs", "dissipated_J"] == pytest.approx(0.05, rel=1e-8)  # ≈ ½ C V², to 2e-9
    assert df.loc["Rs", "mean_power_W"] == pytest.approx(dissipated / t_end, rel=1e-8)
    assert df.loc["Rs", "activity_J"] == pytest.approx(dissipated, rel=1e-8)  # P ≥ 0 throughout
    assert df.loc["U", "category"] == "sources" and df.loc["Rs", "category"] == "losses"


def test_free_msd_initial_energy_ends_in_the_damper(tmp_path):
    _cm, run, ledger, _summary = reports(EXAMPLES / "msd.bg", tmp_path)
    T = ledger.t_end
    # m x'' + b x' + k x = 0, x(0) = x0, x'(0) = 0: underdamped, σ = b/2m, ω_d = √(k/m − σ²);
    # x = x0 e^{−σt}(cos ω_d t + σ/ω_d sin ω_d t), v = −x0 (ω_n²/ω_d) e^{−σt} sin ω_d t.
    sigma = MSD_B / (2 * MSD_M)
    wn2 = MSD_K / MSD_M
    wd = math.sqrt(wn2 - sigma**2)
    x = MSD_X0 * math.exp(-sigma * T) * (math.cos(wd * T) + sigma / wd * math.sin(wd * T))
    v = -MSD_X0 * wn2 / wd * math.exp(-sigma * T) * math.sin(wd * T)
    e0 = 0.5 * MSD_K * MSD_X0**2  # 0.5 J
    left = 0.5 * MSD_M * v**2 + 0.5 * MSD_K * x**2  # ≈ 2e-5 J at t = 5 s
    assert e0 == pytest.approx(0.5)
    df = energy(run.directory)
    # LSODA at rtol 1e-9: 1e-7 relative of the 0.5 J.
    assert df.loc["D", "dissipated_J"] == pytest.approx(e0 - left, rel=1e-7)
    assert df["supplied_J"].sum() == 0.0
    assert df.loc[["M", "K"], "stored_J"].sum() == pytest.approx(left - e0, rel=1e-7)
    assert ledger.balance.relative <= 1e-6


def test_lossless_chain_dissipates_nothing_and_closes_the_balance(tmp_path):
    _cm, run, ledger, summary = reports(LOSSLESS, tmp_path)
    df = energy(run.directory)
    assert set(df["kind"]) == {"Se", "TF", "GY", "C", "I"}
    assert (df["dissipated_J"] == 0).all() and ledger.balance.dissipated_J == 0
    assert summary["totals"]["dissipated_J"] == 0
    assert ledger.balance.supplied_J > 0.1  # a real transfer: ≈ 0.38 J into the spring and the load
    assert ledger.balance.stored_J == pytest.approx(ledger.balance.supplied_J, rel=1e-9)
    assert ledger.balance.relative <= 1e-6
    # no losses: the share figure says so rather than drawing empty bars, and the report has it
    assert (run.directory / "energy_share.png").stat().st_size > 5_000


#: drivetrain's variants (its default is the baseline) are checked from the --all-variants run below
REFERENCE = [*sorted(p for p in EXAMPLES.glob("*.bg") if p.stem != "drivetrain"), LOSSLESS, MODELS / "lc.bg"]


@pytest.mark.parametrize("path", REFERENCE, ids=[p.stem for p in REFERENCE])
def test_exact_ledger_closes_on_every_reference_model(path: Path):
    cm = compile_model(path)
    run = run_variant(cm, None)
    assert run.ok, run.failure_text()
    ledger = build_ledger(cm, run.ode, run.table)
    assert ledger.method == "exact"
    assert ledger.balance.relative <= 1e-6, ledger.balance
    for c in ledger.components:
        assert c.balance.relative <= 1e-6, c


def test_exact_ledger_closes_on_every_drivetrain_variant(drivetrain_all):
    code, text, out = drivetrain_all
    assert code == EXIT_OK, text
    for variant in ("default", "baseline", "ideal_gear", "heavy_load"):
        s = json.loads((out / "drivetrain" / variant / "summary.json").read_text(encoding="utf-8"))
        assert s["ledger"]["method"] == "exact"
        assert s["balance"]["global"]["relative"] <= 1e-6
        assert s["balance"]["global"]["ok"] is True


# ====================================================================== postprocessed ledger


@pytest.mark.parametrize(("path", "step"), [(EXAMPLES / "rc.bg", 4e-3), (EXAMPLES / "msd.bg", 4e-3),
                                            (LOSSLESS, 4e-4)], ids=["rc", "msd", "lossless_chain"])
def test_postprocessed_balance_error_shrinks_with_the_output_step(path: Path, step: float):
    cm = compile_model(path, ledger=False)  # no energy states: the ledger sums P·Δt on the grid
    residuals = []
    for h in (step, step / 2, step / 4):
        run = run_variant(cm, None, {"output_step": h})
        ledger = build_ledger(cm, run.ode, run.table)
        assert ledger.method == "postprocess"
        residuals.append(abs(ledger.balance.residual_J))
    assert residuals[0] > residuals[1] > residuals[2] > 0, residuals
    # The left rectangle rule is first order: halving Δt at least ~halves the error (ratio ≥ 1.6;
    # rc happens to converge at second order, ratio ≈ 4, because its capacitor power is ≈ 0 at both
    # ends of the run, which cancels the first-order term).
    for coarse, fine in zip(residuals, residuals[1:]):
        assert coarse / fine >= 1.6, residuals


def test_postprocess_ledger_from_the_simulate_block_is_reported(tmp_path):
    model = tmp_path / "rc_post.bg"
    model.write_text((EXAMPLES / "rc.bg").read_text(encoding="utf-8") + "\nsimulate { ledger = postprocess }\n",
                     encoding="utf-8")
    _cm, run, ledger, summary = reports(model, tmp_path / "out")
    assert ledger.method == summary["ledger"]["method"] == "postprocess"
    assert summary["ledger"]["balance_tol"] == BALANCE_TOL_POSTPROCESS
    g = summary["balance"]["global"]
    assert g["residual_J"] != 0 and 0 < g["relative"] < BALANCE_TOL_POSTPROCESS and g["ok"]
    text = (run.directory / "report.md").read_text(encoding="utf-8")
    assert "postprocess" in text and "relative residual" in text


def test_balance_tolerance_comes_from_the_model_and_a_miss_is_flagged(tmp_path):
    model = tmp_path / "rc_tol.bg"
    model.write_text((EXAMPLES / "rc.bg").read_text(encoding="utf-8") + "\nsimulate { balance_tol = 1e-20 }\n",
                     encoding="utf-8")
    _cm, run, _ledger, summary = reports(model, tmp_path / "out")
    assert summary["ledger"]["balance_tol"] == 1e-20
    assert summary["balance"]["global"]["ok"] is False  # ~2e-14 > 1e-20
    text = (run.directory / "report.md").read_text(encoding="utf-8")
    assert "⚠ **The energy balance does not close**" in text


# ====================================================================== files


def test_summary_json_has_the_documented_keys(rc):
    cm, run, _ledger, _summary = rc
    s = json.loads((run.directory / "summary.json").read_text(encoding="utf-8"))
    assert tuple(s) == SUMMARY_KEYS
    assert s["bgdsl_version"] == __import__("bgdsl").__version__
    text = (EXAMPLES / "rc.bg").read_text(encoding="utf-8")
    assert s["model"]["files"][0]["sha256"] == hashlib.sha256(cm.program.root.source.text.encode()).hexdigest()
    assert cm.program.root.source.text.replace("\r\n", "\n") == text.replace("\r\n", "\n")
    assert set(s["solver"]) >= {"method", "rtol", "atol", "nfev", "n_steps", "wall_time_s", "status", "failure"}
    assert s["solver"]["method"] == "Radau" and s["solver"]["rtol"] == 1e-10 and s["solver"]["failure"] is None
    assert s["ledger"] == {"method": "exact", "kind": "exact", "balance_tol": BALANCE_TOL_EXACT}
    assert set(s["totals"]) == {"supplied_J", "stored_J", "dissipated_J", "activity_J", "duration_s",
                                "mean_input_power_W"}
    assert s["totals"]["mean_input_power_W"] == pytest.approx(s["totals"]["supplied_J"] / 1.0)
    assert set(s["balance"]["global"]) == {"supplied_J", "stored_J", "dissipated_J", "residual_J", "relative",
                                           "relative_to_supplied", "judged_relative", "tolerance", "ok"}
    assert (s["t_start"], s["t_end"]) == (0.0, 1.0)
    assert s["variant"]["name"] == "default" and s["variant"]["definition"] == []
    assert s["files"]["energy"] == "energy.csv" and s["files"]["graph"] == "graph.svg"


def test_summary_records_the_variant_definition_and_fidelities(drivetrain_all):
    _code, _text, out = drivetrain_all
    s = json.loads((out / "drivetrain" / "ideal_gear" / "summary.json").read_text(encoding="utf-8"))
    assert s["variant"]["extends"] == ["baseline"]
    assert [d["text"] for d in s["variant"]["definition"]] == ["use gear = lossy", "use Gear = ideal"]
    gear = s["fidelity"]["gear"]
    assert {k: gear[k] for k in ("type", "category", "fidelity", "owner")} == {
        "type": "Gear", "category": "gears", "fidelity": "ideal", "owner": None}
    assert gear["builtin"] is None and gear["params"]["eta"] == 0.98  # an inline fragment; its parameters
    base = json.loads((out / "drivetrain" / "baseline" / "summary.json").read_text(encoding="utf-8"))
    assert base["fidelity"]["gear"]["fidelity"] == "lossy"
    assert base["model"]["sha256"] == s["model"]["sha256"]


def test_report_md_mentions_every_category_and_links_the_figures(drivetrain_all):
    _code, _text, out = drivetrain_all
    directory = out / "drivetrain" / "baseline"
    text = (directory / "report.md").read_text(encoding="utf-8")
    cats = set(energy(directory)["category"])
    assert cats >= {"gears", "losses", "storage", "sources"}
    for cat in cats:
        assert f"`{cat}`" in text, cat
    for name in (*FIGURES, "graph.svg", "energy.csv", "summary.json", "timeseries.csv"):
        assert f"({name})" in text, name
    for section in ("Mean input power", "by category", "Top components", "Activity index", "Energy balance",
                    "`Gear` (1 instance"):
        assert section in text, section
    assert "⚠" not in text


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", data[16:24])


def test_figures_are_real_images(drivetrain_all):
    _code, _text, out = drivetrain_all
    for name in FIGURES:
        path = out / "drivetrain" / "baseline" / name
        assert path.stat().st_size > 15_000, name  # text, bars, bands: far more than a blank canvas
        w, h = _png_size(path)
        assert w >= 800 and h >= 200, (name, w, h)


def test_power_figure_series_are_the_element_power_columns(rc):
    from bgdsl.report.figures import power_series

    _cm, run, ledger, _summary = rc
    _t, per_cat, supplied, stored = power_series(ledger, run.table)
    np.testing.assert_array_equal(per_cat["losses"], run.table["Rs.P"].to_numpy())
    np.testing.assert_array_equal(supplied, -run.table["U.P"].to_numpy())
    np.testing.assert_array_equal(stored, run.table["Cp.P"].to_numpy())


# ====================================================================== command line


def test_run_all_variants_writes_the_comparison(drivetrain_all):
    code, text, out = drivetrain_all
    assert code == EXIT_OK, text
    df = pd.read_csv(out / "drivetrain" / "comparison.csv")
    # --all-variants runs the model as written first; the deltas stay against `baseline`
    assert list(df["variant"]) == ["default", "baseline", "ideal_gear", "heavy_load"]
    assert list(df["baseline"]) == [False, True, False, False]
    base, ideal = df.iloc[1], df.iloc[2]
    for col in ("delta.supplied_J", "delta.dissipated_J", "delta.gears.dissipated_J"):
        assert base[col] == 0
    assert base["gears.dissipated_J"] > 0 and ideal["gears.dissipated_J"] == 0  # the ideal gear is lossless
    assert ideal["delta.gears.dissipated_J"] == pytest.approx(-base["gears.dissipated_J"])
    assert ideal["delta.dissipated_J"] == pytest.approx(ideal["dissipated_J"] - base["dissipated_J"])
    assert base["gears.share"] + base["losses.share"] == pytest.approx(1.0)
    md = (out / "drivetrain" / "comparison.md").read_text(encoding="utf-8")
    for v in ("baseline", "ideal_gear", "heavy_load", "`gears`", "`losses`"):
        assert v in md
    assert "comparison of 4 variants" in text


def test_run_writes_parquet_with_format_parquet(tmp_path, capsys):
    code, _out, err = cli(capsys, "run", EXAMPLES / "rc.bg", "-o", tmp_path, "--format", "parquet")
    assert code == EXIT_OK, err
    d = tmp_path / "rc" / "default"
    assert not (d / "timeseries.csv").exists()
    ts = pd.read_parquet(d / "timeseries.parquet")
    cols = pd.read_csv(d / "columns.csv")
    assert list(ts.columns) == list(cols["column"]) and len(ts) == 1001
    import pyarrow.parquet as pq

    units = json.loads(pq.read_schema(d / "timeseries.parquet").metadata[b"bgdsl.units"])
    assert units["time"] == "s" and units["Rs.P"] == "W"
    assert "timeseries.parquet" in (d / "report.md").read_text(encoding="utf-8")


def test_run_format_is_the_timeseries_format_and_messages_the_diagnostics(tmp_path, capsys):
    bad = tmp_path / "bad.bg"
    bad.write_text("model bad\nparam mass = 2 kgg\nM : I(mas)\n", encoding="utf-8")
    code, _out, err = cli(capsys, "run", bad, "-o", tmp_path, "--messages", "concise")
    assert code == EXIT_MODEL
    assert err.count("\n") == 2 and "EU001" in err and "-->" not in err
    with pytest.raises(SystemExit) as exc:
        main(["run", str(bad), "--format", "concise"])  # diagnostics formats are not time-series formats
    assert exc.value.code == EXIT_USAGE
    capsys.readouterr()
    assert main(["check", "--format", "concise", str(bad)]) == EXIT_MODEL  # check keeps --format


def test_a_failing_variant_does_not_stop_the_others(tmp_path, capsys):
    model = tmp_path / "blowup_variants.bg"
    model.write_text((MODELS / "blowup.bg").read_text(encoding="utf-8") + "\nvariant slow\n  set k = 0.1 N/m^3\nend\n"
                     "\nvariant fast\n  set k = 1 N/m^3\nend\n", encoding="utf-8")
    code, out, err = cli(capsys, "run", model, "--variant", "fast", "--variant", "slow", "-o", tmp_path / "out")
    assert code == EXIT_SIM, err
    root = tmp_path / "out" / "blowup"
    assert "blowup/fast failed" in err and "blowup/slow:" in out
    slow = json.loads((root / "slow" / "summary.json").read_text(encoding="utf-8"))
    fast = json.loads((root / "fast" / "summary.json").read_text(encoding="utf-8"))
    assert slow["status"] == "ok" and fast["status"] == "failed" and fast["solver"]["failure"]["t_reached"] < 0.5
    assert "The simulation failed" in (root / "fast" / "report.md").read_text(encoding="utf-8")
    df = pd.read_csv(root / "comparison.csv")
    assert list(df["variant"]) == ["fast", "slow"] and list(df["status"]) == ["failed", "ok"]


def test_draw_writes_an_svg_with_strokes_and_a_legend(tmp_path, capsys):
    target = tmp_path / "graph.svg"
    code, out, err = cli(capsys, "draw", EXAMPLES / "drivetrain.bg", "--variant", "ideal_gear", "-o", target)
    assert code == EXIT_OK, err
    svg = target.read_text(encoding="utf-8")
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    for text in ("Se:drive", "TF:g", "port:a", "gear : Gear", "fidelity ideal", "legend", "causal stroke"):
        assert text in svg, text
    assert f"wrote {target}" in out


def test_draw_dot_source_marks_power_and_causality():
    from bgdsl.report.draw import dot_source

    cm = compile_model(EXAMPLES / "rc.bg")
    dot = dot_source(cm.graph, cm.causal.recv)
    lines = {ln.split("[")[0].strip(): ln for ln in dot.splitlines() if "->" in ln and "lg_" not in ln}
    for b in cm.graph.bonds:
        line = lines[f'"{b.src}" -> "{b.dst}"']
        r = cm.causal.recv[b.index]
        assert ("arrowhead=teelvee" in line) == (r == b.dst) and ("arrowtail=tee" in line) == (r == b.src)
    # The source and the capacitor (integral causality) impose their efforts on the loop junction:
    # strokes at `i` (the head of U → i, the tail of i → Cp); the resistor receives the remaining
    # effort U − u_C and sets the loop current: stroke at Rs, the head of i → Rs.
    assert "arrowhead=teelvee" in lines['"U" -> "i"'] and "arrowtail=tee" in lines['"i" -> "Cp"']
    assert "arrowhead=teelvee" in lines['"i" -> "Rs"']
    assert '"U" [label="Se:U"' in dot and '"i" [label="1:i"' in dot


def test_draw_without_a_renderer_writes_the_dot_and_says_so(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BGDSL_DOT", "none")
    code, _out, err = cli(capsys, "draw", EXAMPLES / "msd.bg", "-o", tmp_path / "msd.svg")
    assert code == EXIT_OK
    assert not (tmp_path / "msd.svg").exists()
    assert (tmp_path / "msd.dot").read_text(encoding="utf-8").startswith("digraph")
    assert "no Graphviz renderer found" in err and "msd.dot" in err


def test_run_writes_the_graph_into_the_variant_directory(rc):
    _cm, run, _ledger, _summary = rc
    assert (run.directory / "graph.svg").read_text(encoding="utf-8").count("<svg") == 1
    assert (run.directory / "graph.dot").exists()
    assert "(graph.svg)" in (run.directory / "report.md").read_text(encoding="utf-8")
