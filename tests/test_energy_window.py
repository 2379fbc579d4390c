"""Energy windows from stored results (bgdsl.energy.window, `bgdsl energy`), against the analytic
mass-spring-damper: the energy dissipated over [t1, t2] equals the drop of stored energy plus the
work of the force over the window, both known in closed form."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from bgdsl.cli import EXIT_OK, EXIT_USAGE, main
from bgdsl.compiler.pipeline import compile_model
from bgdsl.energy.ledger import build_ledger
from bgdsl.energy.window import WindowError, energy_window, load_run, parse_window
from bgdsl.report import write_variant_reports
from bgdsl.runner.simulate import run_variant

M, K, B, F, X0 = 1.0, 100.0, 2.0, 1.0, 0.1  # kg, N/m, N·s/m, N, m

MSD = f"""model fmsd "Mass-spring-damper under a constant force, released from x0"
param m = {M} kg
param k = {K} N/m
param b = {B} N*s/m
Fs : Se({F} N)
Mass : I(m)
Spring : C(1/k, q0 = {X0} m)
Damper : R(b)
v : 1
Fs -> v
v -> Mass
v -> Spring
v -> Damper
simulate {{ t_end = 3 s, output_step = 1 ms, method = "LSODA", rtol = 1e-11, atol = 1e-13{{ledger}} }}
"""


def analytic(t: float) -> tuple[float, float]:
    """x(t), v(t) of m·x'' + b·x' + k·x = F, x(0) = x0, v(0) = 0 (underdamped)."""
    w0 = math.sqrt(K / M)
    zeta = B / (2 * math.sqrt(K * M))
    wd = w0 * math.sqrt(1 - zeta**2)
    xe = F / K
    a = X0 - xe
    decay = math.exp(-zeta * w0 * t)
    x = xe + a * decay * (math.cos(wd * t) + zeta * w0 / wd * math.sin(wd * t))
    v = -a * decay * (w0**2 / wd) * math.sin(wd * t)
    return x, v


def stored(t: float) -> float:
    x, v = analytic(t)
    return 0.5 * M * v * v + 0.5 * K * x * x


def run_dir(tmp_path: Path, ledger: str = "") -> Path:
    path = tmp_path / "fmsd.bg"
    path.write_text(MSD.replace("{ledger}", ledger), encoding="utf-8")
    cm = compile_model(path)
    run = run_variant(cm, tmp_path / "out")
    write_variant_reports(cm, run, build_ledger(cm, run.ode, run.table, run.cosim_energy), run.directory,
                          draw_graph=False)
    return run.directory


@pytest.fixture(scope="module")
def exact_run(tmp_path_factory) -> Path:
    return run_dir(tmp_path_factory.mktemp("exact"))


def test_window_matches_the_analytic_energies(exact_run):
    t1, t2 = 0.4, 0.6
    w = energy_window(exact_run, t1, t2)
    rows = {e.element: e for e in w.ledger.elements}
    work = F * (analytic(t2)[0] - analytic(t1)[0])  # a constant force: F·Δx
    drop = stored(t1) - stored(t2)
    # rtol 1e-11 in the solver and 12 significant digits in the CSV: 1e-8 relative is far above
    # both and far below any real error of the window (a wrong grid point is ~1e-2)
    assert rows["Fs"].supplied_J == pytest.approx(work, rel=1e-8)
    assert rows["Damper"].dissipated_J == pytest.approx(work + drop, rel=1e-8)
    assert rows["Spring"].stored_J + rows["Mass"].stored_J == pytest.approx(-drop, rel=1e-8)
    assert w.ledger.t_start == pytest.approx(t1, abs=1e-12) and w.ledger.t_end == pytest.approx(t2, abs=1e-12)
    assert abs(w.ledger.balance.residual_J) < 1e-9 * abs(work + drop)
    assert w.notes == ()


def test_whole_run_window_is_the_ledger(exact_run):
    energy = pd.read_csv(exact_run / "energy.csv", keep_default_na=False).set_index("element")
    w = energy_window(exact_run, 0.0, 3.0)
    for e in w.ledger.elements:  # the same numbers: the ledger's totals are the columns' last rows
        for col in ("supplied_J", "stored_J", "dissipated_J", "activity_J"):
            assert getattr(e, col) == pytest.approx(energy.loc[e.element, col], rel=1e-9, abs=1e-12)


def test_postprocess_window_is_the_rectangle_rule(tmp_path):
    d = run_dir(tmp_path, ', ledger = "postprocess"')
    ts = pd.read_csv(d / "timeseries.csv")
    i1, i2 = 400, 600  # 0.4 s and 0.6 s on the 1 ms grid
    dt = ts.time.diff().shift(-1)
    expected = float((ts["Damper.P"] * dt).iloc[i1:i2].sum())  # Σ P(t_j)·Δt_j, j = i1 … i2−1
    w = energy_window(d, 0.4, 0.6)
    damper = next(e for e in w.ledger.elements if e.element == "Damper")
    assert damper.dissipated_J == pytest.approx(expected, rel=1e-9)  # the CSV's 12 digits
    assert w.ledger.method == "postprocess"


def test_window_errors(exact_run, tmp_path):
    with pytest.raises(WindowError) as exc:
        energy_window(exact_run, 2.0, 4.0)
    assert exc.value.code == "EX050"
    with pytest.raises(WindowError) as exc:
        energy_window(exact_run, 0.6, 0.4)
    assert exc.value.code == "EX051"
    with pytest.raises(WindowError) as exc:
        energy_window(exact_run, 0.4, 0.4002)  # both ends on the same 1 ms grid point
    assert exc.value.code == "EX051"
    with pytest.raises(WindowError) as exc:
        load_run(tmp_path)
    assert exc.value.code == "EX053"
    for bad in ("0.4-0.6 s", "0.4..0.6 kg", "a..b", "1..2 furlongs"):
        with pytest.raises(WindowError) as exc:
            parse_window(bad)
        assert exc.value.code == "EX052"
    assert parse_window("400..600 ms") == pytest.approx((0.4, 0.6))
    assert parse_window("0.4 s..0.6 s") == pytest.approx((0.4, 0.6))
    w = energy_window(exact_run, 0.4004, 0.6)
    assert [c for c, _m in w.notes] == ["WX050"] and w.ledger.t_start == pytest.approx(0.4)


def test_cli_energy(exact_run, capsys):
    assert main(["energy", str(exact_run), "--window", "0.4..0.6", "s"]) == EXIT_OK
    out = capsys.readouterr().out
    assert "## By category" in out and "`Damper`" in out
    assert main(["energy", str(exact_run), "--window", "400..600 ms", "--format", "csv", "--by", "category"]) == EXIT_OK
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("category,supplied_J,stored_J,dissipated_J")
    assert main(["energy", str(exact_run), "--format", "json"]) == EXIT_OK
    doc = json.loads(capsys.readouterr().out)
    assert doc["t_end"] == pytest.approx(3.0) and doc["throughput"]["sources"]["Fs"]["absorbed_J"] >= 0
    assert main(["energy", str(exact_run), "--window", "2..4 s"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "error[EX050]" in err and "help:" in err and "Traceback" not in err


def test_window_of_a_cosimulated_run_names_what_it_leaves_out(tmp_path):
    pytest.importorskip("exudyn")
    model = Path(__file__).parent / "models" / "mechanism" / "cosim_rigid.bg"
    cm = compile_model(model, "rigid")
    run = run_variant(cm, tmp_path)
    ledger = build_ledger(cm, run.ode, run.table, run.cosim_energy)
    doc = write_variant_reports(cm, run, ledger, run.directory, draw_graph=False)
    assert doc["ledger"]["kind"] == "cosim"  # judged at the co-simulation's tolerance: it ran one
    t0, t1 = doc["t_start"], doc["t_end"]
    w = energy_window(run.directory, t0, t1)
    assert [c for c, _m in w.notes] == ["WX051"]
    units = [e for e in ledger.elements if e.kind == "unit"]
    assert units and all(e.element in w.notes[0][1] for e in units)
    # everything else is the run's ledger: the whole-run window differs by the units' rows only
    rest = [e for e in ledger.elements if e.kind != "unit"]
    assert w.ledger.balance.dissipated_J == pytest.approx(sum(e.dissipated_J for e in rest), rel=1e-9)
