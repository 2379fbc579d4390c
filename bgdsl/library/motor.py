"""Drive motors: `motor.ideal` (a torque source) and `motor.map` (loss map + converter).

Interface of every motor implementation: port `shaft` (rotational, free causality), signal input
`command` — the torque demand T1 [N·m] (the electromagnetic torque the drive is asked for, e.g. a
speed controller's output). Optional outputs, provided when the component declares them:
`T_shaft` (T2), `T_loss` (mechanical loss torque), `P_loss` (all losses, converter included) and
`P_el` (electrical input power).

`motor.map` structure (all in the instance, no port besides `shaft`):

    src : MSe(T1) → j(1) → shaft          T1 = command, clamped to ±T_max when T_max > 0
                    j → loss : R(e = L(ω, T1))
    dc : Se(U_dc) → elec : R(f = P_res/U_dc)

The shaft torque follows the paper's implicit relation (loss torque opposing the rotation)

    T2 = T1 − L(ω, T2)

solved *inside* the law of `loss` (a scalar, safeguarded Newton/bisection with a bracket, at most
LOCAL_MAX_ITER iterations; no root → the least-residual point; never raises), so no algebraic loop
reaches the global equations: `loss` needs only its own flow ω and the signal T1. L is
  CSV torque map   L = T_map(|ω|, T2)·tanh(ω/ε)                   (the paper's form)
  parametric map,  loss_split = "mechanical" (default): L = T_fw(|ω|)·tanh(ω/ε), friction and
                   windage only — the rest of the map (copper, iron, stray load) is electrical;
                   loss_split = "torque" (the paper's lumping): L = P_loss(|ω|, T2)·ω/(ω² + ε²·
                   exp(−(ω/ε)²)) (passive, smooth, no division by zero; the
                   literal P/(ω + gauss) is singular at ω ≈ −0.65ε). Since P_loss ≠ 0 at ω = 0
                   (copper losses under torque), this torque peaks at ≈ 0.73·P_loss/ε near
                   standstill — a motor cannot start against it: a mode for runs at speed.
Whatever L takes, the rest is electrical: the branch dc → elec draws P_res = P_loss(ω, T2) − L·ω +
P_CDM ≥ 0 from the DC link (losses that do not vanish at standstill belong on the electrical port,
not on the shaft). So at every speed, standstill
included: supplied = T1·ω + P_res (the electrical input), dissipated = P_loss + P_CDM, shaft power
= T2·ω, exactly — the split only decides how the torque demand maps to the shaft torque.

Parametric IE-class model (the five loss groups of IEC 60034-2-1: stator and rotor copper, iron,
friction and windage, stray load; the shares and shape parameters are this library's estimates),
τ = T2/T_N, x = |ω|/ω_N, flux factor φ = min(1, 1/x):
  P_L,N = P_N·(1/η_N − 1);  η_N from the EU 2019/1781 4-pole polynomial of the IE class unless given
  P_cu,s = s_cus·P_L,N·(i0²·φ² + (1 − i0²)·τ²/φ²)   P_cu,r = s_cur·P_L,N·τ²/φ²   P_LL = s_ll·P_L,N·τ²/φ²
  P_fe   = s_fe·P_L,N·(k_h·x + (1 − k_h)·x²)·φ²     P_fw  = s_fw·P_L,N·(a·x + (1 − a)·x³)
Above base speed (x > 1) the flux falls as 1/x: magnetising current ∝ φ, torque current ∝ τ/φ,
iron loss ∝ B² (hysteresis ∝ f·B², eddy ∝ f²·B²). The shares sum to 1, so the rated point
(x = 1, τ = 1) loses exactly P_L,N: the map reproduces η_N by construction.
Converter (an estimate; IEC 61800-9-2 / EN 50598-2 define the CDM losses at standard points):
  P_CDM = P0 + k1·i + k2·i², i = I/I_N = √(i0²·φ² + (1 − i0²)·τ²/φ²).
"""

from __future__ import annotations

import bisect
import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING

from bgdsl.constants import LOCAL_MAX_EXPAND, LOCAL_MAX_ITER, LOCAL_RTOL
from bgdsl.ir import bondgraph as bg
from bgdsl.ir.registry import Implementation, ParamSpec, PortSpec
from bgdsl.library.args import choice, number, text
from bgdsl.units import DIMENSIONLESS, POWER, TORQUE, VOLTAGE, Dim

if TYPE_CHECKING:
    from bgdsl.ir.expand import ExpandContext

ROT = PortSpec("rotational")
ANGULAR_VELOCITY = Dim(time=-1)
OUTPUTS = ("T_shaft", "T_loss", "P_loss", "P_el")

#: IEC 60034-30 / EU 2019/1781 4-pole efficiency polynomials, η[%] = A·x³ + B·x² + C·x + D with
#: x = log10(P_N / 1 kW), valid 0.75–200 kW (legislation.gov.uk, UKSI 2021/745 Schedule 16, Table 28,
#: which transposes EU 2019/1781).
IE_POLYNOMIALS = {2: (0.0278, -1.9247, 10.4395, 80.9761), 3: (0.0773, -1.8951, 9.2984, 83.7025),
                  4: (0.2412, -2.3608, 8.446, 86.8321)}
#: IEC 60034-30 minimum efficiencies, 50 Hz, 4-pole, [%] (as reproduced in a Siemens information sheet on
#: IEC 60034-30:2008) — for tests and reports.
IE3_4POLE_TABLE = {3000.0: 87.7, 4000.0: 88.6, 5500.0: 89.6, 7500.0: 90.4}
#: Loss shares at the rated point (estimates for a 3–7.5 kW motor, inside the ranges a summary of
#: IEC 61972 gives for a 4-pole 75 kW motor: stator copper, rotor copper, iron, friction and
#: windage, stray load) and the shape parameters of the map.
DEFAULT_SHARES = {"s_cus": 0.35, "s_cur": 0.20, "s_fe": 0.20, "s_fw": 0.10, "s_ll": 0.15}


def ie_efficiency(p_rated: float, ie_class: int = 3) -> float:
    """Rated efficiency (fraction) of a 4-pole motor of IE class 2, 3 or 4 from the EU polynomial."""
    a, b, c, d = IE_POLYNOMIALS[ie_class]
    x = math.log10(p_rated / 1000.0)
    return (((a * x + b) * x + c) * x + d) / 100.0


# ---------------------------------------------------------------- the implicit shaft-torque solve


def solve_shaft_torque(t1: float, w: float, loss) -> tuple[float, bool]:
    """T2 with T2 + L(w, T2) = t1, where L(w, T) has the sign of w (a loss opposing the motion).

    h(T) = s·(T + L(w, T) − t1), s = sgn(w), is ≥ 0 at T = t1, so the root lies on the side
    T = t1 − s·d, d ≥ 0. The step d starts at |L(w, t1)| and doubles (at most LOCAL_MAX_EXPAND
    times) until h ≤ 0; the bracket is then closed by Newton steps (finite-difference slope) that
    fall back to bisection whenever they would leave it, at most LOCAL_MAX_ITER iterations. Without
    a sign change (a loss that grows faster than the torque: deep braking of the parametric map at
    low speed) a golden-section search returns the point of least residual. Returns (T2,
    converged); never raises —
    non-finite inputs give (t1, False)."""
    if not (math.isfinite(t1) and math.isfinite(w)):
        return t1, False
    s = 1.0 if w >= 0.0 else -1.0
    scale = 1.0 + abs(t1)

    def h(x: float) -> float:
        value = s * (x + loss(w, x) - t1)
        return value if math.isfinite(value) else math.inf

    hi, f_hi = t1, h(t1)
    if f_hi <= LOCAL_RTOL * scale:
        return t1, True
    steps = [(0.0, f_hi)]
    d = f_hi
    lo = f_lo = None
    for _ in range(LOCAL_MAX_EXPAND):
        x = t1 - s * d
        fx = h(x)
        steps.append((d, fx))
        if fx <= 0.0:
            lo, f_lo = x, fx
            break
        d *= 2.0
    if lo is None:
        return _least_residual(steps, t1, s, h), False
    if f_lo == 0.0:
        return lo, True
    assert f_lo is not None  # set together with lo
    a, fa, b, fb = lo, f_lo, hi, f_hi  # h(a) < 0 < h(b)
    x = a - fa * (b - a) / (fb - fa)
    for _ in range(LOCAL_MAX_ITER):
        fx = h(x)
        if abs(fx) <= LOCAL_RTOL * scale:
            return x, True
        if fx < 0.0:
            a, fa = x, fx
        else:
            b, fb = x, fx
        step = 1e-7 * (abs(x) + scale)
        slope = (h(x + step) - fx) / step
        xn = x - fx / slope if slope != 0.0 and math.isfinite(slope) else math.nan
        if not (min(a, b) < xn < max(a, b)):
            xn = 0.5 * (a + b)
        x = xn
        if abs(b - a) <= LOCAL_RTOL * scale:
            return x, True
    return x, False


def _least_residual(steps: list[tuple[float, float]], t1: float, s: float, h) -> float:
    """No sign change: golden-section search for the least h (> 0) between the neighbours of the
    best step tried, LOCAL_MAX_ITER iterations; returns that point (the 'sane fallback')."""
    k = min(range(len(steps)), key=lambda i: steps[i][1])
    a = steps[k - 1][0] if k > 0 else 0.0
    b = steps[k + 1][0] if k + 1 < len(steps) else steps[k][0]
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = h(t1 - s * c), h(t1 - s * d)
    for _ in range(LOCAL_MAX_ITER):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = h(t1 - s * c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = h(t1 - s * d)
    best = min(((steps[k][1], steps[k][0]), (fc, c), (fd, d)))
    return t1 - s * best[1]


# ---------------------------------------------------------------- the parametric loss map


class ParametricLosses:
    """P_loss(|ω|, T) of the IE-class model in the module docstring, constants precomputed."""

    def __init__(self, P_N: float, w_N: float, eta_N: float, s_cus: float, s_cur: float, s_fe: float,
                 s_fw: float, s_ll: float, i0: float, k_h: float, a_fw: float):
        self.P_N, self.w_N, self.eta_N, self.i0 = P_N, w_N, eta_N, i0
        self.T_N = P_N / w_N
        self.P_LN = P_N * (1.0 / eta_N - 1.0)
        pl = self.P_LN
        self._mag = s_cus * pl * i0 * i0
        self._tq = (s_cus * (1.0 - i0 * i0) + s_cur + s_ll) * pl
        self._fe = (s_fe * pl * k_h, s_fe * pl * (1.0 - k_h))
        self._fw = (s_fw * pl * a_fw, s_fw * pl * (1.0 - a_fw))

    def __call__(self, w_abs: float, torque: float) -> float:
        x = w_abs / self.w_N
        tau = torque / self.T_N
        if x <= 1.0:
            return (self._mag + self._tq * tau * tau + self._fe[0] * x + self._fe[1] * x * x
                    + x * (self._fw[0] + self._fw[1] * x * x))
        phi2 = 1.0 / (x * x)
        return (self._mag * phi2 + self._tq * tau * tau / phi2 + self._fe[0] / x + self._fe[1]
                + x * (self._fw[0] + self._fw[1] * x * x))

    def fw_torque_coefficients(self) -> tuple[float, float]:
        """(c0, c2) of the friction and windage torque P_fw/|ω| = c0 + c2·x²."""
        return self._fw[0] / self.w_N, self._fw[1] / self.w_N

    def current(self, w_abs: float, torque: float) -> float:
        """Per-unit stator current I/I_N."""
        x = w_abs / self.w_N
        phi2 = 1.0 if x <= 1.0 else 1.0 / (x * x)
        tau = torque / self.T_N
        return math.sqrt(self.i0 * self.i0 * phi2 + (1.0 - self.i0 * self.i0) * tau * tau / phi2)

    def efficiency(self, w: float, torque: float) -> float:
        p = torque * w
        return p / (p + self(abs(w), torque)) if p > 0 else 0.0


def _safe_torque(p_loss: float, w: float, eps2: float, inv_eps2: float) -> float:
    """P·ω/(ω² + ε²·exp(−ω²/ε²)), a passive, smooth P/ω — P/|ω|·sgn(ω) for |ω| ≫ ε, P·ω/ε² near 0."""
    return p_loss * w / (w * w + eps2 * math.exp(-w * w * inv_eps2))


def parametric_model(P_N: float, w_N: float, eta_N: float, s_cus: float, s_cur: float, s_fe: float, s_fw: float,
                     s_ll: float, i0: float, k_h: float, a_fw: float) -> ParametricLosses:
    return ParametricLosses(P_N, w_N, eta_N, s_cus, s_cur, s_fe, s_fw, s_ll, i0, k_h, a_fw)


def _parametric_mech(w_eps: float, split: float, **kw: float):
    """The mechanical loss torque L(ω, T2) of the parametric map and the model itself.
      split 0 "mechanical": friction and windage only, T_fw = P_fw/|ω| = s_fw·P_L,N/ω_N·(a + (1 − a)·x²)
                            (bounded at standstill) times tanh(ω/ε) — the physical split: copper, iron and
                            stray-load losses are electrical and go to the DC link;
      split 1 "torque":     the whole P_loss(|ω|, T2) as a torque (the paper's form), through the safe
                            conversion P·ω/(ω² + ε²·exp(−ω²/ε²)). Near standstill that torque reaches
                            ≈ 0.73·P_loss/ε, which a real motor does not have: use it for runs at speed."""
    model = parametric_model(**kw)
    eps2, inv_eps2, inv_eps = w_eps * w_eps, 1.0 / (w_eps * w_eps), 1.0 / w_eps
    if split > 0.5:
        def mech(w: float, torque: float) -> float:
            return _safe_torque(model(abs(w), torque), w, eps2, inv_eps2)
    else:
        c0, c2 = model.fw_torque_coefficients()

        def mech(w: float, torque: float) -> float:
            x = w / model.w_N
            return (c0 + c2 * x * x) * math.tanh(w * inv_eps)

    return model, mech


def _loss_law(mech):
    """L(ω, T1) = T1 − T2 with T2 from the implicit shaft-torque equation (`solve_shaft_torque`),
    memoised for the last (ω, T1): the generated code asks for it more than once per evaluation."""
    memo = [math.nan, math.nan, 0.0]

    def law(w: float, t1: float) -> float:
        if w == memo[0] and t1 == memo[1]:
            return memo[2]
        t2, _ok = solve_shaft_torque(t1, w, mech)
        memo[:] = (w, t1, t1 - t2)
        return t1 - t2

    return law


def parametric_loss(w_eps: float, split: float, **kw: float):
    """The law of `loss`: L(ω, T1) = T1 − T2(T1, ω)."""
    _model, mech = _parametric_mech(w_eps, split, **kw)
    return _loss_law(mech)


def parametric_residual(w_eps: float, split: float, u_dc: float, P0: float, k1: float, k2: float, **kw: float):
    """The law of `elec`: current P_res/U with P_res = P_loss(ω, T2) − L·ω + P_CDM(T2) ≥ 0."""
    model = parametric_model(**kw)
    cdm = P0 or k1 or k2

    def law(u: float, w: float, t1: float, mech_loss: float) -> float:
        t2 = t1 - mech_loss
        p = model(abs(w), t2) - mech_loss * w
        if cdm:
            i = model.current(abs(w), t2)
            p += P0 + (k1 + k2 * i) * i
        return max(p, 0.0) / u

    return law


# ---------------------------------------------------------------- CSV torque-loss maps


class LossMap:
    """A loss torque T_map(ω, T) on a grid, bilinear, clamped at the edges. An axis whose first
    value is ≥ 0 is read with |ω| (|T|): the map is then taken as symmetric in that variable."""

    def __init__(self, speeds, torques, values):
        self.w, self.t, self.v = list(speeds), list(torques), [list(r) for r in values]
        self.abs_w, self.abs_t = self.w[0] >= 0.0, self.t[0] >= 0.0

    @staticmethod
    def _cell(axis: list[float], x: float) -> tuple[int, float]:
        if x <= axis[0]:
            return 0, 0.0
        if x >= axis[-1]:
            return len(axis) - 2, 1.0
        i = bisect.bisect_right(axis, x) - 1
        return i, (x - axis[i]) / (axis[i + 1] - axis[i])

    def __call__(self, w: float, torque: float) -> float:
        i, fw = self._cell(self.w, abs(w) if self.abs_w else w)
        j, ft = self._cell(self.t, abs(torque) if self.abs_t else torque)
        v = self.v
        lo = v[i][j] + (v[i][j + 1] - v[i][j]) * ft
        hi = v[i + 1][j] + (v[i + 1][j + 1] - v[i + 1][j]) * ft
        return lo + (hi - lo) * fw

    def params(self) -> dict[str, float]:
        """The map as float keyword parameters of a library factory (generated code carries only floats)."""
        out = {"nw": float(len(self.w)), "nt": float(len(self.t))}
        out.update({f"w{i}": x for i, x in enumerate(self.w)})
        out.update({f"t{j}": x for j, x in enumerate(self.t)})
        out.update({f"v{i}_{j}": x for i, row in enumerate(self.v) for j, x in enumerate(row)})
        return out

    @classmethod
    def from_params(cls, kw: dict[str, float]) -> LossMap:
        nw, nt = int(kw["nw"]), int(kw["nt"])
        return cls([kw[f"w{i}"] for i in range(nw)], [kw[f"t{j}"] for j in range(nt)],
                   [[kw[f"v{i}_{j}"] for j in range(nt)] for i in range(nw)])


class MapError(ValueError):
    """A loss map that cannot be used; `line` is the file line (1-based) when one is at fault."""

    def __init__(self, message: str, line: int | None = None):
        super().__init__(message if line is None else f"line {line}: {message}")
        self.message, self.line = message, line


def read_loss_map(path: str | Path) -> LossMap:
    """Read and validate a loss-torque map CSV (SI units; UTF-8 text, a regular file of at most
    `bgdsl.paths.MAX_TABLE_BYTES`):

        # comment lines start with '#'
        speed_rad_s, -40, -20, 0, 20, 40        ← first cell a label, then the torque axis [N·m]
        0,    1.2, 0.8, 0.5, 0.8, 1.2            ← speed [rad/s], then T_loss [N·m] per torque
        100,  ...

    Both axes strictly increasing with at least two points, every value finite and ≥ 0. Raises
    MapError naming the file line at fault."""
    from bgdsl.paths import MAX_TABLE_BYTES, InputRefused, read_text

    try:
        text = read_text(path, MAX_TABLE_BYTES)
    except OSError as exc:
        raise MapError(f"cannot read the file ({exc.strerror or exc})") from None
    except InputRefused as exc:
        raise MapError(exc.message if exc.line else f"the file is not read: {exc.message}", exc.line) from None
    try:
        rows = [(n, r) for n, line in enumerate(text.split("\n"), start=1)
                for r in csv.reader([line]) if r and not r[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise MapError(f"not CSV text ({exc})") from None
    if len(rows) < 3:
        raise MapError("a loss map needs a header row and at least two speed rows")

    def num(cell: str, line: int, where: str) -> float:
        shown = cell.strip()[:40]
        try:
            x = float(cell)
        except ValueError:
            raise MapError(f"{where}: `{shown}` is not a number", line) from None
        if not math.isfinite(x):
            raise MapError(f"{where}: `{shown}` is not finite (NaN/inf)", line)
        return x

    head_line, head = rows[0]
    torques = [num(c, head_line, f"header, column {k + 2}") for k, c in enumerate(head[1:])]
    if len(torques) < 2:
        raise MapError("the torque axis (header row) needs at least two values", head_line)
    speeds, values = [], []
    for line, row in rows[1:]:
        if len(row) != len(torques) + 1:
            raise MapError(f"the row has {len(row) - 1} values, the header has {len(torques)} torques", line)
        speeds.append(num(row[0], line, "speed"))
        vals = [num(c, line, f"column {k + 2}") for k, c in enumerate(row[1:])]
        if any(v < 0 for v in vals):
            raise MapError("a loss torque is negative", line)
        values.append(vals)
    if any(b <= a for a, b in zip(torques, torques[1:])):
        raise MapError("the torque axis is not strictly increasing", head_line)
    for (line, _row), a, b in zip(rows[2:], speeds, speeds[1:]):
        if b <= a:
            raise MapError(f"the speed axis is not strictly increasing ({b:g} after {a:g})", line)
    return LossMap(speeds, torques, values)


def map_loss(w_eps: float, **kw: float):
    """The law of `loss` for a CSV map: L(ω, T1) = T1 − T2, T2 = T1 − T_map(|ω|, T2)·tanh(ω/ε)."""
    table = LossMap.from_params(kw)
    inv = 1.0 / w_eps
    def mech(w: float, torque: float) -> float:
        return table(w, torque) * math.tanh(w * inv)

    return _loss_law(mech)


def map_residual(w_eps: float, u_dc: float, P0: float, k1: float, k2: float, i0: float, T_N: float, **kw: float):
    """The law of `elec` for a CSV map: P_res = T_map·|ω|·(1 − tanh(|ω|/ε)) + P_CDM."""
    table = LossMap.from_params(kw)
    inv = 1.0 / w_eps

    def law(u: float, w: float, t1: float, mech_loss: float) -> float:
        t2 = t1 - mech_loss
        aw = abs(w)
        p = table(w, t2) * aw * (1.0 - math.tanh(aw * inv))
        if (P0 or k1 or k2) and T_N > 0:
            tau = t2 / T_N
            i = math.sqrt(i0 * i0 + (1.0 - i0 * i0) * tau * tau)
            p += P0 + (k1 + k2 * i) * i
        return max(p, 0.0) / u

    return law


# ---------------------------------------------------------------- expansion


def _command(ctx: ExpandContext) -> bg.FExpr:
    t_max = number(ctx, "T_max", 0.0, TORQUE, lo=0.0)
    cmd = ctx.input("command")
    if t_max > 0:
        cmd = bg.FCall("max", (bg.FConst(-t_max), bg.FCall("min", (cmd, bg.FConst(t_max)))))
    return cmd


def _ideal(ctx: ExpandContext) -> None:
    t1 = _command(ctx)
    ctx.element("src", "MSe", t1)
    ctx.bond("src", "shaft")
    _outputs(ctx, t1, bg.FConst(0.0), bg.FConst(0.0), ctx.port_var("shaft", "f"), None)


def _outputs(ctx: ExpandContext, t1, mech_loss, p_loss, w, p_el) -> None:
    values = {"T_shaft": bg.FBin("-", t1, mech_loss), "T_loss": mech_loss, "P_loss": p_loss,
              "P_el": p_el if p_el is not None else bg.FBin("*", t1, w)}
    for name in OUTPUTS:
        if name in ctx.outputs:
            ctx.output(name, values[name])


def _map(ctx: ExpandContext) -> None:
    t1 = _command(ctx)
    w_eps = number(ctx, "w_eps", 0.5, ANGULAR_VELOCITY, lo=0.0, lo_open=True)
    u_dc = number(ctx, "U_dc", 560.0, VOLTAGE, lo=0.0, lo_open=True)
    i0 = number(ctx, "i0", 0.45, DIMENSIONLESS, lo=0.0, hi=1.0, hi_open=True)
    cdm = {"P0": number(ctx, "cdm_P0", 0.0, POWER, lo=0.0), "k1": number(ctx, "cdm_k1", 0.0, POWER, lo=0.0),
           "k2": number(ctx, "cdm_k2", 0.0, POWER, lo=0.0)}
    file = text(ctx, "file")
    if file is not None:
        path = ctx.resolve_path(file)
        if path is None:
            tried = ", ".join(str(d / file) for d in ctx.search_dirs)
            raise ctx.fail(f"loss map `{file}` not found (looked for {tried})",
                           help="a relative path starts at the folder of the model file that declares the "
                                "instance, then at that of the file that declares the component")
        try:
            table = read_loss_map(path)
        except MapError as exc:
            raise ctx.fail(f"loss map `{file}`, {exc}" if exc.line else f"loss map `{file}`: {exc}",
                           help=f"file {path}; format: see bgdsl.library.motor.read_loss_map") from None
        t_n = number(ctx, "T_rated", 0.0, TORQUE, lo=0.0)
        if (cdm["k1"] or cdm["k2"]) and t_n <= 0:
            raise ctx.fail("converter losses k1, k2 need the rated torque `T_rated` with a CSV map")
        mech_ref, mech_params = "bgdsl.library.motor:map_loss", {"w_eps": w_eps, **table.params()}
        res_ref = "bgdsl.library.motor:map_residual"
        res_params = {"w_eps": w_eps, "u_dc": u_dc, "i0": i0, "T_N": t_n, **cdm, **table.params()}
    else:
        p_n = number(ctx, "P_rated", None, POWER, lo=0.0, lo_open=True)
        w_n = number(ctx, "n_rated", 1460.0 * math.pi / 30.0, ANGULAR_VELOCITY, lo=0.0, lo_open=True)
        ie = choice(ctx, "ie_class", "IE3", ("IE2", "IE3", "IE4"))
        eta_default = ie_efficiency(p_n, int(ie[2])) if 750.0 <= p_n <= 200e3 else None
        if eta_default is None and "eta_rated" not in ctx.params:
            raise ctx.fail(f"P_rated = {p_n:g} W is outside 0.75–200 kW, where the IE polynomials hold",
                           help="give `eta_rated`")
        eta_n = number(ctx, "eta_rated", eta_default, DIMENSIONLESS, lo=0.5, hi=1.0, hi_open=True)
        shares = {k: number(ctx, k, v, DIMENSIONLESS, lo=0.0, hi=1.0) for k, v in DEFAULT_SHARES.items()}
        if abs(sum(shares.values()) - 1.0) > 1e-9:
            raise ctx.fail(f"the loss shares s_cus + s_cur + s_fe + s_fw + s_ll must sum to 1, "
                           f"they sum to {sum(shares.values()):.6g}")
        model = {"P_N": p_n, "w_N": w_n, "eta_N": eta_n, **shares, "i0": i0,
                 "k_h": number(ctx, "k_h", 0.7, DIMENSIONLESS, lo=0.0, hi=1.0),
                 "a_fw": number(ctx, "a_fw", 0.4, DIMENSIONLESS, lo=0.0, hi=1.0)}
        split = 1.0 if choice(ctx, "loss_split", "mechanical", ("mechanical", "torque")) == "torque" else 0.0
        mech_ref, mech_params = "bgdsl.library.motor:parametric_loss", {"w_eps": w_eps, "split": split, **model}
        res_ref = "bgdsl.library.motor:parametric_residual"
        res_params = {"w_eps": w_eps, "split": split, "u_dc": u_dc, **cdm, **model}
    ctx.element("src", "MSe", t1)
    ctx.element("j", "1")
    ctx.bond("src", "j")
    ctx.bond("j", "loss")
    ctx.bond("j", "shaft")
    ctx.element("loss", "R", law=("e", "f", ctx.ext(mech_ref, mech_params, ctx.law_var("f"), t1)))
    w, mech_loss = ctx.var("loss", "f"), ctx.var("loss", "e")
    ctx.element("dc", "Se", u_dc)
    ctx.bond("dc", "elec")
    ctx.element("elec", "R", law=("f", "e", ctx.ext(res_ref, res_params, ctx.law_var("e"), w, t1, mech_loss)))
    p_res = bg.FBin("*", ctx.var("elec", "e"), ctx.var("elec", "f"))
    p_loss = bg.FBin("+", bg.FBin("*", mech_loss, w), p_res)
    _outputs(ctx, t1, mech_loss, p_loss, w, bg.FBin("+", bg.FBin("*", t1, w), p_res))


_IN = ("command",)
_T_MAX = ParamSpec("T_max", "N*m", "0 N*m", "torque limit: the demand is clamped to ±T_max; 0: none")
_SHARE_MEANING = {"s_cus": "stator copper", "s_cur": "rotor copper", "s_fe": "iron", "s_fw": "friction and windage",
                  "s_ll": "stray load"}
_MAP_PARAMS = (
    ParamSpec("P_rated", "W", "", "rated shaft power; > 0; the IE-class polynomial holds from 0.75 to 200 kW"),
    ParamSpec("n_rated", "rad/s", "1460 rpm", "rated (base) speed; > 0"),
    ParamSpec("eta_rated", "", "", "rated efficiency; default: the IE-class minimum (4-pole, 50 Hz); 0.5 to < 1"),
    ParamSpec("ie_class", "", '"IE3"', "efficiency class for the default eta_rated: IE2 | IE3 | IE4"),
    *(ParamSpec(k, "", f"{v:g}", f"share of the {_SHARE_MEANING[k]} loss in the rated loss; 0 to 1, the five "
                "shares sum to 1") for k, v in DEFAULT_SHARES.items()),
    ParamSpec("i0", "", "0.45", "magnetising current over rated current; 0 to < 1 (0.4 to 0.55 typical)"),
    ParamSpec("k_h", "", "0.7", "hysteresis part of the iron loss (the rest: eddy currents); 0 to 1"),
    ParamSpec("a_fw", "", "0.4", "part of friction and windage linear in speed (the rest: cubic, the fan); 0 to 1"),
    ParamSpec("loss_split", "", '"mechanical"', "mechanical: only friction and windage act as shaft torque, the "
              "rest is electrical; torque: all losses as one loss torque"),
    ParamSpec("file", "", "", "CSV loss-torque map T(|ω|, T2) instead of the parametric model"),
    ParamSpec("T_rated", "N*m", "0 N*m", "rated torque; needed with `file` for the converter's current"),
    ParamSpec("w_eps", "rad/s", "0.5 rad/s", "speed scale of the smooth sign of the loss torque; > 0"),
    ParamSpec("U_dc", "V", "560 V", "DC link voltage; > 0"),
    ParamSpec("cdm_P0", "W", "0 W", "converter idle losses (control, fan); ≥ 0"),
    ParamSpec("cdm_k1", "W", "0 W", "converter losses linear in the current, at rated current; ≥ 0"),
    ParamSpec("cdm_k2", "W", "0 W", "converter losses quadratic in the current, at rated current; ≥ 0"),
    _T_MAX,
)
IMPLEMENTATIONS = (
    Implementation("motor.ideal", {"shaft": ROT}, inputs=_IN, outputs=OUTPUTS, params=(_T_MAX,),
                   doc="ideal torque source: shaft torque = command (clamped to ±T_max when T_max > 0)",
                   expand=_ideal, power_terms=("supply",)),
    Implementation("motor.map", {"shaft": ROT}, inputs=_IN, outputs=OUTPUTS,
                   params=_MAP_PARAMS,
                   doc="motor + converter with a loss map: parametric IE-class model calibrated to "
                       "P_rated, n_rated, eta_rated (default: the IE-class 4-pole polynomial), or a CSV "
                       "loss-torque map (`file`); T2 = T1 − L(ω, T2) solved locally; converter losses "
                       "P0 + k1·i + k2·i² and standstill losses on the DC link",
                   expand=_map, power_terms=("supply", "dissipate")),
)
