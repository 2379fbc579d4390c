"""C twins of bgdsl.library.mechanism (bgdsl/native/kernels/mechanism.c) against the Python closures.

Geometries: the loom's rapier drive (the `rt.bind` parameters of models/loom.bg, variant `quick`:
bgdsl/stdlib/mechanism.bg's defaults) and a second one with split axial loads (axial_split_crank
0.3, axial_split_rocker 0.75 — the share branches of make_load) and other lengths and masses.
Arguments: random crank angles over several revolutions both ways, the table nodes themselves
(s = 0), the last cell (k wraps to 0), angles whose reduction lands on 2π exactly (the
`min(int(u), n − 1)` clamp, s = 1), huge angles; zero, negative and large ω and θ̈.
Tolerance: rtol 1e-12 — the C side interpolates the very same tables with the same cell lookup and
the same Hermite formula in the same order, so only hypot's rounding (Python's own vs libm) can
differ by an ulp; the atol of 1e-13 of the curve's scale only serves values that cancel to ≈ 0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bgdsl.library import mechanism as mech
from bgdsl.library.mechanism import JOINT_IDS, TWO_PI, make_curve, make_inertia, make_load
from bgdsl.native.registry import kernel_callable

RTOL = 1e-12
LOOM = dict(axial_split_crank=1.0, axial_split_rocker=1.0, band_mass=0.23, coupler_length=0.18, crank_radius=0.06,
            gear_ratio=4.6, rocker_length=0.09, wheel_inertia=0.017)
SPLIT = dict(axial_split_crank=0.3, axial_split_rocker=0.75, band_mass=0.1, coupler_length=0.19,
             crank_radius=0.055, gear_ratio=4.2, rocker_length=0.09, wheel_inertia=0.012, crank_mass=2.5)
GEOMETRIES = {"loom": LOOM, "split": SPLIT}
REF = "bgdsl.library.mechanism:"


def _close(got: float, want: float, scale: float) -> bool:
    return got == want or abs(got - want) <= RTOL * abs(want) + 1e-13 * scale


def _angles(seed: int) -> list[float]:
    rng = np.random.default_rng(seed)
    h = TWO_PI / mech.N_TABLE
    out = [float(x) for x in rng.uniform(-30.0, 30.0, 300)]
    out += [k * h for k in (0, 1, 2, 359, 360, 718, 719, 720, 721, -1, -719)]  # nodes
    out += [float(x) for x in rng.uniform(TWO_PI - h, TWO_PI, 20)]  # last cell: k = 0
    out += [TWO_PI, -TWO_PI, 3 * TWO_PI, math.nextafter(TWO_PI, 0.0), -1e-20, -5e-324, 0.0, -0.0,
            1e-300, 1e5 + 0.3, -1e5 - 0.3]
    return out


def _cells(angles: list[float]) -> tuple[set[int], bool]:
    """Cells the angles fall in, and whether one hit the clamp (int(u) ≥ n)."""
    h = TWO_PI / mech.N_TABLE
    cells, clamped = set(), False
    for th in angles:
        u = int((th % TWO_PI) / h)
        clamped |= u >= mech.N_TABLE
        cells.add(min(u, mech.N_TABLE - 1))
    return cells, clamped


def test_angles_cover_the_cell_edge_cases():
    cells, clamped = _cells(_angles(0))
    assert clamped and mech.N_TABLE - 1 in cells and 0 in cells


@pytest.mark.parametrize("geometry", GEOMETRIES)
@pytest.mark.parametrize(("factory", "extra", "seed"),
                         [(make_inertia, {"derivative": d}, 1) for d in (0.0, 1.0)]
                         + [(make_curve, {"curve": c}, 2) for c in (0.0, *map(float, JOINT_IDS))])
def test_inertia_and_curves_agree(geometry, factory, extra, seed):
    params = {**GEOMETRIES[geometry], **extra}
    py, c = factory(**params), kernel_callable(REF + factory.__name__, params)
    angles = _angles(seed)
    want = [py(th) for th in angles]
    scale = max(abs(v) for v in want)
    bad = [(th, c(th), w) for th, w in zip(angles, want, strict=True) if not _close(c(th), w, scale)]
    assert not bad, bad[:5]


@pytest.mark.parametrize("geometry", GEOMETRIES)
@pytest.mark.parametrize("component", [0.0, 1.0])
@pytest.mark.parametrize("joint", [float(j) for j in JOINT_IDS])
def test_load_agrees(geometry, joint, component):
    params = {**GEOMETRIES[geometry], "joint": joint, "component": component}
    py, c = make_load(**params), kernel_callable(REF + "make_load", params)
    rng = np.random.default_rng(int(10 * joint + component))
    angles = _angles(3)
    args = [(th, float(w), float(al)) for th, w, al in
            zip(angles, rng.normal(0.0, 60.0, len(angles)), rng.normal(0.0, 3000.0, len(angles)), strict=True)]
    args += [(th, w, al) for th in angles[::9] for w in (0.0, -0.0, 1.0, -1.0, 80.0, -80.0)
             for al in (0.0, -1.0, 500.0, -5e4)]
    want = [py(*a) for a in args]
    scale = max(abs(v) for v in want)
    bad = [(a, c(*a), w) for a, w in zip(args, want, strict=True) if not _close(c(*a), w, scale)]
    assert not bad, bad[:5]


@pytest.mark.parametrize("ref, extra, nargs", [("make_inertia", {"derivative": 0.0}, 1),
                                               ("make_inertia", {"derivative": 1.0}, 1),
                                               ("make_curve", {"curve": 3.0}, 1),
                                               ("make_load", {"joint": 1.0, "component": 0.0}, 3),
                                               ("make_load", {"joint": 6.0, "component": 1.0}, 3)])
def test_non_finite_angle_is_nan(ref, extra, nargs):
    """Python raises ValueError (int(nan)) for a NaN or infinite θ; the twin returns NaN so the
    integrator reports the non-finite state instead."""
    params = {**LOOM, **extra}
    py = getattr(mech, ref)(**params)
    c = kernel_callable(REF + ref, params)
    for th in (math.nan, math.inf, -math.inf):
        args = (th, 1.0, 1.0)[:nargs]
        with pytest.raises(ValueError):
            py(*args)
        assert math.isnan(c(*args))
