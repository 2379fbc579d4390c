"""C twins of the bearing laws (bgdsl/native/kernels/bearing.c) against the Python closures of
bgdsl/library/bearing.py: `skf_torque` for the three bearing kinds (Fa = 0 and Fa ≠ 0 rows of the
deep groove ball bearing, with and without oil-bath drag, standstill) and `map_torque` (the loom's
loss tables, tables with one-value axes, clamping at both ends of every axis).

Parameter sets: the loom's bearings (models/loom.bg: eps = 5 rad/s, 2RSH grease and open oil-bath
62xx/63xx, their maps in models/data/loom_bearings) and the cases of tests/test_bearing.py.

Tolerance: rtol 1e-12 — the C lines are the closure's operations in the same order with the same
libm calls and the closure's own constants, so they agree to rounding (in practice bit for bit);
atol 1e-300 N·m only so that a result in the subnormal range (tanh(w/eps) at w ≈ 1e-300), where
one rounding is a large relative error, does not count as a disagreement.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from bgdsl.library.bearing import load_loss_table, map_torque, skf_setup, skf_torque, write_loss_table
from bgdsl.native.registry import disagreements, kernel_callable

REPO = Path(__file__).resolve().parents[1]
LOOM_MAPS = sorted((REPO / "models" / "data" / "loom_bearings").glob("*.csv"))
EXAMPLE_TABLE = REPO / "bgdsl" / "stdlib" / "data" / "6205_loss.csv"
SKF = "bgdsl.library.bearing:skf_torque"
MAP = "bgdsl.library.bearing:map_torque"
RTOL, ATOL = 1e-12, 1e-300
NAN, INF = math.nan, math.inf


def assert_agree(native, python, args) -> None:
    """native(*a) == python(*a) to RTOL/ATOL for every a in args (NaN where the closure gives NaN)."""
    assert not disagreements(native, python, args, RTOL, ATOL)


# ---------------------------------------------------------------------------------- skf_torque

# (designation, ν [m²/s], skf_setup options, eps): the loom's bearings first (sealed = 2RSH grease, open =
# oil bath; no oil level, so no drag), then tests/test_bearing.py's cases, with drag where an
# oil level is given, and a few eps.
SKF_CASES = [
    ("6306-2RSH", 20e-6, {"lubrication": "grease"}, 5.0),
    ("6207", 20e-6, {"lubrication": "oil-bath"}, 5.0),
    ("6212", 20e-6, {"lubrication": "oil-bath"}, 5.0),
    ("6210-2RSH", 20e-6, {}, 5.0),
    ("6308-2RSH", 20e-6, {}, 5.0),
    ("6310-2RSH", 20e-6, {}, 5.0),
    ("6312-2RSH", 20e-6, {}, 5.0),
    ("6206", 20e-6, {"lubrication": "oil-air"}, 0.1),
    ("6208-2RSH", 32e-6, {"oil_level": 0.020, "lubrication": "oil-bath"}, 0.1),  # DGBB with drag
    ("6310-2RS1", 32e-6, {"mu_bl": 0.15}, 1e-6),
    ("6205-2Z", 68e-6, {"K_rs": 0.0}, 0.1),  # no starvation factor (c_rs = 0)
    ("7206 BECBP", 32e-6, {}, 0.1),
    ("7306 ACCBM", 32e-6, {"oil_level": 0.03}, 5.0),  # ACBB with drag
    ("7206 ACCBM", 10e-6, {"lubrication": "oil-jet"}, 0.1),
    ("NU 206 ECP", 32e-6, {"oil_level": 0.025}, 0.1),  # CRB with drag
    ("NU 310", 32e-6, {"mu_EHL": 0.03, "K_Z": 6.2}, 5.0),
]
SKF_IDS = [f"{d}-nu={nu:g}-{'-'.join(f'{k}={v}' for k, v in o.items())}-eps={e}" for d, nu, o, e in SKF_CASES]


def _skf_params(designation: str, nu: float, options: dict, eps: float) -> dict[str, float]:
    return skf_setup(designation, nu, **options).factory_params(eps)


# Speeds: standstill (both zeros), the tanh region, loom speeds (main shaft ≈ 63 rad/s, motor ≈ 157),
# fast, both signs; loads: zero (both zeros: Fa == 0.0 picks the DGBB Fa = 0 row), both signs.
SPEEDS = (0.0, -0.0, 1e-300, -1e-300, 1e-9, -0.05, 0.05, 0.3, -3.0, 7.0, 62.8, -157.0, 900.0, -5000.0)
RADIAL = (0.0, -0.0, 1e-3, 1500.0, -1500.0, 45e3)
AXIAL = (0.0, -0.0, 1e-6, 300.0, -2500.0, 12e3)


def _random_args(rng: np.random.Generator, count: int, w_max: float, fr_max: float, fa_max: float,
                 zero_fa: bool) -> list[tuple[float, float, float]]:
    """Random (w, Fr, Fa), speeds log-uniform over 1e-4 … w_max with both signs (the tanh region and
    the SKF speed terms both matter), loads uniform with both signs; Fa exactly 0 when zero_fa."""
    sign = rng.choice((-1.0, 1.0), size=(count, 3))
    w = sign[:, 0] * np.exp(rng.uniform(math.log(1e-4), math.log(w_max), count))
    fr = sign[:, 1] * rng.uniform(0.0, fr_max, count)
    fa = np.zeros(count) if zero_fa else sign[:, 2] * rng.uniform(0.0, fa_max, count)
    return list(zip(w.tolist(), fr.tolist(), fa.tolist()))


@pytest.fixture(scope="module", params=SKF_CASES, ids=SKF_IDS)
def skf_pair(request):
    params = _skf_params(*request.param)
    return params, kernel_callable(SKF, params), skf_torque(**params)


def test_skf_on_the_grid_of_edge_cases(skf_pair):
    """Every combination of the edge speeds and loads: standstill (n = 0 branch), Fa = 0 and Fa ≠ 0,
    negative loads (the |.| folds), the tanh region and fast running (the n > 0 branch, drag on or
    off by the case)."""
    _params, native, python = skf_pair
    assert_agree(native, python, itertools.product(SPEEDS, RADIAL, AXIAL))


@pytest.mark.parametrize("zero_fa", [True, False], ids=["Fa=0", "Fa!=0"])
def test_skf_at_random_operating_points(skf_pair, zero_fa):
    params, native, python = skf_pair
    rng = np.random.default_rng(int(params["d"]) * 7 + zero_fa)
    assert_agree(native, python, _random_args(rng, 400, 2000.0, 5e4, 2e4, zero_fa))


def test_skf_non_finite_arguments(skf_pair):
    """A NaN argument gives NaN in both (a NaN speed takes the standstill branch in both, since
    `n > 0` is false); an infinite speed or radial load gives what the closure gives (inf or NaN)."""
    _params, native, python = skf_pair
    args = [(NAN, 1000.0, 100.0), (50.0, NAN, 100.0), (50.0, 1000.0, NAN), (0.0, NAN, 0.0),
            (INF, 1000.0, 0.0), (-INF, 1000.0, 100.0), (50.0, INF, 0.0), (50.0, -INF, 100.0)]
    assert_agree(native, python, args)


def test_skf_kinds_and_drag_are_all_covered():
    """The case list reaches every closure of `skf_torque` with and without drag."""
    seen = set()
    for case in SKF_CASES:
        params = _skf_params(*case)
        seen.add((int(params["kind"]), params["drag_a"] > 0 or params["drag_b"] > 0))
    assert seen == {(kind, drag) for kind in (0, 1, 2) for drag in (False, True)}


# ---------------------------------------------------------------------------------- map_torque


def _synthetic_tables(directory: Path) -> dict[str, Path]:
    """Tables with the shapes the loom's do not have: one-value Fa or Fr axes (the factory doubles
    them), both loads missing, axes that start above 0 with uneven spacing, catalogue units."""
    setup = skf_setup("6208-2RSH", 32e-6, lubrication="oil-air", oil_level=0.020)
    law = skf_torque(**setup.factory_params())
    out = {}
    out["uneven"] = directory / "uneven.csv"
    write_loss_table(out["uneven"], [10.0, 12.5, 40.0, 300.0, 301.0], [200.0, 1000.0, 5000.0], [50.0, 60.0, 900.0],
                     lambda w, r, a: law(w, r, a))
    out["no_fa"] = directory / "no_fa.csv"
    out["no_fa"].write_text("omega,Fr,T\nrpm,kN,N*mm\n0,1,10\n0,2,20\n1000,1,30\n1000,2,50\n3000,1,35\n3000,2,80\n",
                            encoding="utf-8")
    out["no_fr"] = directory / "no_fr.csv"
    out["no_fr"].write_text("omega,Fa,T\nrad/s,N,N*m\n0,0,0.01\n0,100,0.02\n0,400,0.05\n50,0,0.03\n50,100,0.04\n"
                            "50,400,0.09\n", encoding="utf-8")
    out["omega_only"] = directory / "omega_only.csv"
    out["omega_only"].write_text("T,omega\nN*m,rad/s\n0.1,0\n0.25,10\n0.3,100\n", encoding="utf-8")
    return out


@pytest.fixture(scope="module")
def tables(tmp_path_factory) -> dict[str, Path]:
    out = {p.stem: p for p in LOOM_MAPS}
    out["6205_loss"] = EXAMPLE_TABLE
    out.update(_synthetic_tables(tmp_path_factory.mktemp("maps")))
    return out


TABLE_NAMES = [p.stem for p in LOOM_MAPS] + ["6205_loss", "uneven", "no_fa", "no_fr", "omega_only"]


def _axis_points(axis: tuple[float, ...], rng: np.random.Generator) -> list[float]:
    """Points along one axis, both signs: every grid value (an exact hit is the lookup's boundary
    case), the midpoints, below the first value (0 too) and beyond the last, and random ones."""
    ax = np.asarray(axis)
    lo, hi = ax[0], ax[-1]
    mids = 0.5 * (ax[:-1] + ax[1:]) if ax.size > 1 else ax
    span = max(hi - lo, 1.0)
    extra = [0.0, 0.5 * lo, lo - 1e-9 * span, hi + 1e-9 * span, 2.0 * hi + 1.0, 1e30, INF]
    pts = [*ax.tolist(), *mids.tolist(), *extra, *rng.uniform(lo, hi + 0.1 * span, 6).tolist()]
    return pts + [-x for x in pts]


@pytest.mark.parametrize("eps", [5.0, 0.1], ids=["eps=5", "eps=0.1"])
@pytest.mark.parametrize("name", TABLE_NAMES)
def test_map_along_and_beyond_every_axis(tables, name, eps):
    """Grid points, midpoints and the clamp on both sides of each axis (one axis swept at a time,
    the others at sampled positions), negative arguments, standstill."""
    table = load_loss_table(tables[name])
    params = table.factory_params(eps)
    native, python = kernel_callable(MAP, params), map_torque(**params)
    rng = np.random.default_rng(len(name))
    ws, rs, as_ = (_axis_points(ax, rng) for ax in (table.omega, table.Fr, table.Fa))
    # full grid of the axis points would be ~1e6 calls for the loom's tables: sweep one axis at a
    # time against a random sample of the others
    args = [(w, r, a) for w in ws for r, a in zip(rng.choice(rs, 8), rng.choice(as_, 8))]
    args += [(w, r, a) for r in rs for w, a in zip(rng.choice(ws, 8), rng.choice(as_, 8))]
    args += [(w, r, a) for a in as_ for w, r in zip(rng.choice(ws, 8), rng.choice(rs, 8))]
    assert_agree(native, python, args)


@pytest.mark.parametrize("name", TABLE_NAMES)
def test_map_at_random_points(tables, name):
    table = load_loss_table(tables[name])
    params = table.factory_params(5.0)
    native, python = kernel_callable(MAP, params), map_torque(**params)
    rng = np.random.default_rng(7 * len(name))
    n = 1000
    w = rng.uniform(-1.2, 1.2, n) * table.omega[-1]
    fr = rng.uniform(-1.2, 1.2, n) * max(table.Fr[-1], 1.0)
    fa = rng.uniform(-1.2, 1.2, n) * max(table.Fa[-1], 1.0)
    assert_agree(native, python, zip(w.tolist(), fr.tolist(), fa.tolist()))


def test_map_nan_arguments_give_nan(tables):
    """A NaN argument: the C twin returns NaN and reads nothing outside the table (the Python
    closure raises IndexError there — its bisect puts NaN past the last cell — so this is the one
    input where the two differ, and only in how the non-finite value is reported)."""
    for name in ("6207-none-oil-bath", "no_fa", "omega_only"):
        params = load_loss_table(tables[name]).factory_params(5.0)
        native = kernel_callable(MAP, params)
        for args in ((NAN, 1000.0, 100.0), (50.0, NAN, 100.0), (50.0, 1000.0, NAN), (NAN, NAN, NAN)):
            assert math.isnan(native(*args)), (name, args)
