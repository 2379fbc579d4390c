"""Dependent storage elements (bgdsl.compiler.dependent): rigidly coupled inertias and compliances
are merged exactly by the compiler, and each keeps its own energy in the ledger.

The reference is the model a user writes by hand today: the load inertia and the load friction
referred to the motor shaft (J_m + J_l/i², b_m + b_l/i²). Both models integrate the same ODE, so
the energies must agree to the integration tolerance (rtol 1e-10 asked; they agree to ≈1e-10, and
1e-9 is checked: two integrations of one ODE written with different floating-point operations) —
element by element,
the shares of the referred elements following from the ratio of their co-energies.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from bgdsl.compiler.pipeline import compile_model
from bgdsl.diagnostics import CompileError, Severity
from bgdsl.energy.ledger import build_ledger
from bgdsl.runner.simulate import run_variant

P = {"U0": 24.0, "R_a": 0.5, "L_a": 1.5e-3, "k_m": 0.05, "J_m": 2e-5, "i_g": 10.0, "J_l": 0.01,
     "b_m": 1e-5, "b_l": 0.002}
HEAD = """param U0   = 24 V
param R_a  = 0.5 ohm
param L_a  = 1.5 mH
param k_m  = 0.05 N*m/A
param J_m  = 2e-5 kg*m^2
param i_g  = 10
param J_l  = 0.01 kg*m^2
param b_m  = 1e-5 N*m*s/rad
param b_l  = 0.002 N*m*s/rad
U    : Se(U0)
Ra   : R(R_a)
La   : I(L_a)
emf  : GY(k_m)
i    : 1
w_m  : 1
U -> i
i -> Ra
i -> La
i -> emf
emf -> w_m
"""
SIM = 'simulate { t_end = 0.5 s, output_step = 1 ms, method = "LSODA", rtol = 1e-10, atol = 1e-12 }\n'

AS_WRITTEN = f"""model geared "DC motor, rigid gear, load inertia and friction on the load shaft"
{HEAD}Jm   : I(J_m)
bm   : R(b_m)
gear : TF(1/i_g)
Jl   : I(J_l)
bl   : R(b_l)
w_l  : 1
w_m -> Jm
w_m -> bm
w_m -> gear
gear -> w_l
w_l -> Jl
w_l -> bl
{SIM}"""

REFERRED = f"""model referred "The same drive with the load referred to the motor shaft by hand"
{HEAD}J    : I(J_m + J_l / i_g^2)
b    : R(b_m + b_l / i_g^2)
w_m -> J
w_m -> b
{SIM}"""


def _energies(tmp_path: Path, name: str, text: str):
    path = tmp_path / f"{name}.bg"
    path.write_text(text)
    cm = compile_model(path)
    run = run_variant(cm, None)
    assert run.ok
    ledger = build_ledger(cm, run.ode, run.table)
    return cm, {e.element: e for e in ledger.elements}, ledger


def test_geared_dc_motor_matches_the_hand_referred_model_element_by_element(tmp_path):
    cm, written, lw = _energies(tmp_path, "geared", AS_WRITTEN)
    _, referred, _ = _energies(tmp_path, "referred", REFERRED)
    assert cm.n_physical == 2  # La.p and the merged shaft state: no state for Jl
    assert "Jl" in cm.causal.derivative
    rel = 1e-9
    for name in ("U", "Ra", "La"):
        assert written[name].supplied_J == pytest.approx(referred[name].supplied_J, rel=rel)
        assert written[name].dissipated_J == pytest.approx(referred[name].dissipated_J, rel=rel)
        assert written[name].stored_J == pytest.approx(referred[name].stored_J, rel=rel)
    j_eq = P["J_m"] + P["J_l"] / P["i_g"] ** 2
    b_eq = P["b_m"] + P["b_l"] / P["i_g"] ** 2
    # each inertia keeps its own kinetic energy: ½·J·ω², ω_l = ω_m / i
    assert written["Jm"].stored_J == pytest.approx(referred["J"].stored_J * P["J_m"] / j_eq, rel=rel)
    assert written["Jl"].stored_J == pytest.approx(referred["J"].stored_J * P["J_l"] / P["i_g"] ** 2 / j_eq,
                                                   rel=rel)
    # and each friction its own loss, on the shaft where it occurs
    assert written["bm"].dissipated_J == pytest.approx(referred["b"].dissipated_J * P["b_m"] / b_eq, rel=rel)
    assert written["bl"].dissipated_J == pytest.approx(referred["b"].dissipated_J * P["b_l"] / P["i_g"] ** 2
                                                       / b_eq, rel=rel)
    assert lw.balance.residual_J == pytest.approx(0.0, abs=1e-8 * lw.balance.supplied_J)


def test_the_merge_is_reported_as_a_note_with_the_referred_inertia(tmp_path):
    cm, _, _ = _energies(tmp_path, "geared", AS_WRITTEN)
    notes = [d for d in cm.warnings if d.code == "NC001"]
    assert len(notes) == 1 and notes[0].severity is Severity.NOTE
    (n,) = notes
    jl_line = next(k for k, line in enumerate(AS_WRITTEN.splitlines(), 1) if line.startswith("Jl "))
    assert "`Jl`" in n.message and "`Jm`" in n.message and n.span.line == jl_line
    j_eq = P["J_m"] + P["J_l"] / P["i_g"] ** 2
    assert f"{j_eq:.6g}" in n.help


def test_three_inertias_on_one_rigid_shaft_with_a_step_up_gear(tmp_path):
    # Two dependents in one group: (1 − M)·t = r is a 2×2 system. Torque T on J1; J2 on the same
    # shaft; J3 behind a gear TF(3) (ω3 = 3·ω1): ω1(t) = T·t / (J1 + J2 + 9·J3).
    path = tmp_path / "three.bg"
    path.write_text("""model three
T  : Se(2 N*m)
J1 : I(0.1 kg*m^2)
J2 : I(0.3 kg*m^2)
g  : TF(3)
J3 : I(0.05 kg*m^2)
w1 : 1
w3 : 1
T -> w1
w1 -> J1
w1 -> J2
w1 -> g
g -> w3
w3 -> J3
simulate { t_end = 2 s, output_step = 10 ms, rtol = 1e-10, atol = 1e-12 }
""")
    cm = compile_model(path)
    run = run_variant(cm, None)
    j = 0.1 + 0.3 + 9 * 0.05
    w1_end = 2.0 * 2.0 / j
    ledger = build_ledger(cm, run.ode, run.table)
    by = {e.element: e for e in ledger.elements}
    for name, inertia, ratio in (("J1", 0.1, 1.0), ("J2", 0.3, 1.0), ("J3", 0.05, 3.0)):
        assert by[name].stored_J == pytest.approx(0.5 * inertia * (ratio * w1_end) ** 2, rel=1e-8)
    assert by["T"].supplied_J == pytest.approx(0.5 * j * w1_end**2, rel=1e-8)


def test_springs_in_series_are_merged(tmp_path):
    # Two springs in series between a mass and the ground (a 0-junction: one force, the rates add):
    # the second one's force is the first one's, so its deflection follows. Free oscillation at
    # √(k_s/m), k_s = k1·k2/(k1 + k2); the potential energy splits in the ratio of the compliances.
    m, k1, k2, x0 = 2.0, 300.0, 500.0, 0.01
    path = tmp_path / "springs.bg"
    path.write_text(f"""model springs
M  : I({m} kg)
K1 : C({1 / k1} m/N, q0 = {x0} m)
K2 : C({1 / k2} m/N)
v  : 1
f  : 0
v -> M
v -> f
f -> K1
f -> K2
simulate {{ t_end = 1 s, output_step = 1 ms, rtol = 1e-10, atol = 1e-13 }}
""")
    cm = compile_model(path)
    assert cm.causal.derivative == ("K2",)
    run = run_variant(cm, None)
    w = math.sqrt(k1 * k2 / (k1 + k2) / m)
    t = run.table["time"].to_numpy()
    force = run.table["K1.e"].to_numpy()
    np.testing.assert_allclose(force, k1 * x0 * np.cos(w * t), rtol=0, atol=1e-7 * k1 * x0)
    np.testing.assert_allclose(run.table["K2.e"].to_numpy(), force, rtol=1e-12, atol=1e-12 * k1 * x0)
    ledger = build_ledger(cm, run.ode, run.table)
    by = {e.element: e for e in ledger.elements}
    f_end = force[-1]
    assert by["K2"].stored_J == pytest.approx(0.5 * f_end**2 / k2 - 0.5 * (k1 * x0) ** 2 / k2, rel=1e-6)


def test_a_nonlinear_storage_law_stays_an_error(tmp_path):
    path = tmp_path / "nl.bg"
    path.write_text("""model nl
T  : Se(1 N*m)
J1 : I(0.1 kg*m^2)
J2 : I(f = p / (0.2 kg*m^2) + p^3 / (1 kg^3*m^6/s^2))
w  : 1
T -> w
w -> J1
w -> J2
""")
    with pytest.raises(CompileError) as exc:
        compile_model(path)
    assert [d.code for d in exc.value.diagnostics] == ["EC002"]
