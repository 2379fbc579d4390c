"""Shaft seals (bgdsl/library/seal.py): the ISO/TR 14179-2 lip-seal moment against hand-computed
values, and the fidelities ideal / viscous / lip in a model.

Reference: ISO/TR 14179-2 seal loss as implemented in a public MATLAB gearbox model, P_VD = 7.69e-6·d²·n W,
so M = 7.343e-5·d² N·m (d in mm); computed by hand: M = 0.029 / 0.066 / 0.118 / 0.184 / 0.264 / 0.470 N·m
for d = 20 / 30 / 40 / 50 / 60 / 80 mm and P(1500 r/min) = 4.6 / 10.4 / 18.5 / 28.8 / 41.5 / 73.8 W.
They are printed to 3 decimals (M) and 1 decimal (P): compared to half a unit of the last digit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import trapezoid

from bgdsl.compiler.pipeline import compile_model
from bgdsl.diagnostics import CompileError
from bgdsl.energy.ledger import build_ledger
from bgdsl.library.seal import lip_seal_moment, lip_seal_power
from bgdsl.runner.simulate import run_variant

MODEL = Path(__file__).resolve().parent / "models" / "bearing_drive.bg"
RPM = 2 * math.pi / 60

ISO_CASES = [(20, 0.029, 4.6), (30, 0.066, 10.4), (40, 0.118, 18.5), (50, 0.184, 28.8), (60, 0.264, 41.5),
             (80, 0.470, 73.8)]
#: The hand-computed 0.118 N·m at d = 40 mm is the rounded power divided by ω: 18.5 W / 157.08 rad/s =
#: 0.11777. The formula gives 7.3434e-5·40² = 0.117495 N·m (P = 18.456 W), which prints as
#: 0.117 — 5e-6 below the rounding boundary. This case is therefore checked against the formula
#: value to 1e-5 relative, and against the printed 0.118 through the power, as printed (18.5 W).
MISROUNDED = {40: 0.117495}


@pytest.mark.parametrize("d_mm, moment, power", ISO_CASES)
def test_iso_14179_2_lip_seal(d_mm, moment, power):
    d = d_mm * 1e-3
    if d_mm in MISROUNDED:
        assert lip_seal_moment(d) == pytest.approx(MISROUNDED[d_mm], rel=1e-5)
        assert power / (1500 * RPM) == pytest.approx(moment, abs=0.0005)  # how the 0.118 came about
    else:
        assert lip_seal_moment(d) == pytest.approx(moment, abs=0.0005)
    assert lip_seal_power(d, 1500 * RPM) == pytest.approx(power, abs=0.05)
    assert lip_seal_power(d, -1500 * RPM) == lip_seal_power(d, 1500 * RPM)
    # the two forms of the ISO/TR 14179-2 formula are one: M = P/ω exactly
    assert lip_seal_moment(d) * 1500 * RPM == pytest.approx(lip_seal_power(d, 1500 * RPM), rel=1e-14)


def test_coefficient():
    assert lip_seal_moment(1e-3) == pytest.approx(7.343e-5, rel=1e-4)  # 7.69e-6·60/(2π) = 7.3434e-5


@pytest.fixture(scope="module")
def runs():
    out = {}
    for fidelity in ("ideal", "viscous", "lip"):
        cm = compile_model(MODEL, None, uses=[("Seal", fidelity)])
        run = run_variant(cm, None)
        assert run.ok, run.failure_text()
        out[fidelity] = (cm, run, build_ledger(cm, run.ode, run.table))
    return out


def test_laws_in_the_model(runs):
    """S : Seal(d = 25 mm) with the defaults of bgdsl/stdlib/machine.bg (c = 4e-4 N·m·s/rad,
    eps = 0.1 rad/s, count = 1): the torque column is the law of each fidelity, to rounding."""
    for fidelity, (_cm, run, ledger) in runs.items():
        w = run.table["S.r.f"].to_numpy()
        torque = run.table["S.r.e"].to_numpy()
        want = {"ideal": 0.0 * w, "viscous": 4e-4 * w,
                "lip": lip_seal_moment(0.025) * np.tanh(w / 0.1)}[fidelity]
        np.testing.assert_allclose(torque, want, rtol=1e-12, atol=1e-15)
        assert np.array_equal(run.table["S.T_loss"].to_numpy(), torque)
        seal = next(x for x in ledger.elements if x.element == "S.r")
        assert seal.category == "seals"
        if fidelity == "ideal":
            assert seal.dissipated_J == 0.0
        else:  # ledger (exact, an ODE state) = ∫T·ω dt of the time series (trapezoid error ~1e-8)
            assert seal.dissipated_J == pytest.approx(trapezoid(torque * w, run.table["time"].to_numpy()), rel=1e-6)


def test_swap_keeps_states_and_columns(runs):
    cm0, run0, _ = runs["ideal"]
    for fidelity in ("viscous", "lip"):
        cm, run, _ = runs[fidelity]
        assert cm.state_names == cm0.state_names
        assert list(run.table.columns) == list(run0.table.columns)


BAD = """model seal_check "one seal"
component S1 "seal"
  port shaft : rotational
  category seals
  fidelity lip : seal.lip(d = {d})
end
rotor : I(0.01 kg*m^2)
drive : Se(0.5 N*m)
w : 1
s : S1
drive -> w
w -> rotor
w -> s
"""


def test_implausible_diameter_is_a_diagnostic(tmp_path):
    model = tmp_path / "m.bg"
    model.write_text(BAD.format(d="30"), encoding="utf-8")  # a bare number is SI: 30 m
    with pytest.raises(CompileError) as info:
        compile_model(model)
    (diag,) = info.value.diagnostics
    assert diag.code == "EU003" and "not plausible" in diag.message and "30 mm" in (diag.help or "")
    model.write_text(BAD.format(d="30 mm"), encoding="utf-8")
    assert "s.r" in compile_model(model).graph.elements
