"""Gear stages (bgdsl/library/gear.py): constant efficiency in both power directions, the ISO/TR
14179-2 style mesh loss against a hand-calculated example, loop-free formulations, and the
ledger of every loss resistor against its own time series.

Models: tests/models/machinery/gear_{fwd,rev,iso}.bg with the component `Stage` of
gear_stages.bg (η = 0.97, ratio 2, p_eps = 0.01 W). Every run starts from rest with a pulsating
drive torque, so the transmitted power sweeps a range, and the solver tolerances are 1e-10.
"""

from __future__ import annotations

import functools
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from bgdsl.compiler.pipeline import compile_model
from bgdsl.energy.ledger import build_ledger
from bgdsl.library.gear import efficiency_loss, mesh_geometry, mesh_loss, mesh_mu
from bgdsl.runner.simulate import run_variant

MODELS = Path(__file__).parent / "models" / "machinery"
ETA = 0.97  # eta_test of gear_stages.bg


@functools.cache
def run(model: str, *uses: tuple[str, str]):
    cm = compile_model(MODELS / model, None, list(uses))
    result = run_variant(cm, None)
    assert result.ok, result.failure_text()
    return cm, result, build_ledger(cm, result.ode, result.table)


def energy(ledger, element: str, what: str) -> float:
    row = next(r for r in ledger.elements if r.element == element)
    return getattr(row, f"{what}_J")


def integral(table, element: str) -> float:
    """∫ e·f dt of a one-port from its own columns (trapezoid on the 1 ms output grid)."""
    p = table[f"{element}.e"].to_numpy() * table[f"{element}.f"].to_numpy()
    return float(np.trapezoid(p, table["time"].to_numpy()))


# ---------------------------------------------------------------- gear.efficiency


@pytest.mark.parametrize("fidelity", ["efficiency", "efficiency_speed"])
def test_efficiency_power_a_to_b(fidelity):
    """Power flows a → b: energy out at b = η · energy in at a, loss = (1 − η)·input.
    Tolerance 1e-6 relative: the ODE is integrated at rtol 1e-10; the tanh(P/p_eps) regularisation
    only acts while |P| < 3·p_eps = 0.03 W, in the first microseconds after the start from rest."""
    cm, _r, ledger = run("gear_fwd.bg", ("gb", fidelity))
    e_in = energy(ledger, "gb.a", "transferred")
    e_out = -energy(ledger, "gb.b", "transferred")
    assert e_in > 1000.0  # a real transfer (2.1 kJ), not a trivial one
    assert e_out == pytest.approx(ETA * e_in, rel=1e-6)
    assert energy(ledger, "gb.loss", "dissipated") == pytest.approx((1 - ETA) * e_in, rel=1e-6)
    # the default `a_side = "torque"` is loop-free here (shaft a is driven by a torque source);
    # the other reading closes a scalar loop solved by Newton, announced by WC001
    assert ("WC001" in {w.code for w in cm.warnings}) == (fidelity == "efficiency_speed")


@pytest.mark.parametrize("fidelity", ["efficiency", "efficiency_speed"])
def test_efficiency_power_b_to_a(fidelity):
    """Power flows b → a (the stage is back-driven): energy out at a = η · energy in at b.
    Same tolerance and reason as above."""
    cm, _r, ledger = run("gear_rev.bg", ("gb", fidelity))
    e_in = energy(ledger, "gb.b", "transferred")
    e_out = -energy(ledger, "gb.a", "transferred")
    assert e_in > 1000.0
    assert e_out == pytest.approx(ETA * e_in, rel=1e-6)
    assert energy(ledger, "gb.loss", "dissipated") == pytest.approx((1 - ETA) * e_in, rel=1e-6)
    # shaft a is driven by an inertia here: a_side = "speed" is the loop-free reading
    assert ("WC001" in {w.code for w in cm.warnings}) == (fidelity == "efficiency")


def test_efficiency_instantaneous_power_ratio():
    """At every output point with |P| ≫ p_eps the power out is η times the power in, exactly
    (1e-9: only round-off and tanh(P/p_eps) − 1 < 1e-300 are left)."""
    _cm, r, _ledger = run("gear_fwd.bg")
    t = r.table
    p_in, p_out = t["gb.a.P"].to_numpy(), -t["gb.b.P"].to_numpy()
    busy = p_in > 1.0
    assert busy.sum() > 1900
    np.testing.assert_allclose(p_out[busy], ETA * p_in[busy], rtol=1e-9)


def test_efficiency_law_is_passive_smooth_and_zero_at_standstill():
    """T_loss·ω ≥ 0 in all four quadrants, T_loss = 0 at ω = 0 and at T = 0 (no division)."""
    for fwd, rev in ((0.03, 0.03 / 0.97), (0.03 / 0.97, 0.03)):
        law = efficiency_loss(fwd, rev, 0.01)
        for w, torque in itertools.product((-50.0, -1e-9, 0.0, 1e-9, 50.0), (-10.0, -1e-6, 0.0, 1e-6, 10.0)):
            assert law(w, torque) * w >= 0.0
            assert math.isfinite(law(w, torque))
        assert law(0.0, 10.0) == 0.0 and law(50.0, 0.0) == 0.0


def test_loss_dissipation_equals_its_time_series():
    """The ledger's ∫P dt of the loss resistor (an ODE state) equals ∫T_loss·ω dt from the table
    columns gb.loss.e, gb.loss.f. Tolerance 1e-5 relative: the trapezoid rule on the 1 ms grid of a
    smooth 3 Hz signal (error ~ (2π·3·1 ms)²/12 ≈ 3e-5 of the oscillating part, far less of the mean)."""
    for model, fidelity in (("gear_fwd.bg", "efficiency"), ("gear_fwd.bg", "mesh"), ("gear_rev.bg", "mesh_speed")):
        _cm, r, ledger = run(model, ("gb", fidelity))
        assert energy(ledger, "gb.loss", "dissipated") == pytest.approx(integral(r.table, "gb.loss"), rel=1e-5)


# ---------------------------------------------------------------- gear.mesh


def test_mesh_geometry_and_friction_match_the_reference_example():
    """A hand calculation with the ISO/TR 14179-2 formulas (Ohlendorf H_V, Schlenk μ_mZ): z 20/40,
    m 3 mm, b 30 mm, α 20°, x = 0, 50 N·m at 1450 rpm, η_oil 17.2 mPa·s, Ra 0.5 µm:
    ε_α 1.635, ε1 0.778, ε2 0.857, H_V 0.1661, μ_mZ 0.0429, P 7592 W, P_VZP 54.1 W, η 99.29 %.
    Tolerances are the hand calculation's rounding (half a unit of its last digit)."""
    g = mesh_geometry(20, 40, 3e-3)
    assert g["eps_alpha"] == pytest.approx(1.635, abs=5e-4)
    assert g["eps1"] == pytest.approx(0.778, abs=5e-4)
    assert g["eps2"] == pytest.approx(0.857, abs=5e-4)
    assert g["H_V"] == pytest.approx(0.1661, abs=5e-5)
    c_mu, k_f, k_v = mesh_mu(g, 30e-3, 17.2e-3, 0.5e-6, 1.0)
    w = 1450 * math.pi / 30
    mu = c_mu * (k_f * 50.0 / (k_v * w)) ** 0.2
    assert mu == pytest.approx(0.0429, abs=5e-5)
    assert 50.0 * w == pytest.approx(7592, abs=0.5)
    assert 50.0 * w * mu * g["H_V"] == pytest.approx(54.1, abs=0.05)
    # the run-time law (with its v_eps = 0.1 m/s regularisation: −0.01 % on μ at 3.1 m/s)
    law = mesh_loss(g["H_V"], c_mu, k_f, k_v, 0.1, 0.01, 0.0, 0.0, 0.1, 1.0)
    assert law(w, 50.0) * w == pytest.approx(54.1, abs=0.05)


def test_mesh_in_a_model_both_power_directions():
    """gear_iso.bg holds that example's operating point (50 N·m on the pinion at 1450 rpm), once
    driven from the pinion (a → b), once from the wheel (b → a): the loss is 54.1 W
    and the efficiency 99.29 % both ways (the example's rounding)."""
    cm, r, _ledger = run("gear_iso.bg", ("gf", "mesh"), ("gr", "mesh_speed"))
    assert "WC001" not in {w.code for w in cm.warnings}
    last = r.table.iloc[-1]
    for g, p_in, p_out in (("gf", last["gf.a.P"], -last["gf.b.P"]), ("gr", last["gr.b.P"], -last["gr.a.P"])):
        assert p_in == pytest.approx(7592, abs=0.5)
        assert last[f"{g}.loss.P"] == pytest.approx(54.1, abs=0.05)
        assert p_out / p_in == pytest.approx(0.9929, abs=5e-5)
        assert p_in - p_out == pytest.approx(last[f"{g}.loss.P"], rel=1e-9)  # the TF itself is lossless


def test_mesh_loss_at_standstill_and_reversed():
    """No division near standstill: T_loss → 0 as ω → 0 (μ stays finite through v_eps), the law
    is passive in every quadrant, and the no-load drag T0 acts with a smooth sign."""
    g = mesh_geometry(20, 40, 3e-3)
    c_mu, k_f, k_v = mesh_mu(g, 30e-3, 17.2e-3, 0.5e-6, 1.0)
    law = mesh_loss(g["H_V"], c_mu, k_f, k_v, 0.1, 1.0, 0.2, 1e-4, 0.1, 1.0)
    assert law(0.0, 50.0) == 0.0
    for w, torque in itertools.product((-150.0, -1e-6, 0.0, 1e-6, 150.0), (-50.0, 0.0, 50.0)):
        assert law(w, torque) * w >= 0.0
    assert law(150.0, 0.0) == pytest.approx(0.2 * 150 / math.hypot(150, 0.1) + 1e-4 * 150, rel=1e-12)


def test_bad_gear_arguments_are_reported():
    """A wrong dimension and an impossible efficiency are EU003 at the fidelity line."""
    from bgdsl.compiler.check import check_file
    from bgdsl.compiler.pipeline import check_variants
    from bgdsl.source import SourceFile

    text = '''model bad_gear
component G
  port a : rotational
  port b : rotational
  fidelity e : gear.efficiency(ratio = 2, eta = 1.2)
  fidelity m : gear.mesh(m_n = 3 N)
end
g : G
g.a -> s
s : Se(1 N*m)
g.b -> r
r : R(1 N*m*s/rad)
variant mesh
  use g = m
end
'''
    path = MODELS / "bad_gear.bg"
    program, diags = check_file(path, source=SourceFile(str(path), text))
    assert program is not None and not [d for d in diags if d.is_error]
    problems = [d for d in check_variants(program) if d.is_error]
    assert [d.code for d in problems] == ["EU003", "EU003"]
    assert "eta" in problems[0].message and "m_n" in problems[1].message
    assert problems[0].span.line == 5


def test_loaded_mesh_matches_the_reference_example_from_a_torque_signal():
    """gear.mesh_loaded is the mesh law of gear.mesh on a torque read from a signal: at the ISO/TR
    14179-2 example point (50 N·m on the pinion at 1450 rpm, the geometry of gear_iso.bg) it
    dissipates the example's 54.1 W (its rounding: ±0.05 W) when T·ω > 0 (the pinion drives, T is
    the input torque); with T·ω < 0 (the pinion is driven, T is the mesh's output torque) the loss
    is k/(1 − k) of the transmitted power with the same k = loss / input power (exact algebra: 1e-9);
    its `ideal` fidelity dissipates nothing."""
    _cm, r, ledger = run("gear_loaded.bg")
    last = r.table.iloc[-1]
    p_in = 50.0 * 1450.0 * 2.0 * math.pi / 60.0
    p_pos, p_neg = last["lm_p.r.P"], last["lm_n.r.P"]
    assert p_pos == pytest.approx(54.1, abs=0.05)
    k = p_pos / p_in
    assert p_neg == pytest.approx(k / (1.0 - k) * p_in, rel=1e-9)
    # the ledger's dissipation over the 10 ms run is that constant power (the output grid's quadrature)
    assert energy(ledger, "lm_p.r", "dissipated") == pytest.approx(p_pos * 0.01, rel=1e-3)
    _cm, r, ledger = run("gear_loaded.bg", ("lm_*", "ideal"))
    assert all(abs(r.table[f"{g}.r.P"]).max() == 0.0 for g in ("lm_p", "lm_n"))
