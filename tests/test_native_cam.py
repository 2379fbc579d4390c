"""C twins of bgdsl.library.cam (bgdsl/native/kernels/cam.c) against the Python closures.

Parameter sets: the loom's cam (models/loom.bg, `rt.bind` of the compiled `quick` variant) and the
cam bench of tests/test_cam.py in every law. Arguments: random angles over several revolutions in
both directions, every boundary of the rise–dwell–return–dwell law (also shifted by ±2π·k), angles
that wrap to exactly 2π, non-finite angles, zero / negative / tiny speeds, zero and reversed
forces. Tolerance: rtol 1e-12 — the twins evaluate the same expressions in the same order with the
same libm, so they differ by a few ulps at most (pow / sin rounding); the atol of 1e-13 of the
quantity's scale only serves results that cancel to near zero (d²s/dθ² crossing zero).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bgdsl.library.cam import LAWS, TWO_PI, CamLaw, cam_lift, cam_loss, cam_ratio
from bgdsl.native.registry import kernel_callable

RTOL = 1e-12
LOOM_LAW = dict(dwell=0.0, law=3.0, phase=5.061454830783555, ret=1.2217304763960306, rise=1.2217304763960306,
                stroke=0.041887902047863905)
LOOM_LOSS = dict(LOOM_LAW, E_red=231000000000.0, F_pre=500.0, M0=0.0, R_p=0.125, R_r=0.025, alpha_pv=2e-08,
                 d_b=0.025, ehl=0.0, eta0=0.06, f_roll=0.002, length=0.015, mu_b=0.002, mu_guide=0.0, mu_s=0.05,
                 slip=0.0, w_eps=0.5)
BENCH = dict(stroke=0.01, rise=math.radians(100), dwell=math.radians(40), ret=math.radians(80),
             phase=math.radians(30))
# every law code, a full revolution (no bottom dwell but for rounding), a negative phase, and a
# zero phase (so that θ = −1e-20 wraps to θ_m = 2π exactly, which lands in the bottom dwell)
LAW_SETS = [LOOM_LAW] + [dict(BENCH, law=code) for code in LAWS.values()] + [
    dict(law=0.0, stroke=0.02, rise=2.0, dwell=TWO_PI - 4.0, ret=2.0, phase=-7.5),
    dict(law=1.0, stroke=0.005, rise=0.3, dwell=0.0, ret=0.4, phase=-0.2),
    dict(law=2.0, stroke=0.008, rise=1.5, dwell=0.5, ret=1.0, phase=0.0)]


def _close(got: float, want: float, scale: float) -> bool:
    if math.isnan(want):
        return math.isnan(got)
    return got == want or abs(got - want) <= RTOL * abs(want) + 1e-13 * scale


def _branch(p: dict, theta: float) -> str:
    """Which branch of CamLaw._eval θ takes (for the coverage assertions)."""
    cam = CamLaw(p["law"], p["stroke"], p["rise"], p["dwell"], p["ret"], p["phase"])
    tm = (theta - cam.phase) % TWO_PI
    if tm < cam.rise:
        return "rise"
    if tm < cam.t_ret:
        return "top"
    if tm < cam.t_end:
        return "return"
    return "bottom"


def _angles(p: dict, seed: int) -> list[float]:
    rng = np.random.default_rng(seed)
    edges = [p["phase"] + x for x in (0.0, p["rise"], p["rise"] + p["dwell"], p["rise"] + p["dwell"] + p["ret"])]
    out = [float(x) for x in rng.uniform(-40.0, 40.0, 400)]
    for e in edges:
        for k in (-3, -1, 0, 1, 5):
            base = e + k * TWO_PI
            out += [base, math.nextafter(base, -math.inf), math.nextafter(base, math.inf), base + 1e-9, base - 1e-9]
    # 0, tiny negatives that wrap to exactly 2π (θ − phase), large angles, non-finite angles
    out += [0.0, -0.0, -1e-20, -5e-324, p["phase"] - 1e-20, 1e6, -1e6, 12345.678, math.nan, math.inf, -math.inf]
    return out


@pytest.mark.parametrize("ref, factory", [("bgdsl.library.cam:cam_lift", cam_lift),
                                          ("bgdsl.library.cam:cam_ratio", cam_ratio)])
@pytest.mark.parametrize("idx", range(len(LAW_SETS)))
def test_lift_and_ratio_agree(ref, factory, idx):
    p = LAW_SETS[idx]
    py, c = factory(**p), kernel_callable(ref, p)
    angles = _angles(p, idx)
    want = [py(th) for th in angles]
    scale = max(abs(v) for v in want if math.isfinite(v))
    bad = [(th, c(th), w) for th, w in zip(angles, want, strict=True) if not _close(c(th), w, scale)]
    assert not bad, bad[:5]
    # every branch of the law was taken (the last dwell also by NaN θ, which fails every test)
    cam = CamLaw(p["law"], p["stroke"], p["rise"], p["dwell"], p["ret"], p["phase"])
    assert {_branch(p, th) for th in angles if math.isfinite(th)} >= (
        {"rise", "return"} | ({"top"} if p["dwell"] > 0 else set()) | ({"bottom"} if cam.t_end < TWO_PI else set()))
    if p["phase"] == 0.0:
        assert (-1e-20) % TWO_PI == TWO_PI and _branch(p, -1e-20) == "bottom"


def _loss_sets() -> list[dict]:
    base = dict(law=LAWS["poly345"], **BENCH, R_p=0.08, R_r=0.02, length=0.015, f_roll=0.002, ehl=0.0, eta0=0.06,
                alpha_pv=2e-8, E_red=2.31e11, mu_b=0.002, d_b=0.02, M0=0.0, mu_s=0.05, slip=0.0, mu_guide=0.0,
                F_pre=0.0, w_eps=0.5)
    sets = [LOOM_LOSS, dict(LOOM_LOSS, ehl=1.0), base, dict(base, ehl=1.0)]
    # every other loss path switched on, in both rolling models and every law
    for code in LAWS.values():
        for ehl in (0.0, 1.0):
            sets.append(dict(base, law=code, ehl=ehl, M0=0.03, slip=0.2, mu_guide=0.1, F_pre=150.0, w_eps=0.1))
    return sets


LOSS_SETS = _loss_sets()
LOSS_REF = "bgdsl.library.cam:cam_loss"


def _loss_args(p: dict, seed: int) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(100 + seed)
    angles = _angles(p, seed)
    speeds = [0.0, -0.0, 1e-300, -1e-300, 1e-12, 0.5, -0.5, 30.0, -30.0, 1e4, -1e4]
    forces = [0.0, -0.0, 1.0, -1.0, 150.0, -2000.0, 2000.0, 1e5]
    args = [(float(w), th, float(f)) for th, w, f in
            zip(angles, rng.normal(0.0, 50.0, len(angles)), rng.normal(0.0, 1500.0, len(angles)), strict=True)]
    args += [(w, th, f) for th in angles[::7] for w in speeds for f in forces]
    return args


@pytest.mark.parametrize("idx", range(len(LOSS_SETS)))
def test_loss_agrees(idx):
    p = LOSS_SETS[idx]
    py, c = cam_loss(**p), kernel_callable(LOSS_REF, p)
    args = _loss_args(p, idx)
    want = [py(*a) for a in args]
    scale = max(abs(v) for v in want if math.isfinite(v))
    bad = [(a, c(*a), w) for a, w in zip(args, want, strict=True) if not _close(c(*a), w, scale)]
    assert not bad, bad[:5]
    # the preload floor N = 2·F_pre and N = 0 (EHL term skipped) were both reached when F_pre = 0
    if p["F_pre"] == 0.0:
        assert any(a[2] == 0.0 and a[0] != 0.0 for a in args)


def _harmonic_at_start(**over) -> tuple[dict, float, tuple[float, float, float]]:
    """The harmonic law at the start of its rise (θ_m = 0: s = s' = 0, s'' = h/β²·π²/2) — a point
    where R_p and R_r can be chosen to hit the closure's degenerate branches exactly."""
    p = dict(law=LAWS["harmonic"], **BENCH, R_p=0.08, R_r=0.02, length=0.015, f_roll=0.002, ehl=1.0, eta0=0.06,
             alpha_pv=2e-8, E_red=2.31e11, mu_b=0.002, d_b=0.02, M0=0.01, mu_s=0.05, slip=0.1, mu_guide=0.1,
             F_pre=10.0, w_eps=0.5)
    p.update(over)
    theta = p["phase"]
    return p, theta, CamLaw(p["law"], p["stroke"], p["rise"], p["dwell"], p["ret"], p["phase"])(theta)


@pytest.mark.parametrize("ehl", [0.0, 1.0])
def test_loss_zero_curvature_denominator(ehl):
    """R_p = s'' at s = s' = 0: r² + 2s'² − r·s'' is exactly 0, so ρ_p = ∞, R_u = arc and R_x = R_r
    (the `denom == 0` and non-finite ρ branches)."""
    _, _, (_, _, d2) = _harmonic_at_start()
    p, theta, _ = _harmonic_at_start(R_p=d2, ehl=ehl)
    r = p["R_p"]
    assert r * r + 2.0 * 0.0 * 0.0 - r * d2 == 0.0
    py, c = cam_loss(**p), kernel_callable(LOSS_REF, p)
    for w in (0.0, 1e-9, 3.0, -40.0):
        for force in (0.0, 5.0, -800.0):
            want = py(w, theta, force)
            assert math.isfinite(want) and _close(c(w, theta, force), want, 1.0)


def test_loss_zero_cam_surface_radius():
    """R_r = ρ_p: ρ_c is exactly 0 (the EHL's `rho_c != 0` branch, R_u = 0)."""
    p, theta, (s, d1, d2) = _harmonic_at_start()
    r = p["R_p"] + s
    arc = math.sqrt(r * r + d1 * d1)
    rho_p = arc ** 3 / (r * r + 2.0 * d1 * d1 - r * d2)
    p, theta, _ = _harmonic_at_start(R_r=rho_p, d_b=rho_p)
    py, c = cam_loss(**p), kernel_callable(LOSS_REF, p)
    for w in (0.0, 2.0, -7.0):
        for force in (0.0, 300.0):
            want = py(w, theta, force)
            assert _close(c(w, theta, force), want, 1.0)


def test_loss_undercut_ehl_gives_nan_where_python_goes_complex():
    """0 < ρ_p < R_r (an undercut cam, which cam.loss rejects at compile time): R_u < 0 and
    1/R_r + 1/ρ_c < 0 (the `inv_rx > 0` fallback). Python's negative float ** 0.658 is complex there;
    C's pow gives NaN — no real result to agree on, the twin signals it as non-finite."""
    p, theta, (s, d1, d2) = _harmonic_at_start()
    r = p["R_p"] + s
    rho_p = math.sqrt(r * r + d1 * d1) ** 3 / (r * r + 2.0 * d1 * d1 - r * d2)
    p, theta, _ = _harmonic_at_start(R_r=1.5 * rho_p)
    want = cam_loss(**p)(3.0, theta, 100.0)
    assert isinstance(want, complex)
    assert math.isnan(kernel_callable(LOSS_REF, p)(3.0, theta, 100.0))
    # without EHL the same point is real and agrees
    p["ehl"] = 0.0
    assert _close(kernel_callable(LOSS_REF, p)(3.0, theta, 100.0), cam_loss(**p)(3.0, theta, 100.0), 1.0)
