"""State-space and modal views (bgdsl.runner.linearize, `bgdsl equations --form state-space`,
`bgdsl linearize`), against the analytic modes of small drive trains.

Tolerances: the exact LTI matrices give eigenvalues to rounding (1e-12 asked); the numerical
Jacobian (central differences, relative step 1e-6) is exact for linear models up to rounding
(≈1e-10 of an entry) and O(h²) ≈ 1e-12 for a smooth nonlinear law, so frequencies are asked to 1e-9.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bgdsl.compiler.pipeline import compile_model
from bgdsl.runner.linearize import jacobian, modes, operating_point, state_space

ROOT = Path(__file__).resolve().parents[1]
J1, J2, K, C = 0.02, 0.5, 2000.0, 0.8


def _two_inertias(tmp_path: Path, damper: bool = False) -> Path:
    text = f"""model two "Two inertias on a torsional spring{' with a damper' if damper else ''}"
param J1 = {J1} kg*m^2
param J2 = {J2} kg*m^2
param k = {K} N*m/rad
param c = {C} N*m*s/rad
A : I(J1, p0 = 0.1 N*m*s)
B : I(J2)
S : C(1/k)
w1 : 1
w2 : 1
s : 0
tw : 1
w1 -> A
w1 -> s
s -> tw
s -> w2
tw -> S
{'D : R(c)' if damper else ''}
{'tw -> D' if damper else ''}
w2 -> B
simulate {{ t_end = 1 s, output_step = 1 ms }}
"""
    path = tmp_path / "two.bg"
    path.write_text(text)
    return path


def _omega() -> float:
    return math.sqrt(K * (J1 + J2) / (J1 * J2))


def test_two_inertia_frequency_exact_and_numerical(tmp_path):
    cm = compile_model(_two_inertias(tmp_path))
    ss = state_space(cm)
    assert ss is not None and ss.a.shape == (3, 3)
    f_exact = [m for m in modes(ss.a, ss.states) if m.kind == "oscillatory"]
    t, x = operating_point(cm, None)
    a = jacobian(cm, t, x)
    np.testing.assert_allclose(a, ss.a, rtol=1e-9, atol=1e-9 * np.abs(ss.a).max())
    f_num = [m for m in modes(a, cm.state_names[: cm.n_physical]) if m.kind == "oscillatory"]
    assert len(f_exact) == len(f_num) == 1
    w = 2 * math.pi * f_exact[0].f_n
    assert w == pytest.approx(_omega(), rel=1e-12)
    assert 2 * math.pi * f_num[0].f_n == pytest.approx(_omega(), rel=1e-9)
    kinds = sorted(m.kind for m in modes(a, cm.state_names))
    assert kinds == ["oscillatory", "rigid-body"]  # the free pair turns as a whole


def test_damping_ratio_of_the_relative_mode(tmp_path):
    cm = compile_model(_two_inertias(tmp_path, damper=True))
    t, x = operating_point(cm, None)
    (mode,) = [m for m in modes(jacobian(cm, t, x), cm.state_names) if m.kind == "oscillatory"]
    j_eff = J1 * J2 / (J1 + J2)
    assert 2 * math.pi * mode.f_n == pytest.approx(math.sqrt(K / j_eff), rel=1e-9)
    assert mode.zeta == pytest.approx(C / (2 * math.sqrt(K * j_eff)), rel=1e-9)
    assert mode.f_d == pytest.approx(mode.f_n * math.sqrt(1 - mode.zeta**2), rel=1e-9)


def test_nonlinear_spring_linearised_at_its_operating_point(tmp_path):
    # e = k·q + k3·q³ at q0: the tangent stiffness k + 3·k3·q0² sets the frequency of small motions.
    m, k, k3, q0 = 2.0, 400.0, 5.0e5, 0.02
    path = tmp_path / "duffing.bg"
    path.write_text(f"""model duffing
param m = {m} kg
param k = {k} N/m
param k3 = {k3} N/m^3
M : I(m)
S : C(e = k * q + k3 * q^3, q0 = {q0} m)
v : 1
v -> M
v -> S
simulate {{ t_end = 1 s, output_step = 1 ms }}
""")
    cm = compile_model(path)
    assert state_space(cm) is None  # nonlinear: no exact state space
    t, x = operating_point(cm, None)
    (mode,) = modes(jacobian(cm, t, x), cm.state_names)
    assert 2 * math.pi * mode.f_n == pytest.approx(math.sqrt((k + 3 * k3 * q0**2) / m), rel=1e-9)


def test_operating_point_follows_the_trajectory(tmp_path):
    # The free two-inertia system conserves momentum: at any t the state stays on p_A + p_B = 0.1.
    cm = compile_model(_two_inertias(tmp_path))
    t, x = operating_point(cm, 0.37)
    names = cm.state_names
    assert t == 0.37
    assert x[names.index("A.p")] + x[names.index("B.p")] == pytest.approx(0.1, rel=1e-9)


def test_state_space_names_sources_as_inputs():
    cm = compile_model(ROOT / "models/examples/drivetrain.bg", "baseline")
    ss = state_space(cm)
    assert ss is not None
    assert ss.inputs == ("drive.e",) and ss.u0 == (2.0,)
    assert not np.any(ss.const)  # the constant source is an input, not folded into c
    # dp(Jin)/dt = T_drive - …: B has the source's unit gain on the input inertia's momentum
    assert ss.b[ss.states.index("Jin.p"), 0] == pytest.approx(1.0)
    assert set(ss.outputs) == {"Jin.f", "Jout.f", "shaft.e"}


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "bgdsl.cli", *args], capture_output=True, text=True, timeout=120)


def test_cli_state_space_and_linearize(tmp_path):
    path = _two_inertias(tmp_path)
    r = _cli("equations", str(path), "--form", "state-space")
    assert r.returncode == 0, r.stderr
    assert "A:" in r.stdout and "C:" in r.stdout and "S.q" in r.stdout
    r = _cli("linearize", str(path))
    assert r.returncode == 0, r.stderr
    assert "oscillatory" in r.stdout and f"{_omega() / (2 * math.pi):.6g}" in r.stdout


def test_cli_refuses_what_it_cannot_linearise(tmp_path):
    duff = tmp_path / "d.bg"
    duff.write_text("model d\nM : I(1 kg)\nS : C(e = 100 N/m * q + 1e5 N/m^3 * q^3)\nv : 1\nv -> M\nv -> S\n")
    r = _cli("equations", str(duff), "--form", "state-space")
    assert r.returncode == 1 and "not linear time-invariant" in r.stderr and "linearize" in r.stderr
    r = _cli("linearize", str(ROOT / "models/loom.bg"), "--variant", "baseline")
    assert r.returncode == 1 and "co-simulates" in r.stderr


def test_equations_drop_identity_lines():
    r = _cli("equations", str(ROOT / "tests/models/machine_drive.bg"))  # it had 12 such lines
    assert r.returncode == 0, r.stderr
    for line in r.stdout.splitlines():
        if " = " in line and not line.lstrip().startswith(("d(", "#", "algebraic")):
            left, right = line.strip().split(" = ", 1)
            assert left != right, line
