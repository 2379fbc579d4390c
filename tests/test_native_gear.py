"""C twins of the gear laws (bgdsl/native/kernels/gear.c) against the Python closures of
bgdsl/library/gear.py: `efficiency_loss` and `mesh_loss`, the two factories that gear.efficiency
and gear.mesh bind at run time (`ctx.ext` in gear.py; gear.ideal has no law).

Parameter sets: the loom's gearbox (models/loom.bg: η = 0.99, p_eps = 1 W, a_side torque), the
stages of tests/models/machinery/gear_stages.bg (η = 0.97, p_eps = 0.01 W, both a_side), η at its
lower bound, and mesh pairs built as `gear.mesh` builds them (mesh_geometry + mesh_mu): the
hand-calculated example of tests/test_gear.py (SpurGear's defaults), a helical profile-shifted pair, with and
without the no-load drag T0, c0, reading the input or the mesh torque, and a rough pair whose loss
fraction reaches the 0.5 clip.

Tolerance: rtol 1e-12 — the C lines are the closure's operations in the same order with the same
libm calls and the closure's own constants, so they agree to rounding (in practice bit for bit);
atol 1e-300 N·m only so that a result in the subnormal range (the loss at T·ω ≈ 1e-300, where one
rounding is a large relative error) does not count as a disagreement.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from bgdsl.library.gear import efficiency_loss, mesh_geometry, mesh_loss, mesh_mu
from bgdsl.native.registry import disagreements, kernel_callable

EFFICIENCY = "bgdsl.library.gear:efficiency_loss"
MESH = "bgdsl.library.gear:mesh_loss"
RTOL, ATOL = 1e-12, 1e-300
NAN, INF = math.nan, math.inf

# Speeds and torques: standstill (both zeros), tiny, the p_eps fade-out region, the loom's operating
# range (motor ≈ 157 rad/s, tens to hundreds of N·m), both signs, and far beyond.
SPEEDS = (0.0, -0.0, 1e-300, 1e-6, -1e-3, 0.05, -0.5, 3.0, 62.8, -151.8, 157.0, -1e4, 1e7)
TORQUES = (0.0, -0.0, 1e-300, -1e-6, 1e-3, 0.3, -5.0, 50.0, -420.0, 3e3, -1e6)


def assert_agree(native, python, args) -> None:
    """native(*a) == python(*a) to RTOL/ATOL for every a in args (NaN where the closure gives NaN)."""
    assert not disagreements(native, python, args, RTOL, ATOL)


def random_args(seed: int, count: int = 2000) -> list[tuple[float, float]]:
    """(ω, T) log-uniform in magnitude (1e-6 … 1e3 rad/s, 1e-4 … 1e4 N·m), random signs."""
    rng = np.random.default_rng(seed)
    sign = rng.choice((-1.0, 1.0), size=(count, 2))
    w = sign[:, 0] * np.exp(rng.uniform(math.log(1e-6), math.log(1e3), count))
    t = sign[:, 1] * np.exp(rng.uniform(math.log(1e-4), math.log(1e4), count))
    return list(zip(w.tolist(), t.tolist()))


NON_FINITE = [(NAN, 50.0), (50.0, NAN), (NAN, NAN), (INF, 50.0), (-INF, 50.0), (50.0, INF), (50.0, -INF),
              (0.0, INF), (INF, 0.0), (INF, INF)]


# ---------------------------------------------------------------------------------- efficiency_loss


def efficiency_params(eta: float, p_eps: float, side: str) -> dict[str, float]:
    """The parameters gear._efficiency binds (k on the mesh torque T_g, swapped when T_a is read)."""
    fwd, rev = (1.0 - eta) / eta, 1.0 - eta
    if side == "torque":
        fwd, rev = rev, fwd
    return {"k_fwd": fwd, "k_rev": rev, "p_eps": p_eps}


EFFICIENCY_CASES = [(0.99, 1.0, "torque"), (0.97, 0.01, "torque"), (0.97, 0.01, "speed"), (0.5500001, 1e-6, "speed"),
                    (1.0, 1.0, "torque")]


@pytest.mark.parametrize("eta, p_eps, side", EFFICIENCY_CASES)
def test_efficiency_loss(eta, p_eps, side):
    """The loom's gearbox (η 0.99, 1 W), gear_stages.bg (0.97, 0.01 W, both sides), η near its open
    lower bound 0.55 with a tiny p_eps, and the lossless η = 1: edge grid, random points and
    non-finite arguments."""
    params = efficiency_params(eta, p_eps, side)
    native, python = kernel_callable(EFFICIENCY, params), efficiency_loss(**params)
    assert_agree(native, python, itertools.product(SPEEDS, TORQUES))
    assert_agree(native, python, random_args(int(1e3 * eta)))
    assert_agree(native, python, NON_FINITE)


# ---------------------------------------------------------------------------------- mesh_loss


ALPHA_N = math.radians(20.0)  # gear.mesh default normal pressure angle


def mesh_params(z1=20.0, z2=40.0, m_n=3e-3, width=30e-3, alpha_n=ALPHA_N, beta=0.0, x1=0.0, x2=0.0,
                eta_oil=17.2e-3, ra=0.5e-6, x_l=1.0, v_eps=0.1, p_eps=1.0, t0=0.0, c0=0.0, w_eps=0.1,
                side="torque") -> dict[str, float]:
    """The parameters gear._mesh binds for these `gear.mesh` arguments (its defaults)."""
    geom = mesh_geometry(z1, z2, m_n, alpha_n, beta, x1, x2)
    c_mu, k_f, k_v = mesh_mu(geom, width, eta_oil, ra, x_l)
    return {"H_V": geom["H_V"], "c_mu": c_mu, "k_f": k_f, "k_v": k_v, "v_eps": v_eps, "p_eps": p_eps, "T0": t0,
            "c0": c0, "w_eps": w_eps, "reads_input": 1.0 if side == "torque" else 0.0}


MESH_CASES = {
    "spur-6.2-torque": mesh_params(),  # SpurGear's defaults = the example of tests/test_gear.py
    "spur-6.2-speed-p_eps=0.01": mesh_params(p_eps=0.01, side="speed"),  # gear_stages.bg mesh_speed
    "spur-T0": mesh_params(t0=0.2, side="speed"),  # no-load drag, torque part only
    "spur-c0": mesh_params(c0=1e-4),  # viscous part only
    "spur-T0-c0": mesh_params(t0=0.2, c0=1e-4, p_eps=1.0, w_eps=1e-3),  # tests/test_gear.py
    "helical-shifted": mesh_params(z1=17, z2=83, m_n=2e-3, width=20e-3, beta=0.3, x1=0.3, x2=-0.1, eta_oil=50e-3,
                                   ra=1.6e-6, v_eps=1e-3, p_eps=1e-3, side="speed"),
    # μ·H_V > 0.5 for loads of hundreds of N·m near standstill: the clip of k
    "rough-clipped": mesh_params(z1=12, z2=90, m_n=1e-3, width=5e-3, ra=20e-6, x_l=6.0, v_eps=1.0, t0=0.05),
}


@pytest.fixture(scope="module", params=list(MESH_CASES), ids=list(MESH_CASES))
def mesh_pair(request):
    params = MESH_CASES[request.param]
    return params, kernel_callable(MESH, params), mesh_loss(**params)


def test_mesh_loss_on_the_grid_of_edge_cases(mesh_pair):
    """Standstill (μ finite through v_eps, loss 0), both power directions, reversed shafts, the
    clip of k at 0.5 where μ·H_V exceeds it, huge speeds (the T0 term's ω/√(ω² + w_eps²) → ±1)."""
    _params, native, python = mesh_pair
    assert_agree(native, python, itertools.product(SPEEDS, TORQUES))


def test_mesh_loss_at_random_operating_points(mesh_pair):
    params, native, python = mesh_pair
    assert_agree(native, python, random_args(int(1e6 * params["k_v"])))


def test_mesh_loss_non_finite_arguments(mesh_pair):
    """NaN in, NaN out (through min(NaN, 0.5) too); infinities as the closure gives them."""
    _params, native, python = mesh_pair
    assert_agree(native, python, NON_FINITE)


def test_mesh_cases_cover_every_branch():
    """Both torque readings, drag on and off (T0 only, c0 only), and k clipped and not clipped."""
    reads = {p["reads_input"] for p in MESH_CASES.values()}
    drag = {(p["T0"] != 0.0, p["c0"] != 0.0) for p in MESH_CASES.values()}
    assert reads == {0.0, 1.0} and drag == {(False, False), (True, False), (False, True), (True, True)}
    for name, clipped in (("rough-clipped", True), ("spur-6.2-torque", False)):
        # the loss fraction μ·H_V at (ω, T) = (0.05 rad/s, 420 N·m), a point of the edge grid
        p = MESH_CASES[name]
        mu = p["c_mu"] * (p["k_f"] * 420.0 / math.hypot(p["k_v"] * 0.05, p["v_eps"])) ** 0.2
        assert (mu * p["H_V"] > 0.5) == clipped, name
