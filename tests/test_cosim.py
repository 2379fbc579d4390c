"""Tests of solvers.cosim: the master on the LIM two-mass oscillator (the linear oscillator of
fgonzalezLIM/cosim-benchmarks, doc/linearOscillator.tex, case 0) and
deliberately broken units.

The benchmark (case 0): m1 = m2 = 1 kg, k1 = 10, kc = 100, k2 = 1000 N/m, x(0) = 0, v(0) = (100, −100)
m/s, with force-displacement (f-s) coupling as in the benchmark's set-up:

    S1 = mass 1 + the coupling spring: states (x1, v1), inputs (x2, v2), output fc = kc·(x1 − x2),
         so S1 has direct feedthrough x2 → fc (v2 → fc too once a coupling damper is there);
    S2 = mass 2 + spring k2: states (x2, v2), input fc, outputs (x2, v2), no feedthrough;
    m1·ẍ1 = −k1·x1 − fc,   m2·ẍ2 = fc − k2·x2;   power bond: effort fc (S1) ⇄ flow v2 (S2).

Both units are `OdeUnit`s integrated by DOP853 at rtol 1e-10, so the errors measured are the
coupling errors. Exact values at t = 1 s (reference): x1 = −4.5384488641, x2 = −3.5774113388.

Run ``pytest tests/test_cosim.py -s`` to see the fitted-order table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from solvers.cosim import (
    AlgebraicLoopError,
    CosimUnit,
    FixedStep,
    InputPoly,
    Master,
    OdeUnit,
    PowerBond,
    UnitStepError,
    VariableStep,
    extrapolate,
    fit_poly,
    interpolate,
)

M1 = M2 = 1.0
K1, KC, K2 = 10.0, 100.0, 1000.0
X0 = (0.0, 0.0, 100.0, -100.0)  # x1, x2, v1, v2
EXACT_X1, EXACT_X2 = -4.5384488641, -3.5774113388  # at t = 1 s: expm(A·1 s)·z0, the analytic solution
E0 = 0.5 * (M1 * X0[2] ** 2 + M2 * X0[3] ** 2)  # 10 000 J, all kinetic at t = 0
CONNECTIONS = ["S1.fc -> S2.fc", "S2.x2 -> S1.x2", "S2.v2 -> S1.v2"]
BOND = PowerBond(effort=("S1", "fc"), flow=("S2", "v2"), name="coupling")


def lim_units(c1: float = 0.0, c2: float = 0.0) -> tuple[OdeUnit, OdeUnit]:
    """S1 and S2 of the f-s coupled oscillator; c1, c2 add dampers to ground (0: LIM case 0)."""

    def f1(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        fc = KC * (x[0] - u[0])
        return np.array([x[1], (-K1 * x[0] - c1 * x[1] - fc) / M1])

    def g1(t: float, x: np.ndarray, u: np.ndarray) -> list[float]:
        return [KC * (x[0] - u[0]), x[0]]  # fc, and x1 for the error measurement

    def f2(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array([x[1], (u[0] - K2 * x[0] - c2 * x[1]) / M2])

    s1 = OdeUnit(
        "S1", f1, [X0[0], X0[2]], inputs=("x2", "v2"), outputs=("fc", "x1"), output_map=g1,
        feedthrough={("x2", "fc")}, state_names=("x1", "v1"),
        energy=lambda t, x, u: {"stored": 0.5 * M1 * x[1] ** 2 + 0.5 * K1 * x[0] ** 2 + 0.5 * KC * (x[0] - u[0]) ** 2},
    )
    s2 = OdeUnit(
        "S2", f2, [X0[1], X0[3]], inputs=("fc",), outputs=("x2", "v2"), state_names=("x2", "v2"),
        energy=lambda t, x, u: {"stored": 0.5 * M2 * x[1] ** 2 + 0.5 * K2 * x[0] ** 2},
    )
    return s1, s2


def exact(t: np.ndarray, c1: float = 0.0, c2: float = 0.0) -> np.ndarray:
    """Monolithic solution z(t) = e^{At}·z0, z = (x1, x2, v1, v2), shape (4, len(t))."""
    a = np.array(
        [[0, 0, 1, 0], [0, 0, 0, 1], [-(K1 + KC) / M1, KC / M1, -c1 / M1, 0], [KC / M2, -(K2 + KC) / M2, 0, -c2 / M2]]
    )
    w, v = np.linalg.eig(a)
    coef = np.linalg.solve(v, np.array(X0))
    return np.real(v @ (coef[:, None] * np.exp(np.outer(w, np.asarray(t)))))


def run_lim(scheme: str, sequence: Sequence[str] | None, k: int, h: float, startup: str = "ramp"):
    s1, s2 = lim_units()
    master = Master(
        [s1, s2], CONNECTIONS, scheme=scheme, sequence=sequence, extrapolation=k, startup=startup, power_bonds=[BOND]
    )
    return master.run(0.0, 1.0, FixedStep(h))


def fitted_order(h: Sequence[float], err: Sequence[float]) -> float:
    """Slope of log(err) against log(H), least squares."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def test_exact_reference_reproduces_published_values() -> None:
    z = exact(np.array([1.0]))[:, 0]
    assert z[0] == pytest.approx(EXACT_X1, abs=1e-9) and z[1] == pytest.approx(EXACT_X2, abs=1e-9)
    assert z[2] == pytest.approx(-78.2973096423, abs=1e-8) and z[3] == pytest.approx(27.8087202544, abs=1e-8)


# --- convergence order: scheme × extrapolation degree --------------------------------------------

SCHEMES = {"jacobi": ("jacobi", None), "GS S2 first": ("gauss_seidel", ("S2", "S1"))}
# k = 0 and 2 use the brief's step sizes. For k = 1 the error *at t = 1 s* is pre-asymptotic there:
# the H² coefficient of x2(1 s) happens to be small next to the H³ term, so the local orders creep up
# 1.5 → 1.7 → 1.85 → 1.93 → 1.97 as H halves from 1e-2, while the error maximised over [0, 1 s]
# shows 2.00 already at H = 1e-2 (measured). Three step sizes four times smaller fit it cleanly.
STEPS = {0: (1e-2, 5e-3, 2.5e-3, 1.25e-3), 1: (2.5e-3, 1.25e-3, 6.25e-4), 2: (1e-2, 5e-3, 2.5e-3, 1.25e-3)}


@pytest.fixture(scope="module")
def order_table() -> dict[tuple[str, int], dict[str, list[float]]]:
    table: dict[tuple[str, int], dict[str, list[float]]] = {}
    for label, (scheme, seq) in SCHEMES.items():
        for k, steps in STEPS.items():
            rows: dict[str, list[float]] = {"h": [], "e1": [], "e2": [], "emax": [], "dE": [], "dEmax": [], "bal": []}
            for h in steps:
                r = run_lim(scheme, seq, k, h)
                assert r.ok, r.failure
                assert r.t[-1] == 1.0 and np.all(np.diff(r.t) > 0)
                z = exact(r.t)
                bond = r.energy["coupling"]
                rows["h"].append(h)
                rows["e1"].append(abs(r.final("S1.x1") - EXACT_X1))
                rows["e2"].append(abs(r.final("S2.x2") - EXACT_X2))
                rows["emax"].append(float(np.max(np.abs(r.signals["S2.x2"] - z[1]))))
                rows["dE"].append(float(bond.residual[-1]))
                rows["dEmax"].append(float(np.max(np.abs(bond.residual))))
                # S2's own energy changes exactly by the power it receives, ∫ fc_received·v2 dt, which
                # E_B integrates with the trapezoidal rule: the two must agree to O(H²).
                es2 = r.unit_energy["S2"]["stored"]
                rows["bal"].append(abs(bond.e_b[-1] - (es2[-1] - es2[0])))
            table[(label, k)] = rows
    print("\nLIM two-mass oscillator, f-s coupling, error at t = 1 s (fixed H, consistent start):")
    print(
        f"{'scheme':<12} {'k':>2} {'H':>9} {'err x1':>10} {'err x2':>10} {'max err x2':>10} "
        f"{'dE(1s) [J]':>11} {'max|dE| [J]':>11}"
    )
    for (label, k), rows in table.items():
        for i, h in enumerate(rows["h"]):
            print(
                f"{label:<12} {k:>2} {h:>9.3g} {rows['e1'][i]:>10.3e} {rows['e2'][i]:>10.3e} "
                f"{rows['emax'][i]:>10.3e} {rows['dE'][i]:>11.3e} {rows['dEmax'][i]:>11.3e}"
            )
        orders = [fitted_order(rows["h"], rows[key]) for key in ("e1", "e2", "emax")]
        print(
            f"{'':<12} {'':>2} {'order':>9} {orders[0]:>10.2f} {orders[1]:>10.2f} {orders[2]:>10.2f} "
            f"{'':>11} {fitted_order(rows['h'], rows['dEmax']):>11.2f}"
        )
    return table


@pytest.mark.parametrize("label", list(SCHEMES))
@pytest.mark.parametrize("k", [0, 1, 2])
def test_error_falls_with_order_k_plus_1(order_table, label: str, k: int) -> None:
    rows = order_table[(label, k)]
    p1, p2 = fitted_order(rows["h"], rows["e1"]), fitted_order(rows["h"], rows["e2"])
    msg = f"{label} k={k}: fitted orders x1 {p1:.2f}, x2 {p2:.2f} (expected {k + 1} ± 0.3)"
    print(msg)
    assert abs(p1 - (k + 1)) <= 0.3 and abs(p2 - (k + 1)) <= 0.3, msg
    # The error maximised over the communication points converges at k + 1 (1.00-1.02 / 2.00 /
    # 3.00 measured with a warm start at H = 1e-3..1e-4; ±0.05 there).
    # With ZOH our coarser steps are still pre-asymptotic (measured 1.16 Jacobi, 1.05 GS: Jacobi's
    # injected energy grows the error; Jacobi with k = 0 is useless at H = 1e-2), hence
    # the wider bands for k = 0.
    pmax = fitted_order(rows["h"], rows["emax"])
    band = {("jacobi", 0): 0.2, ("GS S2 first", 0): 0.1}.get((label, k), 0.05)
    assert abs(pmax - (k + 1)) <= band, f"{label} k={k}: order of max |x2 error| is {pmax:.2f}"
    for key in ("e1", "e2", "emax"):  # and every halving of H helps
        assert all(b < a for a, b in zip(rows[key], rows[key][1:])), f"{label} k={k}: {key} {rows[key]}"


def test_gauss_seidel_beats_jacobi_with_zoh(order_table) -> None:
    """GS with ZOH is several times (measured 4-6×) more accurate than Jacobi at the same H."""
    j, g = order_table[("jacobi", 0)], order_table[("GS S2 first", 0)]
    ratio = j["emax"][-1] / g["emax"][-1]
    print(f"max |x2 error| at H = {j['h'][-1]}: Jacobi / GS = {ratio:.1f}")
    assert 2.0 < ratio < 12.0


def test_energy_residual_shrinks_with_h(order_table) -> None:
    for (label, k), rows in order_table.items():
        d = rows["dEmax"]
        # max_t |δE(t)| over the run decreases as H halves (the final value alone may cross zero).
        assert all(b < a for a, b in zip(d, d[1:])), f"{label} k={k}: max |dE| {d}"
        assert d[-1] < 0.1 * E0
        # The bookkeeping itself: E_B matches S2's own energy change up to the trapezoid error.
        assert rows["bal"][-1] < 1e-3 * E0, f"{label} k={k}: E_B vs S2 energy {rows['bal']}"
        assert rows["bal"][-1] < rows["bal"][0] or rows["bal"][0] < 1e-9 * E0
    # With quadratic extrapolation the coupling creates almost no energy at H = 1.25 ms (< 1e-3 E0).
    assert abs(order_table[("GS S2 first", 2)]["dE"][-1]) < 1e-3 * E0


def test_naive_start_caps_quadratic_extrapolation_at_order_2() -> None:
    """Lowering the degree on the first two steps without smaller steps puts an O(H²)
    local error into the state, so k = 2 converges at order 2 only; the ramp restores 3.

    Over 1 s the H³ error that grows with time still hides the start-up error at these H (H
    down to 1e-4 is needed to see 2.00); over 0.25 s it is plain (measured 1.90 vs 2.97)."""
    steps = (1e-2, 5e-3, 2.5e-3, 1.25e-3)
    orders = {}
    for startup in ("naive", "ramp"):
        emax = []
        for h in steps:
            s1, s2 = lim_units()
            r = Master([s1, s2], CONNECTIONS, scheme="jacobi", extrapolation=2, startup=startup).run(
                0.0, 0.25, FixedStep(h)
            )
            assert (r.stats.startup_steps == 0) == (startup == "naive")
            emax.append(float(np.max(np.abs(r.signals["S2.x2"] - exact(r.t)[1]))))
        orders[startup] = fitted_order(steps, emax)
    print(f"Jacobi k=2 over 0.25 s, order of max |x2 error|: naive start {orders['naive']:.2f}, "
          f"ramp {orders['ramp']:.2f}")
    assert abs(orders["naive"] - 2.0) <= 0.3
    assert abs(orders["ramp"] - 3.0) <= 0.1


class HeldInputs(CosimUnit):
    """Wraps an `OdeUnit` and holds every input constant over the step, the way a unit that cannot
    take a polynomial would; feedthrough outputs use u(h) (``end_outputs``) or the held value."""

    def __init__(self, inner: OdeUnit, hold: str, end_outputs: bool = True) -> None:
        self.inner, self.hold, self.end_outputs = inner, hold, end_outputs
        self.name, self.inputs, self.outputs = inner.name, inner.inputs, inner.outputs
        self.feedthrough, self.input_hold = inner.feedthrough, hold

    def initialize(self, t0, inputs):
        return self.inner.initialize(t0, inputs)

    def do_step(self, t, h, inputs):
        held = {n: InputPoly(p.mid(h) if self.hold == "mid" else p.start()) for n, p in inputs.items()}
        self.inner.do_step(t, h, held)
        if self.end_outputs:  # outputs with feedthrough evaluated with u(t + h), as the contract asks
            end = self.inner.get_state()
            self.inner.set_state((end[0], end[1], np.array([inputs[n](h) for n in self.inner.inputs]), end[3]))

    def get_outputs(self):
        return self.inner.get_outputs()


def test_input_hold_orders_match_the_contract() -> None:
    """k = 1 (order 2 with polynomials): a mid-step hold keeps order 2, a start hold gives 1, and a
    feedthrough output evaluated with the held mid value instead of u(h) also drops to 1."""
    steps = (1e-2, 5e-3, 2.5e-3)
    cases = {"mid": ("mid", True), "start": ("start", True), "mid, stale feedthrough": ("mid", False)}
    orders = {}
    for label, (hold, end) in cases.items():
        emax = []
        for h in steps:
            s1, s2 = lim_units()
            r = Master([HeldInputs(s1, hold, end), HeldInputs(s2, hold)], CONNECTIONS, scheme="jacobi",
                       extrapolation=1).run(0.0, 0.25, FixedStep(h))
            assert r.ok and r.input_hold == {"S1": hold, "S2": hold}
            emax.append(float(np.max(np.abs(r.signals["S2.x2"] - exact(r.t)[1]))))
        orders[label] = fitted_order(steps, emax)
    print("k=1, order of max |x2 error| by input hold: " + ", ".join(f"{k} {v:.2f}" for k, v in orders.items()))
    assert abs(orders["mid"] - 2.0) <= 0.1
    assert abs(orders["start"] - 1.0) <= 0.15
    assert abs(orders["mid, stale feedthrough"] - 1.0) <= 0.15


# --- variable macro step -------------------------------------------------------------------------

# The undamped oscillator keeps both modes for ever, so its time scale never changes and a controller
# can only equal a well-chosen fixed step (measured: same error at the same number of steps). Damping
# on both masses makes the fast mode die out within ~0.1 s and then everything decay: there the
# controller pays. Absolute tolerances scaled by each signal's size (rtol = 0), since the error is
# judged absolutely.
C1, C2, T_DAMPED = 5.0, 50.0, 2.0


def damped_run(step: FixedStep | VariableStep, k: int = 2):
    s1, s2 = lim_units(C1, C2)
    r = Master([s1, s2], CONNECTIONS, sequence=("S2", "S1"), extrapolation=k).run(0.0, T_DAMPED, step)
    assert r.ok, r.failure
    z = exact(r.t, C1, C2)
    err = max(np.max(np.abs(r.signals["S1.x1"] - z[0])), np.max(np.abs(r.signals["S2.x2"] - z[1])))
    return r, float(err)


def test_variable_step_meets_tolerance_with_fewer_steps_than_fixed() -> None:
    tol = 1e-4
    atol = {"S2.x2": tol * 5, "S2.v2": tol * 100, "S1.fc": tol * 500}
    rv, ev = damped_run(VariableStep(rtol=0.0, atol=atol, h_initial=1e-3))
    n = rv.stats.macro_steps
    after_ramp = slice(rv.stats.startup_steps + 1, None)
    # Every accepted step met the requested tolerance (both units roll back, so the master rejects).
    assert np.all(rv.error[after_ramp] <= 1.0) and rv.stats.forced_accepts == 0
    assert all(rej.error > 1.0 for rej in rv.rejected)
    assert rv.h.max() > 20 * rv.h[after_ramp].min()  # it did adapt: small steps early, large late
    # Fixed steps with 2× and 4× as many steps; interpolate (log-log) the count reaching ev.
    fixed = [damped_run(FixedStep(T_DAMPED / (f * n))) for f in (2, 4)]
    (r2, e2), (r4, e4) = fixed
    n2, n4 = r2.stats.macro_steps, r4.stats.macro_steps
    n_same = math.exp(np.interp(math.log(ev), [math.log(e4), math.log(e2)], [math.log(n4), math.log(n2)]))
    print(
        f"damped oscillator, k=2, tol {tol}: variable step {n} steps (+{rv.stats.rejected_steps} rejected), "
        f"max error {ev:.2e}; fixed {n2} steps: {e2:.2e}, {n4} steps: {e4:.2e}; "
        f"fixed step reaching {ev:.2e} needs ≈ {n_same:.0f} steps"
    )
    assert e2 > ev, "a fixed step with twice the steps should still be less accurate"
    assert n + rv.stats.rejected_steps < n2
    # Tolerance proportionality: ten times tighter gives about ten times smaller error.
    rv2, ev2 = damped_run(VariableStep(rtol=0.0, atol={key: v / 10 for key, v in atol.items()}, h_initial=1e-3))
    print(f"  tol {tol / 10}: {rv2.stats.macro_steps} steps, max error {ev2:.2e} (ratio {ev / ev2:.1f})")
    assert 3.0 < ev / ev2 < 30.0


class NoRollback(CosimUnit):
    """Wraps a unit and hides its rollback (an FMU without get/setFMUstate, say)."""

    def __init__(self, inner: OdeUnit) -> None:
        self.inner = inner
        self.name, self.inputs, self.outputs = inner.name, inner.inputs, inner.outputs
        self.feedthrough = inner.feedthrough

    def initialize(self, t0, inputs):
        return self.inner.initialize(t0, inputs)

    def do_step(self, t, h, inputs):
        self.inner.do_step(t, h, inputs)

    def get_outputs(self):
        return self.inner.get_outputs()


def test_variable_step_without_rollback_is_non_rejecting() -> None:
    s1, s2 = lim_units(C1, C2)
    m = Master([NoRollback(s1), s2], CONNECTIONS, sequence=("S2", "S1"), extrapolation=1)
    assert not m.can_rollback
    step = VariableStep(rtol=0.0, atol={"S2.x2": 5e-3, "S2.v2": 1e-1, "S1.fc": 5e-1}, h_initial=1e-3)
    r = m.run(0.0, 0.5, step)
    assert r.ok and r.stats.rejected_steps == 0 and r.t[-1] == 0.5
    assert np.ptp(r.h[r.stats.startup_steps + 1 :]) > 0  # the estimate still chose the steps
    with pytest.raises(ValueError, match="rollback"):
        m.run(0.0, 0.5, VariableStep(reject=True))


# --- failures and usage errors --------------------------------------------------------------------


class RaisingUnit(NoRollback):
    def __init__(self, inner: OdeUnit, t_fail: float) -> None:
        super().__init__(inner)
        self.t_fail = t_fail

    def do_step(self, t, h, inputs):
        if t + h > self.t_fail:
            raise RuntimeError("actuator model left its table")
        super().do_step(t, h, inputs)


@pytest.mark.parametrize("scheme", ["jacobi", "gauss_seidel"])
def test_unit_raising_in_do_step_is_reported_with_time_reached(scheme: str) -> None:
    s1, s2 = lim_units()
    m = Master([s1, RaisingUnit(s2, 0.3)], CONNECTIONS, scheme=scheme, extrapolation=1, power_bonds=[BOND])
    r = m.run(0.0, 1.0, FixedStep(1e-2))
    assert not r.ok and r.failure is not None
    assert r.failure.unit == "S2" and r.failure.phase == "do_step"
    assert "actuator model left its table" in r.failure.message and "RuntimeError" in r.failure.reason
    # Last accepted communication point: the step from 0.29 to 0.30 ends exactly at t_fail.
    assert r.failure.t_reached == pytest.approx(0.3, abs=1e-12)
    assert r.t[-1] == pytest.approx(0.3, abs=1e-12) and len(r.h) == len(r.t) - 1
    assert all(len(v) == len(r.t) for v in r.signals.values())
    assert len(r.energy["coupling"].residual) == len(r.t)
    assert np.all(np.isfinite(r.signals["S1.fc"]))


def test_ode_unit_failure_reports_how_far_it_got() -> None:
    s1, _ = lim_units()

    def f2(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if t > 0.2345:
            raise ValueError("valve table exceeded")
        return np.array([x[1], (u[0] - K2 * x[0]) / M2])

    s2 = OdeUnit("S2", f2, [0.0, -100.0], inputs=("fc",), outputs=("x2", "v2"), state_names=("x2", "v2"))
    r = Master([s1, s2], CONNECTIONS).run(0.0, 1.0, FixedStep(1e-2))
    assert r.failure is not None and r.failure.unit == "S2"
    assert r.failure.reason == "raised UnitStepError"
    assert r.failure.t_reached == pytest.approx(0.23, abs=1e-12)
    assert r.failure.t_failed is not None and 0.23 <= r.failure.t_failed <= 0.2345
    assert "valve table exceeded" in r.failure.message


def test_non_finite_output_is_a_failure() -> None:
    s1, s2 = lim_units()

    class Bad(NoRollback):
        def get_outputs(self):
            out = super().get_outputs()
            if self.inner.t > 0.05:
                out["x2"] = math.nan
            return out

    r = Master([s1, Bad(s2)], CONNECTIONS).run(0.0, 1.0, FixedStep(1e-2))
    assert r.failure is not None and r.failure.reason == "non-finite output" and r.failure.unit == "S2"
    assert r.t[-1] == pytest.approx(0.05)


def test_failing_energy_or_bad_output_ends_the_run_consistently() -> None:
    class BadEnergy(NoRollback):
        def energy(self):
            if self.inner.t > 0.05:
                raise KeyError("no such body")
            return {"stored": 1.0}

    class TextOutput(NoRollback):
        def get_outputs(self):
            out = super().get_outputs()
            if self.inner.t > 0.05:
                out["x2"] = "n/a"
            return out

    for wrapper, phase, reason in ((BadEnergy, "energy", "raised KeyError"), (TextOutput, "do_step", "bad outputs")):
        s1, s2 = lim_units()
        r = Master([s1, wrapper(s2)], CONNECTIONS, power_bonds=[BOND]).run(0.0, 1.0, FixedStep(1e-2))
        assert r.failure is not None and (r.failure.phase, r.failure.reason) == (phase, reason)
        assert r.failure.t_reached == pytest.approx(0.05) and r.t[-1] == pytest.approx(0.05)
        n = len(r.t)
        assert len(r.h) == n - 1 and all(len(v) == n for v in r.signals.values())
        assert len(r.energy["coupling"].e_a) == n
        assert all(len(v) == n for d in r.unit_energy.values() for v in d.values())


def test_usage_errors() -> None:
    s1, s2 = lim_units()
    with pytest.raises(ValueError, match="not connected"):
        Master([s1, s2], CONNECTIONS[:2])
    with pytest.raises(ValueError, match="driven twice"):
        Master([s1, s2], [*CONNECTIONS, "S1.x1 -> S2.fc"])
    with pytest.raises(ValueError, match="not an output"):
        Master([s1, s2], ["S1.nope -> S2.fc", *CONNECTIONS[1:]])
    with pytest.raises(ValueError, match="extrapolation"):
        Master([s1, s2], CONNECTIONS, extrapolation=3)
    with pytest.raises(ValueError, match="power bond"):  # S1.x1 reaches no input of S2
        Master([s1, s2], CONNECTIONS, power_bonds=[PowerBond(("S1", "x1"), ("S2", "v2"))])
    with pytest.raises(ValueError, match="power bond"):  # S2.fc is not an output
        Master([s1, s2], CONNECTIONS, power_bonds=[PowerBond(("S2", "fc"), ("S1", "fc"))])
    with pytest.raises(ValueError, match="sequence"):
        Master([s1, s2], CONNECTIONS, sequence=("S1",))


def test_algebraic_loop_is_detected_and_can_be_allowed() -> None:
    """Two units that both feed through (y = u + x): refused with a causality hint, or run
    non-iteratively on request; the initial outputs then solve the loop by fixed-point passes."""

    def unit(name: str, x0: float, gain: float) -> OdeUnit:
        return OdeUnit(
            name, lambda t, x, u: -x, [x0], inputs=("u",), outputs=("y",), state_names=("x",),
            output_map=lambda t, x, u, g=gain: [x[0] + g * u[0]],
        )

    units = [unit("A", 1.0, 0.5), unit("B", 2.0, 0.25)]
    conns = ["A.y -> B.u", "B.y -> A.u"]
    with pytest.raises(AlgebraicLoopError, match="feedthrough"):
        Master(units, conns)
    m = Master(units, conns, allow_algebraic_loops=True)
    assert m.algebraic_loops and set(m.algebraic_loops[0]) == {"A.u", "A.y", "B.u", "B.y"}
    r = m.run(0.0, 0.1, FixedStep(1e-2))
    assert r.ok
    # yA = 1 + 0.5·yB, yB = 2 + 0.25·yA  →  yA = 2/0.875, yB = 2 + 0.5/0.875
    assert r.signals["A.y"][0] == pytest.approx(2.0 / 0.875, rel=1e-10)
    assert r.signals["B.y"][0] == pytest.approx(2.0 + 0.5 / 0.875, rel=1e-10)


def test_initialization_resolves_feedthrough_order() -> None:
    """A unit with feedthrough initialised before its source still starts with consistent outputs."""
    src = OdeUnit("src", lambda t, x, u: np.zeros(1), [3.0], outputs=("x",), state_names=("x",))
    gain = OdeUnit("gain", lambda t, x, u: np.zeros(1), [0.0], inputs=("u",), outputs=("y",),
                   output_map=lambda t, x, u: [2.0 * u[0]], state_names=("z",))
    r = Master([gain, src], ["src.x -> gain.u"], sequence=("gain", "src")).run(0.0, 0.02, FixedStep(1e-2))
    assert r.ok and r.signals["gain.y"][0] == 6.0 and r.signals["src.x"][0] == 3.0


# --- the pieces -----------------------------------------------------------------------------------


def test_extrapolation_matches_uniform_grid_formulas() -> None:
    h, y0, y1, y2 = 0.1, 1.3, 0.7, -0.4  # y_n, y_{n-1}, y_{n-2}
    t_hist = [1.0, 0.9, 0.8]
    assert extrapolate(t_hist, [y0, y1, y2], 0) == InputPoly(y0, 0.0, 0.0)
    p1 = extrapolate(t_hist, [y0, y1, y2], 1)
    assert p1.c0 == pytest.approx(y0) and p1.c1 == pytest.approx((y0 - y1) / h) and p1.c2 == 0.0
    p2 = extrapolate(t_hist, [y0, y1, y2], 2)
    assert p2.c0 == pytest.approx(y0)
    assert p2.c1 == pytest.approx((3 * y0 - 4 * y1 + y2) / (2 * h))
    assert p2.c2 == pytest.approx((y0 - 2 * y1 + y2) / (2 * h * h))
    # GS interpolation: degree 0 holds the fresh value, degree 2 passes through all three points.
    assert interpolate(t_hist, [y0, y1], h, 9.0, 0) == InputPoly(9.0, 0.0, 0.0)
    q = interpolate(t_hist, [y0, y1], h, 9.0, 2)
    assert q(h) == pytest.approx(9.0) and q(0.0) == pytest.approx(y0) and q(-h) == pytest.approx(y1)
    # Non-uniform points: exact for any quadratic.
    s = [0.0, -0.03, -0.1]
    p = fit_poly(s, [2 - 3 * v + 5 * v * v for v in s])
    assert p == pytest.approx((2.0, -3.0, 5.0))


def test_input_poly_holds() -> None:
    p = InputPoly(1.0, 2.0, 3.0)
    h = 0.5
    assert p(h) == p.end(h) == 1 + 2 * h + 3 * h * h
    assert p.start() == 1.0 and p.mid(h) == p(h / 2)
    assert p.mean(h) == pytest.approx((h + h * h + h**3) / h)  # (1/h)∫(1 + 2τ + 3τ²)dτ
    assert p.derivative(h) == 2 + 6 * h


def test_startup_ramp_fills_the_first_step() -> None:
    s1, s2 = lim_units()
    m = Master([s1, s2], CONNECTIONS, extrapolation=2)
    sub = m.startup_steps(1e-3, 1.0)
    assert math.fsum(sub) == pytest.approx(1e-3, rel=1e-14)
    # m = ceil(k/2 · log2(L/H)) = ceil(log2(1000)) = 10 halvings: first sub-step H/1024 ≤ H²/L.
    assert len(sub) == 11 and sub[0] == sub[1] == pytest.approx(1e-3 / 1024) and sub[-1] == pytest.approx(5e-4)
    # Over a run of 10 ms the scale is L = 10 ms: ceil(log2(10)) = 4 halvings, 5 sub-steps.
    assert len(m.startup_steps(1e-3, 0.01)) == 5
    r = m.run(0.0, 0.01, FixedStep(1e-3))
    assert r.stats.startup_steps == 4 and r.stats.macro_steps == 5 + 9
    assert r.t[5] == pytest.approx(1e-3) and r.t[-1] == 0.01
    np.testing.assert_allclose(r.t[5:], np.linspace(1e-3, 1e-2, 10), rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.h[5:], 1e-3, rtol=1e-12)
    assert list(r.degree[:3]) == [0, 1, 2] and np.all(r.degree[2:] == 2)
    # the counters are there and consistent
    assert r.stats.unit_steps == {"S1": 14, "S2": 14}
    assert r.stats.wall_s >= sum(r.stats.unit_wall_s.values()) and r.stats.master_us_per_step > 0


def test_ode_unit_rollback_restores_exactly() -> None:
    _, s2 = lim_units()
    s2.initialize(0.0, {"fc": 0.0})
    s2.do_step(0.0, 1e-3, {"fc": InputPoly(1.0, 2.0)})
    state = s2.get_state()
    out = s2.get_outputs()
    s2.do_step(1e-3, 1e-3, {"fc": InputPoly(5.0)})
    assert s2.get_outputs() != out
    s2.set_state(state)
    assert s2.get_outputs() == out
    s2.do_step(1e-3, 1e-3, {"fc": InputPoly(5.0)})
    again = s2.get_outputs()
    s2.set_state(state)
    s2.do_step(1e-3, 1e-3, {"fc": InputPoly(5.0)})
    assert s2.get_outputs() == again
    with pytest.raises(ValueError, match="asked to step"):
        s2.do_step(0.5, 1e-3, {"fc": InputPoly(5.0)})
    assert issubclass(UnitStepError, RuntimeError)
