"""Direct evaluation of a loss law at an operating point (bgdsl/library/evaluate.py,
bgdsl/library/operating_point.py) and `bgdsl components TYPE --at "…"`.

References:
- 6206, n = 1500 r/min, Fr = 3 kN, ν = 20 mm²/s, oil-air: M_rr = 24.533, M_sl = 42.926,
  M = 67.459 N·mm, the SKF model as the public code JRaposo-m/SKF-Bearing-Selection-Tool
  computes it (μ_bl = 0.12, μ_EHL = 0.05, K_Z = 3.1), printed to 3 decimals: compared to half a
  unit of the last digit. 6208-2RSH with Fr = 1.5 kN, Fa = 0.5 kN, ν = 32 mm²/s, an oil level of
  20 mm: M = 239.839 N·mm, likewise (the same cases as tests/test_bearing.py, here through the
  evaluation path: units parsed from text, parts summed, power = M·ω).
- Lip seal, ISO/TR 14179-2: P = 7.69e-6·d²·n W (d in mm, n in r/min); for d = 30 mm at 1500 r/min
  P = 10.3815 W — evaluated here from the formula, so compared to rounding (1e-12 relative).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from bgdsl.library import evaluate as ev_mod
from bgdsl.library.evaluate import Evaluation, EvaluationError, Evaluator, Key, Part, evaluate, register
from bgdsl.library.operating_point import evaluate_at

BGDSL = Path(sys.executable).with_name("bgdsl")
NMM = 1e3  # N·m → N·mm


def printed(value: float, decimals: int = 3) -> pytest.approx:
    """A reference printed with `decimals` decimals: equal up to half a unit of the last digit."""
    return pytest.approx(value, abs=0.5 * 10**-decimals + 1e-12)


def test_bearing_against_the_reference_values():
    r = evaluate("Bearing", series="6206", n="1500 rpm", Fr="3 kN", Fa="0 N", nu="20 mm^2/s", lubrication="oil-air")
    assert r["M_rr"].value * NMM == printed(24.533)
    assert r["M_sl"].value * NMM == printed(42.926)
    assert r["M_seal"].value == 0 and r["M_drag"].value == 0
    assert r["M"].value * NMM == printed(67.459)
    omega = 1500 * 2 * math.pi / 60
    assert r["P"].value == pytest.approx(r["M"].value * omega, rel=1e-12)
    assert r["P"].unit == "W" and r["M"].unit == "N*m"
    total = sum(r[s].value for s in ("M_rr", "M_sl", "M_seal", "M_drag"))
    assert r["M"].value == pytest.approx(total, rel=1e-12)


def test_power_loss_matches_skfs_rule():
    # SKF, "Power loss and bearing temperature": N_R [W] = 1.05e-4·M [N·mm]·n [r/min]; SKF's
    # 1.05e-4 is 2π/60·1e-3 = 1.0472e-4 rounded to three digits, hence the 0.3 % tolerance
    r = evaluate("Bearing", series="6310-2RS1", n="3000 rpm", Fr="4 kN", Fa="1 kN", nu="12 mm^2/s")
    assert r["P"].value == pytest.approx(1.05e-4 * r["M"].value * NMM * 3000, rel=3e-3)
    assert "not listed: the open 6310's row with 2RS1 seals" in r.title  # the catalogue has 6310-2RSH only


def test_sealed_bearing_in_an_oil_bath():
    r = evaluate("bearing.skf", series="6208-2RSH", n="1500 rpm", Fr="1.5 kN", Fa="0.5 kN", nu="32 mm^2/s",
                 lubrication="oil-air", oil_level="20 mm")
    assert r["M_seal"].value * NMM == printed(134.870)
    assert r["M_drag"].value * NMM == printed(5.982)
    assert r["M"].value * NMM == printed(239.839)


def test_si_floats_and_texts_with_units_agree():
    a = evaluate("Bearing", series="61811-2RS1", n="600 rpm", Fr="1 kN", nu="68 mm^2/s")
    b = evaluate("Bearing", series="61811-2RS1", n=600 * 2 * math.pi / 60, Fr=1000.0, nu=68e-6)
    assert [p.value for p in a.parts] == pytest.approx([p.value for p in b.parts], rel=1e-12)


def test_lip_seal():
    r = evaluate("Seal", d="30 mm", n="1500 rpm")
    assert r["P"].value == pytest.approx(7.69e-6 * 30**2 * 1500, rel=1e-12)
    assert evaluate("seal.lip", d="30 mm", n="1500 rpm", count=2)["M"].value == pytest.approx(2 * r["M"].value)


@pytest.mark.parametrize("values, code, key, text", [
    ({"series": "6206", "n": "1500 rpm", "nu": "20 mm^2/s", "Frr": "1 kN"}, "ER030", "Frr", "did you mean `Fr`"),
    ({"series": "6206", "n": "1500 rpm"}, "ER031", None, "nu=… mm^2/s"),
    ({"series": "6206", "n": "1500", "nu": "20 mm^2/s"}, "EU030", "n", "n=1500 rpm"),
    ({"series": "6206", "n": "1500 rpm", "nu": "20 mm"}, "EU030", "nu", "mm^2/s"),
    ({"series": "6206", "n": "1500 rpm", "nu": "20 mm^2/s", "Fr": "-3 kN"}, "EU030", "Fr", None),
    ({"series": "6206", "n": "1500 rpm", "nu": "20 mm^2/s", "lubrication": "oil"}, "EU030", "lubrication", None),
    ({"series": "6905", "n": "1500 rpm", "nu": "20 mm^2/s"}, "ER034", "series", "`61905`"),
])
def test_bad_operating_points(values, code, key, text):
    with pytest.raises(EvaluationError) as err:
        evaluate("Bearing", **values)
    assert (err.value.code, err.value.key) == (code, key)
    if text:
        assert text in (err.value.help or "")


def test_a_law_is_added_by_registering_one_evaluator(monkeypatch):
    ev_mod._builtins()  # first, so that the built-ins stay in the real registry
    monkeypatch.setattr(ev_mod, "_REGISTRY", dict(ev_mod._REGISTRY))

    def law(v):
        return Evaluation("viscous", (Part("total", "M", float(v["c"]) * float(v["n"]), "N*m", "N*m"),))

    register(Evaluator("Damper", "damper.viscous", (Key("c", "N*m*s", None, "coefficient", "N*m*s", required=True),
                                                   Key("n", "rad/s", None, "speed", "rpm", required=True)),
                       law, "T = c·ω"))
    assert "Damper" in ev_mod.evaluable()
    assert evaluate("damper.viscous", c="0.01 N*m*s", n="60 rpm")["M"].value == pytest.approx(0.02 * math.pi)
    text, diags = evaluate_at("Damper", "c = 0.01 N*m*s, n = 60 rpm")
    assert not diags and "M = 0.0628319 N*m" in text


# ---------------------------------------------------------------------------------- --at


def test_at_text_diagnostics_point_at_the_item():
    text = "serie=6206, n=1500, nu=20 mm^2/s, x"
    out, diags = evaluate_at("Bearing", text)
    assert out == ""
    got = [(d.code, d.span.column) for d in diags]
    assert got == [("ER030", 1), ("EU030", 15), ("ER033", 35)]
    assert diags[0].help == "did you mean `series`?"
    assert all(d.span.path == "--at" for d in diags)
    _, twice = evaluate_at("Bearing", "series=6206, n=1 rpm, n=2 rpm, nu=20 mm^2/s")
    assert [(d.code, d.span.column) for d in twice] == [("ER031", 23)]
    _, none = evaluate_at("Gear", "i=3")
    assert none[0].code == "ER032" and "Bearing" in (none[0].help or "")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BGDSL), *args], capture_output=True, text=True, timeout=120, cwd="/")


def test_cli_at_prints_the_moment_its_parts_and_the_power():
    r = _run("components", "Bearing", "--at", "series=6206, n=1500 rpm, Fr=3 kN, Fa=0.5 kN, nu=20 mm^2/s")
    assert r.returncode == 0, r.stderr
    for needle in ("Bearing 6206", "rolling", "M_rr", "sliding", "M_sl", "seals", "M_seal", "drag", "M_drag",
                   "total", "N*mm", "power loss", " W"):
        assert needle in r.stdout, needle
    direct = evaluate("Bearing", series="6206", n="1500 rpm", Fr="3 kN", Fa="0.5 kN", nu="20 mm^2/s")
    assert direct["M"].text() in r.stdout  # the CLI prints what the Python function returns


def test_cli_at_bad_input_is_a_diagnostic_and_exit_1():
    r = _run("components", "Bearing", "--at", "series=61811-2RSX, n=1500 rpm, nu=20 mm^2/s", "--messages", "concise")
    assert r.returncode == 1
    assert "--at:1:8: error[ER034]" in r.stderr and "`61811-2RS1`" in r.stderr
    assert "Traceback" not in r.stderr
    r2 = _run("components", "Bearing", "--at", "series=6206, n=1500 rpm, Fr=3 kNm, nu=20 mm^2/s")
    assert r2.returncode == 1 and "error[EU030]" in r2.stderr and "--> --at:1:" in r2.stderr
