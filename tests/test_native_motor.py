"""C twins of bgdsl.library.motor (bgdsl/native/kernels/motor.c, packers in bgdsl/native/pack_motor.py)
against the Python closures that `rt.bind` makes: parametric_loss, parametric_residual (IE-class
model, both loss splits, with and without converter losses), map_loss, map_residual (CSV torque
maps with symmetric and signed axes).

Tolerance. The twins keep Python's evaluation order and call the same libm (tanh, exp, sqrt), so
they agree to the last bit or two; the loss laws go through an iteration whose convergence tests
could flip on such a last-bit difference, which moves the returned root by at most what the
solver accepts as converged, LOCAL_RTOL·(1 + |T1|). Hence rtol 1e-12 plus an atol of
LOCAL_RTOL·(1 + |T1|) on the loss torque (a few ulp of T1), and for the residual currents an atol of
1e-12 of the powers that are summed (P_N and |L·ω|, over U), the scale of their cancellation.

Branches: every labelled case below is run under a line tracer of bgdsl/library/motor.py, and the
branches it is meant to take (the return of the solve at once, bracket expansion, the exact-zero
exit, Newton convergence by residual and by bracket width, bisection, exhausted iterations, the
golden-section fallback with both of its moves, non-finite inputs, table clamping and interior
cells, base speed and field weakening, converter losses) are asserted to be taken; a last test
checks that the cases together take all of them.
"""

from __future__ import annotations

import ast
import collections
import inspect
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from bgdsl.constants import LOCAL_MAX_EXPAND, LOCAL_MAX_ITER, LOCAL_RTOL
from bgdsl.library import motor
from bgdsl.library.motor import (
    DEFAULT_SHARES,
    LossMap,
    ParametricLosses,
    _least_residual,
    ie_efficiency,
    map_residual,
    parametric_residual,
    solve_shaft_torque,
)
from bgdsl.native.build import NativeUnavailable, compiler
from bgdsl.native.registry import kernel_callable, packed
from bgdsl.runtime import bind

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")

PL, PR = "bgdsl.library.motor:parametric_loss", "bgdsl.library.motor:parametric_residual"
ML, MR = "bgdsl.library.motor:map_loss", "bgdsl.library.motor:map_residual"
W_N = 1460 * math.pi / 30
SHAPE = {**DEFAULT_SHARES, "i0": 0.45, "k_h": 0.7, "a_fw": 0.4}


def model_params(p_n: float = 4000.0, ie: int = 3, eta: float | None = None, w_n: float = W_N) -> dict[str, float]:
    """The `model` keywords motor._map passes (P_N, w_N, eta_N, shares, i0, k_h, a_fw)."""
    return {"P_N": p_n, "w_N": w_n, "eta_N": eta or ie_efficiency(p_n, ie), **SHAPE}


#: The loom's motor (models/loom.bg: 4 kW, 1460 rpm, IE3; variant efficient_motor: IE4) with the
#: converter of bgdsl/stdlib/machine.bg (P0 = 30 W, k2 = 0.0225·P_rated), the bench of
#: tests/test_motor.py (converter 30/10/80 W), IE2, the hand-calculated motor of tests/test_motor.py (5.5 kW, η 0.896),
#: a small motor with another rated speed and ε.
MODELS = {
    "loom_IE3": model_params(ie=3),
    "loom_IE4": model_params(ie=4),
    "IE2": model_params(ie=2),
    "ref_5k5": model_params(5500.0, eta=0.896),
    "small_2pole": model_params(1100.0, ie=3, w_n=2900 * math.pi / 30),
}
CDM = {"loom": {"P0": 30.0, "k1": 0.0, "k2": 90.0}, "bench": {"P0": 30.0, "k1": 10.0, "k2": 80.0},
       "none": {"P0": 0.0, "k1": 0.0, "k2": 0.0}, "k1_only": {"P0": 0.0, "k1": 15.0, "k2": 0.0}}

#: tests/test_motor.py's CSV map (both axes start at 0: read with |ω|, |T|) and a signed map
#: (axes from negative values: read with ω, T as they are; asymmetric values).
CSV_MAP = LossMap([0.0, 100.0, 200.0], [0.0, 10.0, 20.0, 40.0],
                  [[0.20, 0.30, 0.60, 1.60], [0.40, 0.50, 0.80, 1.80], [0.70, 0.80, 1.10, 2.10]])
SIGNED_MAP = LossMap([-200.0, -50.0, 0.0, 120.0, 200.0], [-40.0, -20.0, 0.0, 20.0, 40.0],
                     [[1.3, 0.9, 0.6, 0.8, 1.2], [0.7, 0.5, 0.3, 0.45, 0.7], [0.5, 0.3, 0.1, 0.3, 0.5],
                      [0.8, 0.6, 0.4, 0.55, 0.9], [1.2, 0.8, 0.5, 0.8, 1.4]])
#: Constructed: a loss that jumps by J at T = x0 (within 1e-13 N·m) — no point with a small residual,
#: so Newton/bisection ends by bracket width (J = 1) or runs out of LOCAL_MAX_ITER iterations (J = 100).
def step_map(jump: float, x0: float) -> LossMap:
    row = [0.0, 0.0, jump, jump]
    return LossMap([0.0, 200.0], [-1000.0, x0, x0 + 1e-13, 1000.0], [row, row])


#: Negative values (LossMap.from_params does not validate; read_loss_map would reject them): a loss
#: that aids the motion, so h(T1) < 0 and the solve returns at once, and a negative residual power.
NEGATIVE_MAP = LossMap([0.0, 10.0], [0.0, 40.0], [[-1000.0, -900.0], [-800.0, -700.0]])
MAPS = {"csv": CSV_MAP, "signed": SIGNED_MAP, "step_width": step_map(1.0, 29.5),
        "step_exhaust": step_map(100.0, 10.0), "negative": NEGATIVE_MAP}


def pl_params(model: str = "loom_IE3", split: float = 0.0, w_eps: float = 0.5) -> dict[str, float]:
    return {"w_eps": w_eps, "split": split, **MODELS[model]}


def pr_params(model: str = "loom_IE3", cdm: str = "loom", split: float = 0.0, w_eps: float = 0.5) -> dict[str, float]:
    return {"w_eps": w_eps, "split": split, "u_dc": 560.0, **CDM[cdm], **MODELS[model]}


def ml_params(table: str = "csv", w_eps: float = 1.0) -> dict[str, float]:
    return {"w_eps": w_eps, **MAPS[table].params()}


def mr_params(table: str = "csv", cdm: str = "bench", t_n: float = 26.0, w_eps: float = 1.0) -> dict[str, float]:
    return {"w_eps": w_eps, "u_dc": 560.0, "i0": 0.45, "T_N": t_n, **CDM[cdm], **MAPS[table].params()}


@cache
def twin(ref: str, items: tuple[tuple[str, float], ...]) -> Callable[..., float]:
    try:
        return kernel_callable(ref, dict(items))
    except NativeUnavailable as exc:  # pragma: no cover - a broken tool chain, not a wrong twin
        pytest.skip(str(exc))


def c_of(ref: str, params: dict[str, float]) -> Callable[..., float]:
    return twin(ref, tuple(sorted(params.items())))


def assert_agree(ref: str, params: dict[str, float], args: tuple[float, ...], expected: float, got: float) -> None:
    """rtol 1e-12 plus the atol of the module docstring; NaN must be NaN in both."""
    if math.isnan(expected):
        assert math.isnan(got), (ref, args, expected, got)
        return
    if ref in (PL, ML):
        atol = LOCAL_RTOL * (1.0 + abs(args[1]))
    else:
        u, w, _t1, mech_loss = args
        atol = 1e-12 * (params.get("P_N", 1000.0) + abs(mech_loss * w)) / u
    assert got == pytest.approx(expected, rel=1e-12, abs=atol), (ref, args)


# ---------------------------------------------------------------- branch tracing of the Python closures


def _line(func, text: str, nth: int = 0) -> int:
    """Absolute line number in motor.py of the nth line of `func` that starts with `text`."""
    lines, start = inspect.getsourcelines(func)
    found = [start + k for k, line in enumerate(lines) if line.strip().startswith(text)]
    return found[nth]


LABELS = {
    "nonfinite": (solve_shaft_torque, "return t1, False"),
    "at_once": (solve_shaft_torque, "return t1, True"),
    "expand": (solve_shaft_torque, "d *= 2.0"),
    "fallback": (solve_shaft_torque, "return _least_residual(steps, t1, s, h), False"),
    "exact_zero": (solve_shaft_torque, "return lo, True"),
    "newton": (solve_shaft_torque, "xn = x - fx / slope"),
    "converged": (solve_shaft_torque, "return x, True", 0),
    "converged_width": (solve_shaft_torque, "return x, True", 1),
    "bisect": (solve_shaft_torque, "xn = 0.5 * (a + b)"),
    "exhausted": (solve_shaft_torque, "return x, False"),
    "golden_lower": (_least_residual, "b, d, fd = d, c, fc"),
    "golden_upper": (_least_residual, "a, c, fc = c, d, fd"),
    "cell_below": (LossMap._cell, "return 0, 0.0"),
    "cell_above": (LossMap._cell, "return len(axis) - 2, 1.0"),
    "cell_inside": (LossMap._cell, "i = bisect.bisect_right(axis, x) - 1"),
    "base_speed": (ParametricLosses.__call__, "return (self._mag"),
    "field_weakening": (ParametricLosses.__call__, "phi2 = 1.0 / (x * x)"),
    "cdm": (parametric_residual, "i = model.current(abs(w), t2)"),
    "map_cdm": (map_residual, "tau = t2 / T_N"),
}
LABEL_LINES = {name: _line(*spec) for name, spec in LABELS.items()}


def traced(fn: Callable[..., float], *args: float) -> tuple[float, collections.Counter]:
    """fn(*args) and how often each line of bgdsl/library/motor.py ran."""
    hits: collections.Counter = collections.Counter()

    def local(frame, event, _arg):
        if event == "line":
            hits[frame.f_lineno] += 1
        return local

    def outer(frame, _event, _arg):
        return local if frame.f_code.co_filename == motor.__file__ else None

    old = sys.gettrace()
    sys.settrace(outer)
    try:
        value = fn(*args)
    finally:
        sys.settrace(old)
    return value, hits


@dataclass(frozen=True)
class Case:
    """One hand-built argument point and the branches of the Python closure it must take."""

    name: str  # shown in the test id
    ref: str
    params: dict[str, float]
    args: tuple[float, ...]
    labels: frozenset[str] = field(default_factory=frozenset)


def case(name: str, ref: str, params: dict[str, float], args: tuple[float, ...], *labels: str) -> Case:
    return Case(name, ref, params, tuple(float(a) for a in args), frozenset(labels))


TORQUE_MODE = pl_params("loom_IE3", split=1.0)
CASES = [
    # loss law, mechanical split (the loom): L depends on ω only, the first step lands on the root
    case("IE3 standstill", PL, pl_params(), (0.0, 26.0), "at_once"),
    case("IE3 standstill -0", PL, pl_params(), (-0.0, -26.0), "at_once"),
    case("IE3 motoring", PL, pl_params(), (100.0, 30.0), "exact_zero"),
    case("IE3 generating", PL, pl_params(), (100.0, -30.0), "exact_zero"),
    case("IE3 reversed", PL, pl_params(), (-100.0, 30.0), "exact_zero"),
    case("IE4 motoring", PL, pl_params("loom_IE4"), (W_N, 26.0), "exact_zero"),
    case("IE4 negative speed", PL, pl_params("loom_IE4"), (-2.0 * W_N, -26.0), "exact_zero"),
    case("IE3 NaN speed", PL, pl_params(), (math.nan, 10.0), "nonfinite"),
    case("IE3 inf speed", PL, pl_params(), (math.inf, 5.0), "nonfinite"),
    case("IE3 NaN torque", PL, pl_params(), (10.0, math.nan), "nonfinite"),
    # loss law, torque split: a real implicit equation (tests/test_motor.py's quadrants and no-root cases)
    case("torque motoring", PL, TORQUE_MODE, (W_N, 30.0), "newton", "converged"),
    case("torque crawl", PL, TORQUE_MODE, (1e-3, 26.0), "converged"),
    case("torque generating expands", PL, TORQUE_MODE, (100.0, -30.0), "expand", "converged"),
    case("torque reversed speed", PL, TORQUE_MODE, (-100.0, 30.0), "expand", "converged"),
    case("torque IE4 generating", PL, pl_params("loom_IE4", split=1.0), (-W_N, 40.0), "expand", "converged"),
    case("torque field weakening", PL, TORQUE_MODE, (2.5 * W_N, 20.0), "converged", "field_weakening"),
    case("torque deep braking: fallback", PL, TORQUE_MODE, (5.0, -400.0), "expand", "fallback",
         "golden_lower"),
    case("torque crawl: fallback", PL, TORQUE_MODE, (2.0, 5.0), "fallback", "golden_lower", "golden_upper"),
    case("torque reversed fallback", PL, TORQUE_MODE, (-0.3, -26.0), "fallback"),
    # T1 = 1e200: τ² overflows, h(T1) = inf (the non-finite → inf branch of h), every step inf
    case("torque overflow", PL, TORQUE_MODE, (100.0, 1e200), "fallback"),
    # residual laws
    case("residual IE3 at speed", PR, pr_params(), (560.0, 100.0, 30.0, 0.2), "cdm", "base_speed"),
    case("residual IE3 field weakening", PR, pr_params(), (560.0, 2 * W_N, 10.0, 0.5), "cdm", "field_weakening"),
    case("residual IE4 standstill", PR, pr_params("loom_IE4"), (560.0, 0.0, 26.0, 0.0), "cdm"),
    case("residual no converter", PR, pr_params(cdm="none"), (560.0, -50.0, -20.0, -0.1), "base_speed"),
    case("residual clipped at 0", PR, pr_params(cdm="none"), (560.0, 100.0, 30.0, 50.0)),
    # CSV maps
    case("map motoring", ML, ml_params(), (150.0, 25.0), "cell_inside", "converged"),
    case("map generating", ML, ml_params(), (150.0, -25.0), "cell_inside"),
    case("map negative speed", ML, ml_params(), (-150.0, 25.0), "cell_inside"),
    case("map standstill", ML, ml_params(), (0.0, 25.0), "at_once", "cell_below"),
    case("map beyond the torque axis", ML, ml_params(), (150.0, 100.0), "cell_above"),
    case("map beyond the speed axis", ML, ml_params(), (500.0, -100.0), "cell_above"),
    case("signed map below both axes", ML, ml_params("signed"), (-500.0, -100.0), "cell_below"),
    case("signed map generating", ML, ml_params("signed"), (130.0, -35.0), "cell_inside"),
    case("signed map reversed", ML, ml_params("signed"), (-60.0, 15.0), "cell_inside"),
    case("step map: bracket width", ML, ml_params("step_width"), (150.0, 30.0), "bisect", "converged_width"),
    case("step map: iterations exhausted", ML, ml_params("step_exhaust"), (150.0, 30.0), "bisect", "exhausted"),
    case("map residual converter", MR, mr_params(), (560.0, 150.0, 25.0, 0.8), "map_cdm", "cell_inside"),
    case("map residual no T_N", MR, mr_params(t_n=0.0), (560.0, 1.5, 25.0, 0.8)),
    case("map residual no converter", MR, mr_params("signed", cdm="none"), (560.0, -2.5, -60.0, -0.9),
         "cell_below"),
    case("map residual clipped at 0", MR, mr_params("negative"), (560.0, 1.0, 25.0, -0.5)),
    case("map loss aiding the motion", ML, ml_params("negative"), (5.0, 25.0), "at_once"),
    case("map residual standstill", MR, mr_params(), (560.0, 0.0, 25.0, 0.0), "map_cdm"),
]


@pytest.mark.parametrize("c", CASES, ids=[c.name for c in CASES])
def test_case_agrees_and_takes_its_branches(c: Case):
    """The C twin returns the Python closure's value, and the Python closure took the branches the
    case was built for (so the agreement covers that branch)."""
    expected, hits = traced(bind(c.ref, **c.params), *c.args)
    got = c_of(c.ref, c.params)(*c.args)
    assert_agree(c.ref, c.params, c.args, expected, got)
    missed = {name for name in c.labels if hits[LABEL_LINES[name]] == 0}
    assert not missed, f"{c.name}: the Python closure did not take {sorted(missed)}"


def test_cases_cover_every_branch():
    assert set().union(*(c.labels for c in CASES)) == set(LABELS)


def test_special_cases_are_what_they_claim():
    """The constructed cases do what their names say, beyond the traced lines: the overflow case
    has a non-finite h(T1); the clipping case a negative power; the fallback T2 is not a root."""
    model = motor.parametric_model(**MODELS["loom_IE3"])
    assert math.isinf(model(100.0, 1e200))
    assert model(100.0, 30.0 - 50.0) - 50.0 * 100.0 < 0
    assert bind(PR, **pr_params(cdm="none"))(560.0, 100.0, 30.0, 50.0) == 0.0
    i = math.sqrt(0.45 ** 2 + (1 - 0.45 ** 2) * (25.5 / 26.0) ** 2)
    assert NEGATIVE_MAP(1.0, 25.5) * (1.0 - math.tanh(1.0)) + 30.0 + (10.0 + 80.0 * i) * i < 0
    assert bind(MR, **mr_params("negative"))(560.0, 1.0, 25.0, -0.5) == 0.0
    _m, mech = motor._parametric_mech(0.5, 1.0, **MODELS["loom_IE3"])
    t2, ok = solve_shaft_torque(5.0, 2.0, mech)
    assert not ok and t2 + mech(2.0, t2) - 5.0 > 0
    assert c_of(PL, TORQUE_MODE)(2.0, 5.0) == pytest.approx(5.0 - t2, rel=1e-12)


# ---------------------------------------------------------------- random and edge-case sweeps


SPEED_EDGES = (0.0, -0.0, 1e-9, -1e-9, 0.5, -0.5, W_N, -W_N, 1.0001 * W_N, 1e4, -1e4, 1e6)
TORQUE_EDGES = (0.0, -0.0, 1e-12, -1e-12, 26.0, -26.0, 400.0, -400.0, 1e4, -1e5)


def sweep_points(seed: int, n: int, w_scale: float, t_scale: float) -> list[tuple[float, float]]:
    """Edge speeds × edge torques, then n random points: speeds over ±3 rated (and a share near
    standstill, within a few ε), torques over ±4 rated."""
    rng = np.random.default_rng(seed)
    points = [(w, t) for w in SPEED_EDGES for t in TORQUE_EDGES]
    speeds = np.concatenate((rng.uniform(-3 * w_scale, 3 * w_scale, n - n // 4), rng.normal(0.0, 1.5, n // 4)))
    torques = rng.uniform(-4 * t_scale, 4 * t_scale, n)
    points += list(zip(speeds.tolist(), torques.tolist()))
    return points


LOSS_SETS = [(PL, pl_params(m, split, eps)) for m in MODELS for split in (0.0, 1.0) for eps in (0.5, 2.0)]
LOSS_SETS += [(PL, pl_params("loom_IE3", math.nan))]  # NaN split: the factory's `split > 0.5` is False
LOSS_SETS += [(ML, ml_params(t, eps)) for t in MAPS for eps in (1.0, 0.1)]


@pytest.mark.parametrize("ref, params", LOSS_SETS)
def test_loss_laws_agree_everywhere(ref: str, params: dict[str, float]):
    """Loss laws at the edge grid and 400 random (ω, T1); each point with a fresh closure and again
    through one closure in sequence (its memo must not change anything)."""
    py, c = bind(ref, **params), c_of(ref, params)
    w_scale = params.get("w_N", 200.0)
    t_scale = params["P_N"] / params["w_N"] if "P_N" in params else 40.0
    for w, t1 in sweep_points(7, 400, w_scale, t_scale):
        expected = py(w, t1)
        assert_agree(ref, params, (w, t1), expected, c(w, t1))
        assert_agree(ref, params, (w, t1), expected, py(w, t1))  # memo hit: same value


#: (ref, params, whether max(P, 0) must clip somewhere: always with the parametric map and an
#: arbitrary mechanical loss; with a CSV map only if its values are negative, since T_map ≥ 0 and
#: P_CDM ≥ 0 make P ≥ 0)
RESIDUAL_SETS = [(PR, pr_params(m, k), True) for m in MODELS for k in CDM]
RESIDUAL_SETS += [(MR, mr_params(t, k, t_n), t == "negative")
                  for t in ("csv", "signed", "negative") for k in CDM for t_n in (0.0, 26.0)]


@pytest.mark.parametrize("ref, params, clips", RESIDUAL_SETS)
def test_residual_laws_agree_everywhere(ref: str, params: dict[str, float], clips: bool):
    """Residual currents at the edge grid and 300 random points, with the consistent mechanical
    loss (the loss law's value, as in a model) and with an arbitrary one (negative powers: clipped)."""
    loss_ref = PL if ref == PR else ML
    loss_params = ({"w_eps": params["w_eps"], "split": params["split"], **{k: params[k] for k in MODELS["loom_IE3"]}}
                   if ref == PR else {"w_eps": params["w_eps"], **LossMap.from_params(params).params()})
    loss = bind(loss_ref, **loss_params)
    py, c = bind(ref, **params), c_of(ref, params)
    rng = np.random.default_rng(11)
    w_scale = params.get("w_N", 200.0)
    t_scale = params["P_N"] / params["w_N"] if "P_N" in params else 40.0
    clipped = 0
    for w, t1 in sweep_points(3, 300, w_scale, t_scale):
        for mech_loss in (loss(w, t1), float(rng.normal(0.0, t_scale))):
            for u in (560.0, float(rng.uniform(300.0, 700.0))):
                args = (u, w, t1, mech_loss)
                expected = py(*args)
                clipped += expected == 0.0 and w != 0.0
                assert_agree(ref, params, args, expected, c(*args))
    assert clipped > 0 or not clips  # the max(P, 0) clip was exercised


def test_non_finite_residual_arguments():
    """The parametric residual propagates NaN (as Python does). The map residual's Python closure
    raises IndexError on a NaN lookup (bisect runs off the table); the twin returns NaN instead —
    a RHS must not raise, and NaN is what the integrator rejects."""
    nan = math.nan
    for args in ((560.0, nan, 10.0, 0.1), (560.0, 10.0, nan, 0.1), (560.0, 10.0, 10.0, nan)):
        assert math.isnan(bind(PR, **pr_params())(*args))
        assert math.isnan(c_of(PR, pr_params())(*args))
        with pytest.raises(IndexError):
            bind(MR, **mr_params())(*args)
        assert math.isnan(c_of(MR, mr_params())(*args))
    # ±inf speed is finite-clamped by the map, the law returns inf·0 = NaN in both
    for args in ((560.0, math.inf, 10.0, 0.1), (560.0, -math.inf, 10.0, 0.1)):
        assert_agree(MR, mr_params(), args, bind(MR, **mr_params())(*args), c_of(MR, mr_params())(*args))


def test_blocks_carry_the_solver_constants():
    """The loss blocks start with LOCAL_MAX_ITER, LOCAL_RTOL, LOCAL_MAX_EXPAND (bgdsl.constants), so
    the C iteration cannot run with other limits than solve_shaft_torque."""
    for ref, params in ((PL, pl_params()), (ML, ml_params())):
        assert packed(ref, params)[:3].tolist() == [LOCAL_MAX_ITER, LOCAL_RTOL, LOCAL_MAX_EXPAND]


# ---------------------------------------------------------------- the loom's own parameters


LOOM = Path(__file__).resolve().parents[1] / "models" / "loom.bg"


def _motor_binds(variant: str) -> list[tuple[str, dict[str, float]]]:
    """The motor `rt.bind(ref, **params)` calls of the loom's generated code for `variant`."""
    from bgdsl.compiler.pipeline import compile_model

    source = compile_model(LOOM, variant).code.source
    out = []
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "bind"
                and node.args and isinstance(node.args[0], ast.Constant)
                and str(node.args[0].value).startswith("bgdsl.library.motor:")):
            out.append((node.args[0].value, {k.arg: ast.literal_eval(k.value) for k in node.keywords}))
    return out


@pytest.mark.parametrize("variant, ie", [("quick", 3), ("efficient_motor", 4)])
def test_loom_motor_binds(variant: str, ie: int):
    """The loom's motor (IE3; IE4 in efficient_motor), with the parameters its generated code binds:
    loss and residual agree along a start-up-like path (speed 0 → 2 rated, torque ± 1.5 rated)."""
    binds = _motor_binds(variant)
    refs = {ref for ref, _ in binds}
    assert refs == {PL, PR}
    assert all(p["eta_N"] == ie_efficiency(p["P_N"], ie) for _, p in binds)
    loss_params = next(p for r, p in binds if r == PL)
    res_params = next(p for r, p in binds if r == PR)
    loss, c_loss = bind(PL, **loss_params), c_of(PL, loss_params)
    res, c_res = bind(PR, **res_params), c_of(PR, res_params)
    t_n = loss_params["P_N"] / loss_params["w_N"]
    for w in np.linspace(-0.2 * W_N, 2.0 * W_N, 97):
        for t1 in np.linspace(-1.5 * t_n, 1.5 * t_n, 13):
            w, t1 = float(w), float(t1)
            mech = loss(w, t1)
            assert_agree(PL, loss_params, (w, t1), mech, c_loss(w, t1))
            args = (res_params["u_dc"], w, t1, mech)
            assert_agree(PR, res_params, args, res(*args), c_res(*args))
