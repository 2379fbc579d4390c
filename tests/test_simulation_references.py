"""Simulations against analytic (or independently computed) references.

Each test compiles a model (models/examples/ or tests/models/), simulates it with the settings of
its `simulate` block and compares the documented result columns (bgdsl/compiler/columns.py) with a
closed-form solution, a hand-built linear system (scipy.linalg.expm), or scipy's solve_ivp on a
hand-written ODE. Every tolerance says why it is what it is. The sign conventions used in the
hand derivations are those of bgdsl/compiler/primitives.py:
  TF  e1 = n·e2, f2 = n·f1      GY  e1 = r·f2, e2 = r·f1      power positive along the half-arrow,
  X.P = power INTO X (negative while X supplies).
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from bgdsl.compiler.pipeline import compile_model
from bgdsl.runner.simulate import run_variant
from solvers.ode import SolverSettings, integrate

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "models" / "examples"
MODELS = Path(__file__).resolve().parent / "models"
BGDSL = Path(sys.executable).with_name("bgdsl")
G = 9.81
RHO = 1000.0


@functools.cache
def compiled(path: Path, variant: str | None = None):
    return compile_model(path, variant)


@functools.cache
def table(path: Path, variant: str | None = None) -> pd.DataFrame:
    return run_variant(compiled(path, variant), None).table


def col(df: pd.DataFrame, name: str) -> np.ndarray:
    return df[name].to_numpy(dtype=float)


def physical_names(cm) -> list[str]:
    """Names of the physical states (`K.q`, `M.p`): the first ones of the state vector; further
    states (the energy ledger's integrals `R.E`, `R.A`) follow them."""
    return cm.state_names[:len(cm.system.states)]


def physical_rhs(cm, t: float, x: np.ndarray) -> np.ndarray:
    """dx/dt of the physical states at (t, x); the other states are taken from `cm.x0` (the
    physical derivatives do not depend on the ledger's integrals)."""
    n = len(cm.system.states)
    full = cm.x0.copy()
    full[:n] = x
    return np.asarray(cm.rhs(t, full), dtype=float)[:n]


# ====================================================================== 1. RC charging

RC_V, RC_R, RC_C = 10.0, 100.0, 1e-3
RC_TAU = RC_R * RC_C


def rc_charge(t: np.ndarray) -> np.ndarray:
    return RC_C * RC_V * (1.0 - np.exp(-t / RC_TAU))


def test_rc_charging_matches_closed_form_on_the_whole_grid():
    df = table(EXAMPLES / "rc.bg")
    t = col(df, "time")
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0, abs=1e-15) and len(t) == 1001
    q_ref = rc_charge(t)
    i_ref = RC_V / RC_R * np.exp(-t / RC_TAU)
    scale_q, scale_i = RC_C * RC_V, RC_V / RC_R
    # Radau with rtol=1e-10, atol=1e-13 (q ~ 1e-2 C): the global error of a stiff-accurate method
    # stays within a few hundred times rtol over 10 time constants; 1e-8 of full scale leaves
    # two orders of margin over the measured ~1e-11 and still catches any wrong constant or sign.
    np.testing.assert_allclose(col(df, "Cp.q"), q_ref, rtol=0, atol=1e-8 * scale_q)
    np.testing.assert_allclose(col(df, "Cp.e"), q_ref / RC_C, rtol=0, atol=1e-8 * RC_V)
    # The current is derived from the same state (i = (V − q/C)/R), so the same relative bound.
    np.testing.assert_allclose(col(df, "Rs.f"), i_ref, rtol=0, atol=1e-8 * scale_i)
    np.testing.assert_allclose(col(df, "i.f"), i_ref, rtol=0, atol=1e-8 * scale_i)
    np.testing.assert_allclose(col(df, "Cp.f"), i_ref, rtol=0, atol=1e-8 * scale_i)
    # The source effort is a constant: exact (floating-point) equality is expected.
    np.testing.assert_array_equal(col(df, "U.e"), RC_V)
    # Power bookkeeping: the source supplies (U.P < 0), the resistor dissipates R·i², and the three
    # powers balance; exact algebra on the table's own columns, so 1e-12 of the peak power V²/R.
    p_scale = RC_V**2 / RC_R
    np.testing.assert_allclose(col(df, "U.P"), -RC_V * i_ref, rtol=0, atol=1e-8 * p_scale)
    np.testing.assert_allclose(col(df, "Rs.P"), RC_R * i_ref**2, rtol=0, atol=1e-8 * p_scale)
    np.testing.assert_allclose(col(df, "U.P") + col(df, "Rs.P") + col(df, "Cp.P"), 0.0, atol=1e-12 * p_scale)


def test_rc_error_falls_as_rtol_tightens():
    cm = compiled(EXAMPLES / "rc.bg")
    errors = []
    for rtol in (1e-4, 1e-6, 1e-8, 1e-10):
        run = run_variant(cm, None, {"rtol": rtol, "atol": rtol * 1e-5})  # atol: rtol of q ≈ 1e-2 C
        assert run.ok
        t = run.table["time"].to_numpy()
        errors.append(np.max(np.abs(run.table["Cp.q"].to_numpy() - rc_charge(t))) / (RC_C * RC_V))
    # Each 100× tighter rtol must cut the error by at least 10× (Radau's error is ~proportional to
    # rtol; 10× allows for the controller's non-monotone behaviour), and the error must stay
    # within 1000·rtol (a solver that ignored rtol, or a wrong model, would fail both).
    for loose, tight in zip(errors, errors[1:]):
        assert tight < loose / 10, errors
    for rtol, err in zip((1e-4, 1e-6, 1e-8, 1e-10), errors):
        assert err < 1000 * rtol, (rtol, err)


# ====================================================================== 2. mass-spring-damper

def test_free_mass_spring_damper_matches_underdamped_solution():
    m, k, b, x0 = 1.0, 100.0, 2.0, 0.1
    wn = math.sqrt(k / m)
    zeta = b / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta**2)
    df = table(EXAMPLES / "msd.bg")
    t = col(df, "time")
    decay = np.exp(-zeta * wn * t)
    x_ref = x0 * decay * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    v_ref = -x0 * wn**2 / wd * decay * np.sin(wd * t)
    v_max = x0 * wn  # an upper bound of |v|
    # LSODA rtol=1e-9, atol=1e-12 over 8 damped periods: the measured error is ~2.5e-9 of full
    # scale (phase error accumulates); 5e-8 of the amplitude is a 20× margin and still far below
    # what a wrong k, m or b (percent-level frequency/decay changes) would give.
    np.testing.assert_allclose(col(df, "K.q"), x_ref, rtol=0, atol=5e-8 * x0)
    np.testing.assert_allclose(col(df, "x"), x_ref, rtol=0, atol=5e-8 * x0)
    np.testing.assert_allclose(col(df, "M.p"), m * v_ref, rtol=0, atol=5e-8 * m * v_max)
    np.testing.assert_allclose(col(df, "v.f"), v_ref, rtol=0, atol=5e-8 * v_max)
    # Efforts: spring force k·x on K, damper force b·v on D; the mass gets −k·x − b·v.
    f_scale = k * x0
    np.testing.assert_allclose(col(df, "K.e"), k * x_ref, rtol=0, atol=5e-8 * f_scale)
    np.testing.assert_allclose(col(df, "D.e"), b * v_ref, rtol=0, atol=5e-8 * f_scale)
    np.testing.assert_allclose(col(df, "M.e"), -k * x_ref - b * v_ref, rtol=0, atol=5e-8 * f_scale)
    # The damper only ever dissipates: D.P = b·v² ≥ 0 (exactly, it is a product of the same column).
    assert np.all(col(df, "D.P") >= 0)


# ====================================================================== 3. DC motor with gear

DC = dict(U=24.0, R=0.5, L=1.5e-3, k=0.05, Jm=2e-5, n=0.1, Jl=0.01, bl=0.002, ks=800.0, ds=0.2)


def dc_state_matrix() -> tuple[np.ndarray, np.ndarray]:
    """x' = A x + B for x = [La.p (flux), Jm.p, Ks.q (twist angle), Jl.p], from the primitives:
    GY: back-emf e1 = k·ω_m, torque e2 = k·i;  TF: gear output speed f2 = n·ω_m, motor-side torque
    e1 = n·τ (τ = torque in the shaft);  shaft: τ = k_s·θ + d_s·(n·ω_m − ω_l)."""
    p = DC
    i = np.array([1 / p["L"], 0, 0, 0])       # armature current from the state
    wm = np.array([0, 1 / p["Jm"], 0, 0])     # motor speed
    wl = np.array([0, 0, 0, 1 / p["Jl"]])     # load speed
    twist_rate = p["n"] * wm - wl
    tau = p["ks"] * np.array([0, 0, 1, 0]) + p["ds"] * twist_rate
    A = np.vstack([
        -p["R"] * i - p["k"] * wm,     # L di/dt = U − R i − k ω_m
        p["k"] * i - p["n"] * tau,     # J_m dω_m/dt = k i − n τ
        twist_rate,                    # dθ/dt = n ω_m − ω_l
        tau - p["bl"] * wl,            # J_l dω_l/dt = τ − b_l ω_l
    ])
    B = np.array([p["U"], 0.0, 0.0, 0.0])
    return A, B


def dc_steady_state() -> dict[str, float]:
    """By hand: at rest the shaft does not twist, so ω_l = n·ω_m and τ = b_l·ω_l; the motor torque
    balances the reflected load, k·i = n·τ = n²·b_l·ω_m; the armature U = R·i + k·ω_m."""
    p = DC
    w_m = p["U"] * p["k"] / (p["R"] * p["n"] ** 2 * p["bl"] + p["k"] ** 2)
    w_l = p["n"] * w_m
    tau = p["bl"] * w_l
    return {"i": p["n"] * tau / p["k"], "w_m": w_m, "w_l": w_l, "tau": tau, "theta": tau / p["ks"]}


def test_dc_motor_state_matrix_matches_generated_rhs():
    cm = compiled(EXAMPLES / "dc_motor_gear.bg")
    assert physical_names(cm) == ["La.p", "Jm.p", "Ks.q", "Jl.p"]
    A, B = dc_state_matrix()
    # The model is linear: columns of the generated Jacobian are exact differences (unit steps
    # on each state), up to round-off of entries as large as n²·d_s/J_m = 1e6: 1e-9 relative.
    f0 = physical_rhs(cm, 0.0, np.zeros(4))
    np.testing.assert_allclose(f0, B, rtol=1e-12, atol=0)
    J = np.column_stack([physical_rhs(cm, 0.0, np.eye(4)[j]) - f0 for j in range(4)])
    np.testing.assert_allclose(J, A, rtol=1e-9, atol=1e-9 * np.abs(A).max())
    # Eigenvalues of the hand-built matrix against those of the generated one (same tolerance).
    ev_hand = np.sort_complex(np.linalg.eigvals(A))
    ev_gen = np.sort_complex(np.linalg.eigvals(J))
    np.testing.assert_allclose(ev_gen, ev_hand, rtol=1e-7)
    assert np.all(ev_hand.real < 0)  # a stable drive with losses


def test_dc_motor_transient_matches_matrix_exponential():
    df = table(EXAMPLES / "dc_motor_gear.bg")
    t = col(df, "time")
    A, B = dc_state_matrix()
    x_ss = np.linalg.solve(A, -B)
    # x(t) = x_ss + e^{A t} (x0 − x0_ss), x0 = 0; e^{A t} on the grid by repeated multiplication of
    # the exact one-step propagator (the grid is uniform), checked against a direct expm at t_end.
    dt = t[1] - t[0]
    assert np.allclose(np.diff(t), dt, rtol=1e-9)
    step = scipy.linalg.expm(A * dt)
    dev = np.empty((len(t), 4))
    dev[0] = -x_ss
    for j in range(1, len(t)):
        dev[j] = step @ dev[j - 1]
    np.testing.assert_allclose(dev[-1], scipy.linalg.expm(A * t[-1]) @ -x_ss, rtol=1e-8,
                               atol=1e-12 * np.abs(x_ss).max())
    x_ref = x_ss + dev
    names = ["La.p", "Jm.p", "Ks.q", "Jl.p"]
    # LSODA rtol=1e-8 on a stiff 4-state system (shaft mode ~6e4 rad/s next to a ~5 s mechanical
    # mode): global errors of a few hundred rtol are normal; 1e-6 of each state's full scale
    # leaves margin and is far below a wrong ratio or sign (which changes states by O(1)).
    for j, name in enumerate(names):
        scale = np.abs(x_ref[:, j]).max()
        np.testing.assert_allclose(col(df, name), x_ref[:, j], rtol=0, atol=1e-6 * scale, err_msg=name)
    p = DC
    np.testing.assert_allclose(col(df, "i.f"), x_ref[:, 0] / p["L"], rtol=0,
                               atol=1e-6 * np.abs(x_ref[:, 0] / p["L"]).max())
    w_l = x_ref[:, 3] / p["Jl"]
    np.testing.assert_allclose(col(df, "speed_rpm"), w_l * 60 / (2 * np.pi), rtol=0,
                               atol=1e-6 * np.abs(w_l).max() * 60 / (2 * np.pi))


def test_dc_motor_reaches_the_hand_derived_steady_state():
    p = DC
    ss = dc_steady_state()
    A, B = dc_state_matrix()
    x_ss = np.linalg.solve(A, -B)
    # Hand formula and the linear algebra agree to round-off.
    np.testing.assert_allclose(x_ss, [p["L"] * ss["i"], p["Jm"] * ss["w_m"], ss["theta"], p["Jl"] * ss["w_l"]],
                               rtol=1e-10)
    slowest = -max(np.linalg.eigvals(A).real)
    t_end = 25.0 / slowest  # 25 slowest time constants: the transient is below e^-25 ≈ 1e-11
    cm = compiled(EXAMPLES / "dc_motor_gear.bg")
    run = run_variant(cm, None, {"t_end": t_end, "output_step": t_end / 200})
    assert run.ok
    last = run.table.iloc[-1]
    # With the transient at 1e-11, what is left is the solver's rtol=1e-8 (times the usual
    # accumulation): 1e-6 relative.
    assert last["i.f"] == pytest.approx(ss["i"], rel=1e-6)
    assert last["w_m.f"] == pytest.approx(ss["w_m"], rel=1e-6)
    assert last["w_l.f"] == pytest.approx(ss["w_l"], rel=1e-6)
    # The TF convention (f2 = n·f1): the load side turns n times the motor speed.
    assert last["gear.f2"] == pytest.approx(p["n"] * last["gear.f1"], rel=1e-12)
    assert last["Ks.e"] == pytest.approx(ss["tau"], rel=1e-6)
    assert last["emf.e1"] == pytest.approx(p["k"] * ss["w_m"], rel=1e-6)  # back emf k·ω_m
    assert last["emf.e2"] == pytest.approx(p["k"] * ss["i"], rel=1e-6)    # motor torque k·i


def test_rigid_inertias_through_a_transformer_are_merged():
    # T on J1, J2 behind TF(2) (ω2 = 2·ω1): the compiler merges J2 into J1's state, so
    # ω1(t) = T·t/(J1 + 4·J2) and each inertia keeps ½·J·ω² (the merge: tests/test_dependent_storage.py).
    cm = compile_model(MODELS / "rigid_inertias.bg")
    assert cm.causal.derivative == ("J2",) and [d.code for d in cm.warnings] == ["NC001"]
    df = run_variant(cm, None).table
    t = df["time"].to_numpy()
    np.testing.assert_allclose(df["J1.f"], 1.0 * t / (0.1 + 4 * 0.2), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(df["J2.f"], 2 * df["J1.f"], rtol=1e-12)


# ====================================================================== 4. modulated elements

def test_mtf_with_signal_ratio_between_flow_source_and_damper():
    F0, b = 0.2, 5.0
    df = table(MODELS / "mtf_signal.bg")
    t = col(df, "time")
    r = 1 + 0.5 * np.sin(2 * np.pi * t)
    # No states: every column is the algebra of the outputs at the exact grid time, so only
    # round-off separates it from the reference: 1e-12 relative.
    np.testing.assert_allclose(col(df, "r"), r, rtol=1e-12)
    np.testing.assert_allclose(col(df, "g.f1"), F0, rtol=1e-12)
    np.testing.assert_allclose(col(df, "D.f"), r * F0, rtol=1e-12)          # f2 = r·f1
    np.testing.assert_allclose(col(df, "D.e"), b * r * F0, rtol=1e-12)      # damper force
    np.testing.assert_allclose(col(df, "g.e1"), r * b * r * F0, rtol=1e-12)  # e1 = r·e2
    np.testing.assert_allclose(col(df, "S.e"), b * r**2 * F0, rtol=1e-12)
    # Power: the source supplies b·r²·F0², the (lossless) MTF passes it on, the damper dissipates it.
    P = b * r**2 * F0**2
    np.testing.assert_allclose(col(df, "S.P"), -P, rtol=1e-12)
    np.testing.assert_allclose(col(df, "D.P"), P, rtol=1e-12)
    np.testing.assert_allclose(col(df, "g.P1") + col(df, "g.P2"), 0.0, atol=1e-12 * P.max())


def test_mtf_with_signal_ratio_driving_a_compliance():
    F0, b, c = 0.2, 5.0, 0.04
    tau, w = c * b, 2 * np.pi
    df = table(MODELS / "mtf_state.bg")
    t = col(df, "time")
    # q' + q/τ = F0 + (F0/2)·sin(ω t), q(0) = 0
    a = 0.5 * F0
    den = 1 / tau**2 + w**2
    q_ref = (F0 * tau * (1 - np.exp(-t / tau))
             + a * (np.sin(w * t) / tau - w * np.cos(w * t)) / den + a * w / den * np.exp(-t / tau))
    scale = np.abs(q_ref).max()
    # LSODA rtol=1e-10: 1e-7 of full scale is a 1000× margin on rtol for the global error.
    np.testing.assert_allclose(col(df, "K.q"), q_ref, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(col(df, "D.f"), q_ref / (c * b), rtol=0, atol=1e-7 * scale / (c * b))
    r = 1 + 0.5 * np.sin(w * t)
    np.testing.assert_allclose(col(df, "g.e1"), r * q_ref / c, rtol=0, atol=1e-7 * (1.5 * scale / c))
    np.testing.assert_allclose(col(df, "g.f2"), r * F0, rtol=1e-12)  # algebraic: round-off only


def rl_current(t: np.ndarray, U0=5.0, w=100.0, R=2.0, L=0.01) -> np.ndarray:
    wl = w * L
    return U0 / (R**2 + wl**2) * (R * np.sin(w * t) - wl * np.cos(w * t) + wl * np.exp(-R * t / L))


def test_mse_of_time_drives_series_rl():
    df = table(MODELS / "rl_mse.bg")
    t = col(df, "time")
    i_ref = rl_current(t)
    scale = np.abs(i_ref).max()
    # LSODA rtol=1e-10, atol=1e-13 (flux ~1e-4 V·s) over 3 periods: 1e-7 of full scale.
    np.testing.assert_allclose(col(df, "L.f"), i_ref, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(col(df, "L.p"), 0.01 * i_ref, rtol=0, atol=1e-7 * 0.01 * scale)
    np.testing.assert_allclose(col(df, "U.e"), 5.0 * np.sin(100.0 * t), rtol=1e-12, atol=1e-12)


# ====================================================================== 5. two tanks

TT = dict(A1=0.5, A2=0.3, Q=2e-3, k=4e-5, h0=0.1)
TT_C1 = TT["A1"] / (RHO * G)
TT_C2 = TT["A2"] / (RHO * G)


def two_tank_rhs(t, V):
    p1, p2 = V[0] / TT_C1, V[1] / TT_C2
    dp = p1 - p2
    q12 = TT["k"] * np.sign(dp) * np.sqrt(abs(dp))
    q2 = TT["k"] * np.sign(p2) * np.sqrt(abs(p2))
    return np.array([TT["Q"] - q12, q12 - q2])


def two_tank_steady() -> tuple[float, float]:
    """Q = k·sqrt(ρ g h2) through the last orifice and Q = k·sqrt(ρ g (h1 − h2)) through the first."""
    dp = (TT["Q"] / TT["k"]) ** 2
    return 2 * dp / (RHO * G), dp / (RHO * G)


def two_tank_jacobian() -> np.ndarray:
    """d(V1', V2')/d(V1, V2) at the steady state: dQ/dp = k/(2·sqrt(p)) for each orifice."""
    dp = (TT["Q"] / TT["k"]) ** 2
    g12 = g2 = TT["k"] / (2 * math.sqrt(dp))  # both orifices see the same pressure drop
    return np.array([[-g12 / TT_C1, g12 / TT_C2],
                     [g12 / TT_C1, -(g12 + g2) / TT_C2]])


def test_two_tank_levels_at_t_end_are_the_steady_state():
    h1, h2 = two_tank_steady()
    df = table(EXAMPLES / "two_tank.bg")
    last = df.iloc[-1]
    assert last["time"] == pytest.approx(3000.0)
    # The slowest linearised mode has τ ≈ 300 s, so t_end = 3000 s is ~10 τ: the remaining
    # transient is ≈ e^-10·(initial deviation ~0.8 of the level) ≈ 4e-5 of the level; 2e-4
    # relative allows for the nonlinear start while excluding any wrong orifice law (a sign or a
    # factor of 2 moves the levels by O(1)).
    tau_slow = -1 / max(np.linalg.eigvals(two_tank_jacobian()).real)
    assert 250 < tau_slow < 350
    assert last["h1"] == pytest.approx(h1, rel=2e-4)
    assert last["h2"] == pytest.approx(h2, rel=2e-4)
    assert last["p1.e"] == pytest.approx(RHO * G * h1, rel=2e-4)
    assert last["O2.f"] == pytest.approx(TT["Q"], rel=2e-4)


def test_two_tank_long_run_settles_to_the_analytic_levels():
    h1, h2 = two_tank_steady()
    cm = compiled(EXAMPLES / "two_tank.bg")
    run = run_variant(cm, None, {"t_end": 2e4, "output_step": 100.0})
    assert run.ok
    last = run.table.iloc[-1]
    # 2e4 s ≈ 67 τ_slow: the transient is gone (e^-67), what is left is the solver's rtol=1e-8.
    assert last["h1"] == pytest.approx(h1, rel=1e-7)
    assert last["h2"] == pytest.approx(h2, rel=1e-7)


def test_two_tank_trajectory_matches_hand_written_nonlinear_ode():
    df = table(EXAMPLES / "two_tank.bg")
    t = col(df, "time")
    x0 = [TT["A1"] * TT["h0"], TT["A2"] * TT["h0"]]
    ref = solve_ivp(two_tank_rhs, (0, t[-1]), x0, method="Radau", t_eval=t, rtol=1e-12, atol=1e-15)
    assert ref.success
    # The model runs LSODA at rtol=1e-8, the reference Radau at 1e-12: 1e-6 relative (the brief's
    # bound) is 100× the model's rtol, room for the accumulated global error over 10 τ.
    np.testing.assert_allclose(col(df, "T1.q"), ref.y[0], rtol=1e-6)
    np.testing.assert_allclose(col(df, "T2.q"), ref.y[1], rtol=1e-6)


def test_two_tank_small_perturbation_decays_with_the_linearised_eigenvalue():
    cm = compiled(EXAMPLES / "two_tank.bg")
    h1, h2 = two_tank_steady()
    V_ss = np.array([TT["A1"] * h1, TT["A2"] * h2])
    J = two_tank_jacobian()
    lam, vec = np.linalg.eig(J)
    slow = int(np.argmax(lam.real))
    v = np.real(vec[:, slow])
    delta = 1e-4 * V_ss.max()
    assert physical_names(cm) == ["T1.q", "T2.q"]
    y0 = cm.x0.copy()
    y0[:2] = V_ss + delta * v / np.abs(v).max()
    # Along the slow eigenvector only the slow mode is excited: the deviation decays as e^{λ t}.
    # (Only the tank volumes carry the tight atol; extra states, if any, get a loose one.)
    atol = np.full(len(y0), 1e-6)
    atol[:2] = 1e-16
    settings = SolverSettings(method="LSODA", rtol=1e-11, atol=tuple(atol), t_end=1500.0, output_step=5.0)
    res = integrate(cm.rhs, y0, settings)
    assert res.ok
    dev = res.y[:2] - V_ss[:, None]
    proj = v @ dev / (v @ v)
    fit = np.polyfit(res.t, np.log(np.abs(proj)), 1)[0]
    # The perturbation is 1e-4 of the level, so the nonlinear (sqrt) correction to the decay rate
    # is at most O(1e-4) (measured: 4e-6); 1e-4 relative bounds that, and the fast eigenvalue is
    # ~10× away, so a wrong Jacobian (orifice law, capacities) could not pass.
    assert fit == pytest.approx(lam[slow].real, rel=1e-4)


# ====================================================================== 6. generated RHS = hand-written RHS

def rhs_msd(t, s):
    m, k, b = 1.0, 100.0, 2.0
    v = s["M.p"] / m
    return {"M.p": [-k * s["K.q"], -b * v], "K.q": [v]}


def rhs_rc(t, s):
    return {"Cp.q": [RC_V / RC_R, -s["Cp.q"] / (RC_C * RC_R)]}  # i = (V − q/C)/R


def rhs_rlc(t, s):
    V, R, L, C = 12.0, 10.0, 50e-3, 100e-6
    i = s["L.p"] / L
    return {"L.p": [V, -R * i, -s["Cp.q"] / C], "Cp.q": [i]}


def rhs_dc(t, s):
    p = DC
    i, wm, wl = s["La.p"] / p["L"], s["Jm.p"] / p["Jm"], s["Jl.p"] / p["Jl"]
    tau_terms = [p["ks"] * s["Ks.q"], p["ds"] * p["n"] * wm, -p["ds"] * wl]
    return {"La.p": [p["U"], -p["R"] * i, -p["k"] * wm],
            "Jm.p": [p["k"] * i] + [-p["n"] * x for x in tau_terms],
            "Ks.q": [p["n"] * wm, -wl],
            "Jl.p": [*tau_terms, -p["bl"] * wl]}


def rhs_two_tank(t, s):
    d = two_tank_rhs(t, [s["T1.q"], s["T2.q"]])
    p1, p2 = s["T1.q"] / TT_C1, s["T2.q"] / TT_C2
    q12 = TT["k"] * math.sqrt(abs(p1 - p2))
    q2 = TT["k"] * math.sqrt(abs(p2))
    # terms only for the scale of the comparison; the value is two_tank_rhs's
    return {"T1.q": [d[0]], "T2.q": [d[1]], "_scale": [TT["Q"] + q12 + q2]}


RHS_CASES = {
    "msd": (EXAMPLES / "msd.bg", rhs_msd, {"M.p": 1.0, "K.q": 0.2}),
    "rc": (EXAMPLES / "rc.bg", rhs_rc, {"Cp.q": 0.02}),
    "rlc": (EXAMPLES / "rlc.bg", rhs_rlc, {"L.p": 0.05, "Cp.q": 2e-3}),
    "dc_motor_gear": (EXAMPLES / "dc_motor_gear.bg", rhs_dc,
                      {"La.p": 0.1, "Jm.p": 5e-3, "Ks.q": 1e-3, "Jl.p": 2.0}),
    "two_tank": (EXAMPLES / "two_tank.bg", rhs_two_tank, {"T1.q": 0.5, "T2.q": 0.3}),
}


@pytest.mark.parametrize("name", sorted(RHS_CASES))
def test_generated_rhs_equals_hand_written_rhs(name):
    path, hand, ranges = RHS_CASES[name]
    cm = compiled(path)
    names = physical_names(cm)
    assert sorted(names) == sorted(ranges)
    rng = np.random.default_rng(20240611)
    for _ in range(100):
        t = float(rng.uniform(0, 10))
        # states of both signs (two_tank: a reversed orifice flow exercises sign() and abs())
        x = np.array([rng.uniform(-1, 1) * ranges[n] for n in names])
        s = dict(zip(names, x))
        terms = hand(t, s)
        got = physical_rhs(cm, t, x)
        for j, n in enumerate(names):
            want = sum(terms[n])
            scale = sum(abs(v) for v in terms[n]) + sum(terms.get("_scale", [0.0]))
            # Same equations, different association of the floating-point operations: the two
            # agree to a few ulp of the largest term; 1e-12 relative to that scale (a cancelling
            # sum can have a tiny result, so relative to the result alone would be meaningless).
            assert abs(got[j] - want) <= 1e-12 * scale, (name, n, t, x, got[j], want)


# ====================================================================== 7. energy in a lossless LC

def test_lossless_lc_conserves_stored_energy():
    L, C, q0 = 50e-3, 100e-6, 1e-3
    df = table(MODELS / "lc.bg")
    q, p = col(df, "Cp.q"), col(df, "L.p")
    E = 0.5 * q**2 / C + 0.5 * p**2 / L
    E0 = 0.5 * q0**2 / C
    # DOP853 at rtol=1e-12 over ~35 periods: the energy drift of an 8th-order method at that
    # tolerance is ~1e-11; 1e-8 relative (the brief's bound) is a comfortable margin.
    np.testing.assert_allclose(E, E0, rtol=1e-8)
    # And the oscillation itself: q = q0·cos(ω t), ω = 1/sqrt(L C); phase error ∝ rtol·ω·t ≈ 1e-9.
    t = col(df, "time")
    w = 1 / math.sqrt(L * C)
    np.testing.assert_allclose(q, q0 * np.cos(w * t), rtol=0, atol=1e-8 * q0)
    # No losses: the element powers cancel exactly (they are ±e·f of the same variables).
    np.testing.assert_allclose(col(df, "L.P") + col(df, "Cp.P"), 0.0, atol=1e-12 * E0 * w)


# ====================================================================== 8. command line

CLI_RUNS = {  # name → bgdsl arguments; OUT is replaced by the run's own output directory
    "rc": ("run", EXAMPLES / "rc.bg", "-o", "OUT"),
    "variant": ("run", MODELS / "rl_mse.bg", "--variant", "slow", "-o", "OUT"),
    "blowup": ("run", MODELS / "blowup.bg", "-o", "OUT"),
    "sqrt_nan": ("run", MODELS / "sqrt_nan.bg", "-o", "OUT"),
    "model_error": ("run", Path(__file__).resolve().parent / "cases" / "causality" / "derivative_c_on_source.bg",
                    "-o", "OUT"),
}


@pytest.fixture(scope="module")
def cli(tmp_path_factory) -> dict[str, tuple[subprocess.CompletedProcess[str], Path]]:
    """Every CLI run of this file, started at once (each pays the interpreter's start-up, ~1 s),
    as the installed console script in a subprocess; name → (completed process, output dir)."""
    env = {k: v for k, v in os.environ.items() if k != "NO_COLOR"}
    procs = {}
    for name, args in CLI_RUNS.items():
        root = tmp_path_factory.mktemp(f"cli_{name}")
        out = root / "out"
        argv = [str(BGDSL), *(str(out) if a == "OUT" else str(a) for a in args)]
        procs[name] = (subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                        cwd=root, env=env), argv, out)
    done = {}
    for name, (proc, argv, out) in procs.items():
        stdout, stderr = proc.communicate(timeout=120)
        done[name] = (subprocess.CompletedProcess(argv, proc.returncode, stdout, stderr), out)
    return done


def read_result(directory: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    return pd.read_csv(directory / "timeseries.csv"), pd.read_csv(directory / "columns.csv")


def test_cli_run_writes_timeseries_matching_columns_and_grid(cli):
    proc, out = cli["rc"]
    assert proc.returncode == 0, proc.stderr
    ts, cols = read_result(out / "rc" / "default")
    assert list(ts.columns) == list(cols["column"])
    assert cols.set_index("column").loc["time", "unit"] == "s"
    t = ts["time"].to_numpy()
    # simulate { t_end = 1 s, output_step = 1 ms }: 1001 points, spacing 1 ms; the CSV holds 12
    # significant digits, so 1e-12 absolute is the write precision.
    assert len(t) == 1001
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=0, atol=1e-12)
    # The written values are the analytic charge to the model's accuracy (as in the RC test,
    # plus the 12-digit CSV rounding).
    np.testing.assert_allclose(ts["Cp.q"], rc_charge(t), rtol=0, atol=1e-8 * RC_C * RC_V)


def test_cli_run_variant_writes_its_own_directory(cli):
    proc, out = cli["variant"]
    assert proc.returncode == 0, proc.stderr
    assert not (out / "rl_mse" / "default").exists()
    ts, cols = read_result(out / "rl_mse" / "slow")
    assert list(ts.columns) == list(cols["column"])
    t = ts["time"].to_numpy()
    # The variant sets L_ = 10·L_: the analytic current with L = 0.1 H, same accuracy as above.
    i_ref = rl_current(t, L=0.1)
    np.testing.assert_allclose(ts["L.f"], i_ref, rtol=0, atol=1e-7 * np.abs(i_ref).max())


def test_cli_finite_time_blowup_exits_3_and_keeps_partial_results(cli):
    proc, out = cli["blowup"]
    assert proc.returncode == 3, (proc.stdout, proc.stderr)
    assert "K.q" in proc.stderr and "Traceback" not in proc.stderr
    ts, cols = read_result(out / "blowup" / "default")
    assert list(ts.columns) == list(cols["column"])
    t = ts["time"].to_numpy()
    # q = 1/sqrt(1 − 2t) is infinite at t = 0.5 s: the grid stops just short of it (a 1 ms grid).
    assert 0.49 < t[-1] < 0.5
    assert np.all(np.isfinite(ts.to_numpy()))
    # Before the singularity the partial results are right: up to t = 0.45 (q ≤ 3.2) the LSODA
    # rtol=1e-8 run is within 1e-6 relative of the closed form.
    ok = t <= 0.45
    np.testing.assert_allclose(ts["K.q"][ok], 1 / np.sqrt(1 - 2 * t[ok]), rtol=1e-6)


def test_cli_nan_from_sqrt_of_negative_exits_3_and_keeps_partial_results(cli):
    proc, out = cli["sqrt_nan"]
    assert proc.returncode == 3, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    ts, cols = read_result(out / "sqrt_nan" / "default")
    assert list(ts.columns) == list(cols["column"])
    t = ts["time"].to_numpy()
    # q' = −1 − sqrt(q), q(0) = 1 empties at t* = ∫0^1 2s/(1+s) ds = 2(1 − ln 2) ≈ 0.6137 s; the
    # failure is bracketed to 1e-6 of the interval, so the 1 ms grid ends within 1 ms before t*.
    t_star = 2 * (1 - math.log(2))
    assert t_star - 1e-3 - 1e-9 <= t[-1] <= t_star
    assert np.all(np.isfinite(ts.to_numpy()))
    assert np.all(ts["T.q"] >= 0)


def test_cli_model_error_exits_1_and_writes_nothing(cli):
    proc, out = cli["model_error"]
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert "EC002" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()
