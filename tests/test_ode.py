"""Tests of solvers.ode against analytic solutions and deliberately broken right-hand sides."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from scipy.integrate import BDF, LSODA, RK45, OdeSolver, Radau

from solvers.ode import (
    METHODS,
    OdeResult,
    SolverFailure,
    SolverSettings,
    integrate,
    output_grid,
    resolve_method,
    state_report,
)

ALL_METHODS = ["RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA"]
IMPLICIT = ["Radau", "BDF", "LSODA"]


def assert_partial_ok(res: OdeResult) -> None:
    """A failed result still holds a consistent, finite prefix of the output."""
    assert res.failure is not None and not res.ok
    assert res.stats.status == -1
    assert res.stats.message == res.failure.message
    assert res.t.ndim == 1 and res.y.shape[1] == res.t.size >= 1
    assert np.all(np.isfinite(res.t)) and np.all(np.isfinite(res.y))
    assert np.all(np.diff(res.t) > 0)
    assert res.t[-1] <= res.failure.t_reached


# --- accuracy against analytic solutions ------------------------------------------------------------


@pytest.mark.parametrize("method", ALL_METHODS)
def test_exponential_decay_every_method(method: str) -> None:
    tau = 0.3
    settings = SolverSettings(method=method, rtol=1e-10, atol=1e-14, t_end=1.0, output_step=1e-2)
    res = integrate(lambda t, y: -y / tau, np.array([1.0]), settings)
    assert res.ok and res.stats.status == 0
    # rtol 1e-8 against exp with rtol=1e-10 settings: the solvers control the *local* error, and the
    # global error of a decaying problem stays within a small multiple of it (measured worst case,
    # BDF: ~4e-9); atol=1e-14 keeps the absolute term from dominating as y falls to exp(-1/0.3).
    np.testing.assert_allclose(res.y[0], np.exp(-res.t / tau), rtol=1e-8, atol=0)
    assert res.stats.n_steps > 0 and res.stats.nfev > 0 and res.stats.wall_time_s >= 0


def test_harmonic_oscillator_energy_drift_dop853() -> None:
    w = 2 * np.pi

    def osc(t: float, y: np.ndarray) -> np.ndarray:
        return np.array([y[1], -w * w * y[0]])

    settings = SolverSettings(method="DOP853", rtol=1e-10, atol=1e-12, t_end=10.0, output_step=0.01)
    res = integrate(osc, np.array([1.0, 0.0]), settings)
    assert res.ok
    energy = 0.5 * (res.y[1] ** 2 + w * w * res.y[0] ** 2)
    # DOP853 is not symplectic, so the energy does drift, but over 10 periods at rtol 1e-10 the
    # relative drift stays ~5e-10 (measured); 1e-8 leaves margin while still catching a wrong method
    # or a coarse interpolation (RK45 dense output at this tolerance would be far worse).
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-8
    # Phase, too: x = cos(wt) to the same order.
    np.testing.assert_allclose(res.y[0], np.cos(w * res.t), atol=1e-8)


# Stiff linear system with eigenvalues -1 (vector [1, 1]) and -1e6 (vector [1, -1]);
# from y0 = [2, 0]: y = e^-t [1, 1] + e^-1e6 t [1, -1].
STIFF_A = np.array([[-500000.5, 499999.5], [499999.5, -500000.5]])


@pytest.mark.parametrize("method", IMPLICIT)
@pytest.mark.parametrize("with_jac", [False, True])
def test_stiff_linear_system(method: str, with_jac: bool) -> None:
    jac_calls = []

    def jac(t: float, y: np.ndarray) -> np.ndarray:
        jac_calls.append(t)
        return STIFF_A

    settings = SolverSettings(method=method, rtol=1e-6, atol=1e-9, t_end=10.0, output_step=0.1)
    res = integrate(lambda t, y: STIFF_A @ y, np.array([2.0, 0.0]), settings, jac=jac if with_jac else None)
    assert res.ok
    # An explicit method would need ~3e6 steps here (stability limit h < 2.8e-6 over 10 s); the
    # implicit ones take ~150–200, so 2000 shows they are really treating the problem as stiff.
    assert res.stats.n_steps < 2000
    fast = np.exp(-1e6 * res.t)
    exact = np.vstack([np.exp(-res.t) + fast, np.exp(-res.t) - fast])
    # atol 1e-5 on an O(1) solution with rtol=1e-6: the global error is a few times the local
    # tolerance (measured ≤ 2.5e-6, BDF).
    np.testing.assert_allclose(res.y, exact, atol=1e-5, rtol=0)
    if with_jac:
        assert jac_calls, "the Jacobian must reach the implicit method"
        assert res.stats.njev >= 1


def test_jac_not_passed_to_explicit_method() -> None:
    # RK45 takes no Jacobian; handing one over would only make scipy warn about an extraneous argument.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = integrate(
            lambda t, y: -y, np.array([1.0]), SolverSettings(method="RK45"), jac=lambda t, y: -np.eye(1)
        )
    assert res.ok


# --- output grid -------------------------------------------------------------------------------------


def test_output_grid_dividing_step() -> None:
    res = integrate(lambda t, y: -y, np.array([1.0]), SolverSettings(t_end=1.0, output_step=1e-3))
    assert res.ok
    assert res.t.size == 1001 and res.y.shape == (1, 1001)
    assert res.t[0] == 0.0 and res.t[-1] == 1.0  # exactly, not 0.9999999999
    np.testing.assert_allclose(np.diff(res.t), 1e-3, rtol=1e-9)
    # The grid comes from dense output, not from forcing the solver onto it: far fewer steps than
    # points (LSODA needs ~20 here).
    assert res.stats.n_steps < 200
    # Interpolated values are as accurate as the steps (rtol 1e-6 settings → 1e-5 slack).
    np.testing.assert_allclose(res.y[0], np.exp(-res.t), rtol=1e-5)


def test_output_grid_non_dividing_step() -> None:
    res = integrate(lambda t, y: -y, np.array([1.0]), SolverSettings(t_end=1.0, output_step=0.3))
    np.testing.assert_allclose(res.t, [0.0, 0.3, 0.6, 0.9, 1.0], rtol=0, atol=1e-15)
    assert res.t[-1] == 1.0


def test_output_grid_round_off() -> None:
    # (0.7 - 0.1) / 0.2 = 2.9999999999999996 in floating point: still 3 intervals, not 2 + a sliver.
    grid = output_grid(0.1, 0.7, 0.2)
    assert grid.size == 4 and grid[-1] == 0.7
    # A step longer than the interval: just the two ends.
    np.testing.assert_array_equal(output_grid(0.0, 1.0, 5.0), [0.0, 1.0])
    # Just above an integer ratio but not within 1e-9: the regular points plus t_end.
    grid = output_grid(0.0, 1.0 + 1e-6, 0.25)
    assert grid.size == 6 and grid[-1] == 1.0 + 1e-6 and grid[-2] == 1.0


def test_solver_steps_without_grid_and_max_step_honoured() -> None:
    settings = SolverSettings(method="RK45", t_end=1.0, max_step=0.01)
    res = integrate(lambda t, y: -y, np.array([1.0]), settings)
    assert res.ok
    assert res.t[0] == 0.0 and res.t[-1] == 1.0
    assert res.t.size == res.stats.n_steps + 1  # t_start plus one point per accepted step
    assert np.max(np.diff(res.t)) <= 0.01 * (1 + 1e-12)


# --- failures ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ALL_METHODS)
def test_rhs_nan_after_half(method: str) -> None:
    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        f = -y
        if t > 0.5:
            f[1] = np.nan
        return f

    names = ["p[M1]", "q[K1]", "p[M2]"]
    settings = SolverSettings(method=method, output_step=0.01)
    res = integrate(rhs, np.array([1.0, 2.0, 3.0]), settings, state_names=names)
    assert_partial_ok(res)
    failure = res.failure
    assert failure is not None
    assert failure.reason == "non-finite rhs"
    # The last good step is before the bad region, and the restart-and-halve bracketing brings it
    # to within 1e-6 of the interval of it (0.4 is the brief's bound; we do much better).
    assert 0.4 <= failure.t_reached <= 0.5
    assert failure.t_reached > 0.5 - 1e-5
    assert failure.bad_states == (1,)
    # Partial output: every grid point up to the last good step, with correct values.
    assert res.t[-1] == pytest.approx(0.49)
    np.testing.assert_allclose(res.y, np.outer([1, 2, 3], np.exp(-res.t)), rtol=1e-4)
    report = state_report(failure, names)
    assert "q[K1]" in report and "p[M1]" not in report and "after t = 0.4999" in report


def test_trial_point_nan_that_does_not_recur_is_stepped_around() -> None:
    # Models an overshooting trial point (e.g. sqrt of a state pushed below zero by a big step): the
    # rhs is bad once, the restart from the last good point with a smaller step gets past it.
    bad_once = [True]

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        if t > 0.3 and bad_once[0]:
            bad_once[0] = False
            return np.array([np.nan])
        return -y

    res = integrate(rhs, np.array([1.0]), SolverSettings(method="RK45", rtol=1e-8, output_step=0.1))
    assert res.ok and res.t[-1] == 1.0
    np.testing.assert_allclose(res.y[0], np.exp(-res.t), rtol=1e-6)  # restart costs no accuracy


def test_rhs_raises() -> None:
    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        rate = 1.0 / (0.0 if t > 0.5 else 1.0)  # Python floats: ZeroDivisionError (numpy gives inf)
        return -rate * y

    res = integrate(rhs, np.array([1.0]), SolverSettings(method="RK45", output_step=0.1))
    assert_partial_ok(res)
    assert res.failure is not None
    assert "ZeroDivisionError" in res.failure.reason
    assert 0.4 <= res.failure.t_reached <= 0.5
    assert res.failure.bad_states == ()


def test_rhs_raises_at_start() -> None:
    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        raise ValueError("broken model")

    res = integrate(rhs, np.array([1.0, 2.0]), SolverSettings(output_step=0.1))
    assert_partial_ok(res)
    assert res.failure is not None
    assert res.failure.t_reached == 0.0 and res.failure.reason == "rhs raised ValueError: broken model"
    np.testing.assert_array_equal(res.t, [0.0])
    np.testing.assert_array_equal(res.y, [[1.0], [2.0]])


@pytest.mark.parametrize("method", ["RK45", "LSODA", "Radau"])
def test_finite_time_blow_up(method: str) -> None:
    # y' = y^2, y(0) = 1  →  y = 1 / (1 - t), singular at t = 1.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # y**2 overflowing is the point of the test
        res = integrate(lambda t, y: y**2, np.array([1.0]), SolverSettings(method=method, t_end=2.0))
    assert_partial_ok(res)
    failure = res.failure
    assert failure is not None
    assert failure.reason in ("step size too small", "non-finite rhs", "non-finite state")
    # It stops at the singularity, not at t_end. The computed solution lags the exact one by about
    # rtol, so the methods get a few 1e-7 *past* t = 1 before the step size collapses (RK45 ~3e-7,
    # Radau ~1e-8); 1e-5 bounds that without allowing a run past the singularity.
    assert 0.99 < failure.t_reached < 1.0 + 1e-5
    assert failure.bad_states == (0,)
    assert res.y[0, -1] > 1e6  # it did blow up
    before = res.t < 0.99
    np.testing.assert_allclose(res.y[0, before], 1 / (1 - res.t[before]), rtol=1e-3)


def test_keyboard_interrupt_returns_partial_result() -> None:
    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        if t > 0.5:
            raise KeyboardInterrupt
        return -y

    res = integrate(rhs, np.array([1.0]), SolverSettings(method="RK45", output_step=0.1))
    assert_partial_ok(res)
    assert res.failure is not None and res.failure.reason == "interrupted"
    assert res.failure.t_reached <= 0.5 and res.t[-1] >= 0.1


def test_state_report_without_names_and_without_bad_states() -> None:
    failure = SolverFailure(t_reached=0.123, message="m", bad_states=(0, 2), reason="non-finite state")
    assert state_report(failure) == "states went non-finite after t = 0.123 s: y[0], y[2]"
    assert state_report(failure, ["p[M2]", "x", "q[K1]"]).endswith(": p[M2], q[K1]")
    quiet = dataclasses.replace(failure, bad_states=(), reason="interrupted")
    assert state_report(quiet) == "integration stopped at t = 0.123 s: interrupted"


# --- settings and method lookup --------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"t_start": 1.0, "t_end": 1.0},
        {"t_start": 2.0, "t_end": 1.0},
        {"output_step": 0.0},
        {"output_step": -0.1},
        {"rtol": 0.0},
        {"atol": -1e-9},
        {"atol": [1e-9, -1.0]},
        {"max_step": 0.0},
        {"first_step": 0.0},
    ],
)
def test_invalid_settings(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        SolverSettings(**kwargs)


def test_unknown_method_lists_valid_names() -> None:
    with pytest.raises(ValueError, match="unknown ODE method") as info:
        SolverSettings(method="Euler")
    for name in ALL_METHODS:
        assert name in str(info.value)
    with pytest.raises(ValueError):
        SolverSettings(method=dict)  # a class, but not an OdeSolver


def test_method_lookup_case_insensitive_and_accepts_class() -> None:
    assert resolve_method("rk45") is RK45
    assert resolve_method("Bdf") is BDF
    assert resolve_method("lsoda") is LSODA
    assert SolverSettings(method="RADAU").solver_class is Radau
    assert set(METHODS) == {m.lower() for m in ALL_METHODS}
    assert all(issubclass(cls, OdeSolver) for cls in METHODS.values())

    class MyRK45(RK45):  # a new method is just an OdeSolver subclass
        pass

    res = integrate(lambda t, y: -y, np.array([1.0]), SolverSettings(method=MyRK45, output_step=0.5))
    assert res.ok and res.y[0, -1] == pytest.approx(np.exp(-1.0), rel=1e-5)


def test_settings_hashable_with_atol_sequence_and_usage_errors() -> None:
    s = SolverSettings(atol=[1e-9, 1e-8])
    assert s.atol == (1e-9, 1e-8)
    hash(s)
    with pytest.raises(ValueError, match="atol"):
        integrate(lambda t, y: -y, np.array([1.0, 2.0, 3.0]), s)
    with pytest.raises(ValueError, match="state names"):
        integrate(lambda t, y: -y, np.array([1.0]), SolverSettings(), state_names=["a", "b"])
    with pytest.raises(ValueError, match="not finite"):
        integrate(lambda t, y: -y, np.array([np.nan]), SolverSettings())


def test_y0_not_modified() -> None:
    y0 = np.array([1.0, 2.0])
    integrate(lambda t, y: -y, y0, SolverSettings(method="RK45"))
    np.testing.assert_array_equal(y0, [1.0, 2.0])
