"""Control and signal blocks, sensors and shaft helpers (bgdsl/library/control.py, shaft.py), the
machine library's component types (bgdsl/stdlib/machine.bg) and `bgdsl components`.

Models: tests/models/machinery/control_bench.bg (three loops: an unloaded PI speed loop, a loaded
and torque-limited one behind a power meter, two inertias on a compliant shaft; plus low-pass,
gain and sum blocks) and pi_drivetrain.bg (the library's MeanSpeedController, Motor and Gear on a
loaded inertia).
"""

from __future__ import annotations

import functools
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bgdsl.compiler.check import check_file
from bgdsl.compiler.pipeline import check_variants, compile_model
from bgdsl.energy.ledger import build_ledger
from bgdsl.runner.simulate import run_variant

REPO = Path(__file__).resolve().parents[1]
MODELS = Path(__file__).parent / "models"
BENCH = MODELS / "machinery" / "control_bench.bg"
BGDSL = Path(sys.executable).with_name("bgdsl")
J0 = 0.5


@functools.cache
def run(path: Path):
    cm = compile_model(path)
    r = run_variant(cm, None)
    assert r.ok, r.failure_text()
    return cm, r, build_ledger(cm, r.ode, r.table)


def col(table, name):
    return table[name].to_numpy()


# ---------------------------------------------------------------- PI speed control


def test_pi_gains_placed_from_inertia_and_bandwidth():
    """control.pi(J, bandwidth = 1 Hz, ζ = 1) on J·ω' = torque: kp = 2ζ·ω_n·J, ki = ω_n²·J with
    ω_n = 2π·1 rad/s, so the step response from rest to r = 100 rad/s is the critically damped
    ω(t) = r − r·(1 − ω_n·t)·e^(−ω_n·t). Tolerance 1e-7·r: rtol 1e-10 on a 5 s run."""
    _cm, r, _ledger = run(BENCH)
    t = col(r.table, "time")
    wn, ref = 2 * math.pi, 100.0
    np.testing.assert_allclose(col(r.table, "w1.f"), ref - ref * (1 - wn * t) * np.exp(-wn * t), atol=1e-7 * ref)
    np.testing.assert_allclose(col(r.table, "c1.torque")[0], 2 * wn * J0 * ref, rtol=1e-12)  # kp·e(0)


def test_pi_tracks_under_load_with_saturation():
    """Loop 2: a constant 5 N·m load and viscous drag, torque limited to 30 N·m. The output never
    exceeds the limit, the integrator (back-calculation anti-windup) recovers, and the speed error
    goes to 0: |e| < 1e-4 rad/s after 5 s (the closed loop settles as e^(−2π·t)), while the
    controller's steady torque equals the load, 5 + 0.05·100 = 10 N·m."""
    _cm, r, _ledger = run(BENCH)
    torque = col(r.table, "c2.torque")
    assert torque.max() <= 30.0 + 1e-12 and torque[0] == 30.0
    assert abs(col(r.table, "c2.error")[-1]) < 1e-4
    assert torque[-1] == pytest.approx(10.0, abs=1e-4)
    assert col(r.table, "w2.f").max() < 100.0 * 1.05  # no windup overshoot


def test_pi_speed_loop_on_a_drivetrain():
    """pi_drivetrain.bg: the library's MeanSpeedController (1 Hz, torque limit 60 N·m) drives the
    IE3 Motor through a 99 % Gear onto a 2 kg·m² inertia with 40 N·m load. The steady-state speed
    error vanishes (|e| < 1e-6 rad/s after 8 s: integral action, settling e^(−2π·t) once out of
    saturation), the model has no algebraic loop, and the ledger balances (1e-6: exact ledger)."""
    cm, r, ledger = run(MODELS / "machinery" / "pi_drivetrain.bg")
    assert not [w for w in cm.warnings if w.code == "WC001"]
    err = col(r.table, "ctrl.error")
    assert abs(err[-1]) < 1e-6
    assert col(r.table, "w.f")[-1] == pytest.approx(600 * math.pi / 30, abs=1e-6)
    assert ledger.balance.relative < 1e-6
    shaft_out = -next(e for e in ledger.elements if e.element == "gear.b").transferred_J
    gear_in = next(e for e in ledger.elements if e.element == "gear.a").transferred_J
    assert shaft_out == pytest.approx(0.99 * gear_in, rel=1e-5)  # the stage is driven a → b throughout


# ---------------------------------------------------------------- signal blocks and sensors


def test_lowpass_gain_and_sum():
    """Low-pass step response y = 1 − e^(−2π·fc·t) (1e-8, rtol 1e-10); gain y = 3·ramp and sum
    y = a − 2·b exactly."""
    _cm, r, _ledger = run(BENCH)
    t = col(r.table, "time")
    np.testing.assert_allclose(col(r.table, "lp.y"), 1 - np.exp(-2 * math.pi * 2.0 * t), atol=1e-8)
    np.testing.assert_allclose(col(r.table, "gn.y"), 3 * t, rtol=1e-15)
    np.testing.assert_allclose(col(r.table, "ad.y"), t - 2.0, rtol=1e-15)


def test_power_meter_takes_no_power():
    """sensor.power in series: its P output is e·f of the connection, equal to the power it passes
    on (pm.a.P = −pm.b.P exactly), and the ledger books nothing inside it."""
    _cm, r, ledger = run(BENCH)
    np.testing.assert_array_equal(col(r.table, "pm.P"), col(r.table, "pm.a.P"))
    np.testing.assert_array_equal(col(r.table, "pm.a.P"), -col(r.table, "pm.b.P"))
    comp = next(c for c in ledger.components if c.name == "pm")
    assert comp.dissipated_J == 0.0 and comp.stored_J == 0.0 and abs(comp.supplied_J) < 1e-9


def test_sensors_do_not_change_the_dynamics(tmp_path):
    """Removing the power meter (bonding the drive straight to the shaft) gives the same state
    trajectory to round-off: the meter is a two-bond 1-junction, no element."""
    text = BENCH.read_text().replace("m2.shaft -> pm.a\npm.b -> w2", "m2.shaft -> w2").replace("pm : Meter\n", "")
    bare = tmp_path / "bare.bg"
    bare.write_text(text)
    _cm, with_meter, _ = run(BENCH)
    without = run_variant(compile_model(bare), None)
    np.testing.assert_allclose(col(without.table, "w2.f"), col(with_meter.table, "w2.f"), rtol=1e-12, atol=1e-12)


def test_compliant_shaft_and_damper():
    """shaft.compliant: torque = k·twist + d·(ω_a − ω_b) (1e-9), twist = ∫(ω_a − ω_b); the spring's
    energy ½k·twist² is what the ledger stores in it; shaft.damper: T = d·ω_b against the frame."""
    _cm, r, ledger = run(BENCH)
    t = r.table
    wa, wb, twist = col(t, "wa.f"), col(t, "wb.f"), col(t, "tw.twist")
    np.testing.assert_allclose(col(t, "tw.T"), 500 * twist + 0.5 * (wa - wb), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(col(t, "dmp.T"), 0.3 * wb, rtol=1e-12, atol=1e-15)
    stored = next(e for e in ledger.elements if e.element == "tw.K").stored_J
    assert stored == pytest.approx(0.5 * 500 * twist[-1] ** 2, rel=1e-9, abs=1e-12)
    comp = next(c for c in ledger.components if c.name == "tw")
    assert comp.dissipated_J > 0 and comp.balance.relative < 1e-8


def test_every_loss_element_books_its_own_time_series():
    """For every dissipating element of the bench (inside components and out), the ledger's
    dissipated energy equals ∫ e·f dt of its own columns (trapezoid on the 1 ms grid: 1e-4 relative
    for these smooth signals)."""
    _cm, r, ledger = run(BENCH)
    time = col(r.table, "time")
    for row in ledger.elements:
        if row.role != "dissipate" or row.dissipated_J < 1e-6:
            continue
        p = col(r.table, f"{row.element}.e") * col(r.table, f"{row.element}.f")
        assert row.dissipated_J == pytest.approx(np.trapezoid(p, time), rel=1e-4), row.element


# ---------------------------------------------------------------- the machine library and the CLI


def test_machine_library_checks_through_a_model_that_imports_it():
    """The standard library machine.bg is checked by tests/models/machine_drive.bg (every type of the drive
    train: controller, motor, power meter, gear, angle sensor, two cam units): no errors in the
    front end nor in causality/equations."""
    program, diags = check_file(MODELS / "machine_drive.bg")
    assert program is not None and not [d for d in diags if d.is_error], [d.message for d in diags]
    assert not [d for d in check_variants(program) if d.is_error]
    for name in ("Gear", "SpurGear", "Motor", "CamFollower", "MeanSpeedController", "LowPass", "Gain",
                 "TorsionalShaft", "TorsionalDamper", "PowerMeter", "AngleSensor"):
        assert name in program.components
    categories = {program.components[n].category for n in ("Gear", "Motor", "CamFollower", "LowPass",
                                                           "TorsionalShaft")}
    assert categories == {"gears", "motor", "cam_follower", "control", "shafts"}


def test_machine_drive_runs_and_balances():
    """A short run (0.2 s = 2 loom cycles) of the drive train: the ledger balances (1e-6) and every
    loss resistor's booking equals ∫ e·f dt of its own columns (1e-3: cam load pulses on a 1 ms grid)."""
    cm = compile_model(MODELS / "machine_drive.bg")
    r = run_variant(cm, None, {"t_end": 0.2})
    assert r.ok
    ledger = build_ledger(cm, r.ode, r.table)
    assert ledger.balance.relative < 1e-6
    time = col(r.table, "time")
    for name in ("motor.loss", "motor.elec", "gear.loss", "cam_L.loss", "cam_R.loss"):
        row = next(e for e in ledger.elements if e.element == name)
        p = col(r.table, f"{name}.e") * col(r.table, f"{name}.f")
        assert row.dissipated_J == pytest.approx(np.trapezoid(p, time), rel=1e-3), name


def _cli(capsys, *args: str) -> tuple[int, str, str]:
    """`bgdsl ARGS` in this process (the entry point's main): exit code, stdout, stderr."""
    from bgdsl.cli import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_components_cli_lists_types_and_builtins(capsys):
    """`bgdsl components` lists the standard library's types (with fidelities, ports, signals,
    parameters) and the registry; `bgdsl components Motor` and `… gear.mesh` show one; an unknown
    name is a usage error (exit 2); `--lib` reads another file."""
    code, out, err = _cli(capsys, "components")
    assert code == 0, err
    for text in ("CamFollower", "[category: cam_follower]", "follower  translational", "map (default)",
                 "gear.efficiency", "motor.map", "cam.loss", "control.pi", "shaft.compliant", "RapierDrive"):
        assert text in out, text
    code, out, _ = _cli(capsys, "components", "Motor", "--lib", "machine")
    assert code == 0 and out.startswith("Motor — ")
    # one row per declaration: name, direction/unit, default, then the meaning from its doc string
    assert re.search(r"\n    command +input +N\*m +0 N\*m +torque demand T1", out)
    assert re.search(r"\n    P_rated +W +4 kW +rated shaft power", out)
    code, out, _ = _cli(capsys, "components", "gear.mesh")
    assert code == 0 and "\n    z1 " in out and "\n    m_n " in out
    code, _, err = _cli(capsys, "components", "Nope")
    assert code == 2 and "Nope" in err
    code, out, _ = _cli(capsys, "components", "--lib", str(MODELS / "machinery" / "gear_stages.bg"), "Stage")
    assert code == 0 and "efficiency_speed" in out


def test_components_cli_entry_point():
    """The installed `bgdsl` script runs the command (the standard library, from the repository root)."""
    r = subprocess.run([str(BGDSL), "components", "Gear"], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("Gear — ") and "efficiency (default)  gear.efficiency" in r.stdout
