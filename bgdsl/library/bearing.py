"""Rolling bearings: `bearing.ideal`, `bearing.skf` (the SKF four-component model), `bearing.map`.

Interface of every bearing implementation: port `shaft` (rotational, free causality: the flow is
the shaft speed ω [rad/s] relative to the housing, the effort the friction torque T [N·m]; power
into the bearing T·ω ≥ 0), signal inputs `Fr`, `Fa` [N] (optional: an undeclared input is 0; the
sign is the mechanism frame's, the model uses |Fr|, |Fa|), optional output `T_loss` [N·m] (= T,
provided when the component declares it). Each fidelity is one resistor `r` with the law
`e = T(f)`: flow in, effort out, so every fidelity has the same causality and the same states, and
the ledger counts ∫T·ω dt as the bearing's dissipation like any R.

Sign and standstill: T = M(|ω|, |Fr|, |Fa|)·tanh(ω/ε), ε = `eps` (default `EPS_SPEED`). M is the
loss moment of the steady SKF model at speed |ω|; the tanh makes the law smooth and odd with no
division (the loss is written as a torque, so no P/ω is needed). T·ω ≥ 0 for every ω.

SKF model (SKF Rolling bearings catalogue PUB BU/P1 10000 EN, 2013 / 17000 EN, 2018, "The SKF model for calculating
the frictional moment"), in SKF units inside (n r/min, ν mm²/s, d, D, d_m, H mm, F N, M N·mm):

    M      = φ_ish·φ_rs·M_rr + M_sl + M_seal + M_drag
    M_rr   = G_rr·(ν·n)^0.6
    φ_ish  = 1 / (1 + 1.84e-9·(n·d_m)^1.28·ν^0.64)
    φ_rs   = exp(−K_rs·ν·n·(d + D)·sqrt(K_Z / (2·(D − d))))
    M_sl   = G_sl·μ_sl,  μ_sl = φ_bl·μ_bl + (1 − φ_bl)·μ_EHL,  φ_bl = exp(−2.6e-8·(n·ν)^1.4·d_m)
    M_seal = K_S1·d_s^β + K_S2   (both sides sealed; one side: half)
    M_drag = 0.4·V_M·K_ball·d_m^5·n² + 1.093e-7·n²·d_m³·(n·d_m²·f_t/ν)^−1.379·R_s   (ball)
             4·V_M·K_roll·C_w·B·d_m^4·n² + (the same second term)                 (roller)

G_rr, G_sl per type (SKF 10000 EN, the geometric and load variables of radial bearings): deep
groove ball (the catalogue's series: 60, 618, 619, 160, 62, 63, 64 …), angular contact ball
(72xx/73xx B = BECBP rows, AC = ACCBM rows), cylindrical roller (NU/NJ/NUP/N 2xx, 3xx, 10xx,
22xx). The bearing rows and the R/S and seal constants are the CSV tables of bgdsl/library/data,
read by bgdsl/library/bearing_catalogue.py.

Readings taken where SKF's text leaves a choice (and why):
 1. φ_ish and φ_rs multiply only M_rr (as SKF states); the constants are the literal 1.84e-9, 2.6e-8,
    K_rs = 6e-8 / 3e-8 — not the `6 * 10e-8` (ten times too large) seen in one public implementation.
 2. μ_bl is one constant (default 0.12, the later SKF document); SKF's 0.15 "at n = 0" is not
    switched in, since a jump of μ_bl at standstill would make T discontinuous. Give
    `mu_bl = 0.15` for a breakaway study.
 3. Deep groove ball bearings: SKF's table has two rows, Fa = 0 (G_sl = S1·d_m^−0.26·Fr^5/3) and
    Fa > 0 (G_sl = S1·d_m^−0.145·(Fr^5 + S2·d_m^1.5/sin α_F·Fa^4)^1/3); the second does not tend
    to the first as Fa → 0 (d_m^−0.145 vs d_m^−0.26: a factor 1.55 for a 6206). Both rows are kept
    exactly as SKF gives them (the acceptance values need both); the Fa = 0 row is used when
    |Fa| is exactly 0, so a model whose axial load passes through zero sees M_sl step there.
    α_F = 24.6·(Fa/C0)^0.24 degrees, C0 from the bearing table, loads in N (not kN as in one public code).
 4. Integral seals (SKF 10000 EN, seal frictional moment; constants in
    bgdsl/library/data/skf_seal_constants.csv): the designation suffix selects the seal (`-2RSH` both
    sides, `-RSH` one side → 0.5·M_seal, an older SKF rule not re-checked in the current catalogue);
    Z/2Z shields and RZ non-contact seals
    have no friction. d_s: d2 for RSH/RSL, d1 (else d2) for RS1, from the row of that seal
    variant; a variant the catalogue does not list borrows it from a listed variant with the
    same seal, and an RS1 seal the open ring's d1. The RSH rows above
    D = 52 mm copy the RS1 constants in the public table and are not verified against the
    catalogue; they are used
    (the acceptance case 6208-2RSH, D = 80, needs the 52–80 row: 0.018·49.1^2.25 + 20 = 134.870).
    The one d_s of the formula is used (not d1 + d2 added, as the JRaposo tool does for RS1).
 5. Drag (SKF 10000 EN, drag losses; formulas as in JRaposo skf_model/common/frictional_moment.py) is
    computed whenever `oil_level` H > 0, independent of `lubrication`, which only
    sets K_rs (as the public code does: the acceptance case is "oil-air, oil level 20 mm"). Grease
    and oil-air lubrication have no bath, so the default is `oil_level = 0` (M_drag = 0).
    H is capped at 1.2·d_m (SKF). V_M is the digitised SKF diagram (bgdsl/library/data/
    skf_drag_vm.csv) through a PCHIP, and below its first point it falls linearly to 0 at H = 0
    (a PCHIP extrapolated there goes negative, as in the JRaposo tool at H = 0). V_M depends on H/d_m only, so it is
    computed once per bearing.
 6. Boundary dimensions of 72xx/73xx and NU 2xx/3xx/10xx/22xx are those of the 62xx/63xx/60xx/
    622xx row with the same bore code (ISO 15 dimension series 02, 03, 10, 22); their load
    ratings are not in the public source and not needed (C0 enters only the deep groove formula).
 7. K_Z = 3.1 (deep groove), 4.4 (single-row angular contact), 5.1 with K_L = 0.65
    (cylindrical roller with cage); μ_EHL = 0.05 (mineral oil), 0.02 for cylindrical rollers.

The run-time callable (`skf_torque`, bound once per bearing by the generated code) precomputes
every load-independent constant; per call it costs one log, four exp, a few powers of the loads
and a tanh, in plain `math` (its cost: docs/performance.md).
`skf_moment` is the readable reference implementation of the same model (SI in and out); the
tests hold the two together.

`bearing.map`: a loss table T(|ω|, |Fr|, |Fa|) from a CSV file (format: `load_loss_table`),
interpolated trilinearly, clamped to the grid outside it (the edge value is held: no
extrapolation), with the same tanh sign law. The table is validated when the model is compiled and
its values are embedded in the generated code, so a run never reads the file again.
"""

from __future__ import annotations

import csv
import functools
import math
import re
from bisect import bisect_right
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict

from bgdsl.ir import bondgraph as bg
from bgdsl.ir.registry import Implementation, ParamSpec, PortSpec
from bgdsl.library.args import choice, number, text
from bgdsl.library.bearing_catalogue import (
    TYPES,
    CatalogueError,
    Entry,
    catalogue,
    counterface,
    dimension_row,
    lookup,
    normalise,
    rs_constants,
    seal_rows,
)
from bgdsl.library.shaftloss import ideal_loss, loss_resistor

ROT = PortSpec("rotational")
DATA = Path(__file__).resolve().parent / "data"

#: Regularisation speed ε of T = M·tanh(ω/ε) [rad/s] (≈ 1 r/min). The torque reaches 76 % of M at
#: ω = ε and 96 % at 2ε, so the steady SKF moment is reproduced above a few rad/s, far below loom
#: shaft speeds (main shaft ≈ 63 rad/s; oscillating shafts pass through zero in milliseconds).
#: Smaller ε is closer to Coulomb friction but stiffer: dT/dω at 0 is M/ε, which with a small
#: inertia J gives a time constant J·ε/M that the integrator must resolve.
EPS_SPEED = 0.1
#: Defaults of the SKF model (SKF 10000 EN, sliding frictional moment; μ_bl 0.12 as in SKF's later
#: stand-alone document "The SKF model for calculating the frictional moment"): boundary and
#: full-film friction coefficients.
MU_BL = 0.12
MU_EHL_MINERAL = 0.05
MU_EHL_CRB = 0.02
#: K_rs by lubrication method (SKF 10000 EN, replenishment/starvation reduction factor).
K_RS = {"oil-air": 6e-8, "grease": 6e-8, "oil-bath": 3e-8, "oil-jet": 3e-8}
#: rad/s → r/min
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)

DGBB, ACBB, CRB = 0, 1, 2
KIND_NAMES = {DGBB: "deep groove ball", ACBB: "angular contact ball", CRB: "cylindrical roller"}

# K_Z, K_L (SKF: "Drag losses", table of geometric constants; public code JRaposo-m/SKF-Bearing-
# Selection-Tool, drag_loss_constants.csv)
_KZ = {DGBB: (3.1, 0.0), ACBB: (4.4, 0.0), CRB: (5.1, 0.65)}

_NON_CONTACT = ("Z", "RZ")
SEAL_CHOICES = ("auto", "none", "RSH", "2RSH", "RSL", "2RSL", "RS1", "2RS1", "LS", "2LS", "Z", "2Z", "RZ", "2RZ")


class BearingError(ValueError):
    """A bearing parameter the model cannot use (unknown designation, missing data …); `help` may
    hold a did-you-mean."""

    def __init__(self, message: str, help: str | None = None):
        super().__init__(message)
        self.help = help


# ---------------------------------------------------------------------------------- bearing data


@dataclass(frozen=True)
class BearingData:
    """One bearing: catalogue geometry in mm, C and C0 in N, SKF constants, and the seal of its suffix."""

    designation: str
    kind: int  # DGBB | ACBB | CRB
    series: str  # key of the R/S constants: "62", "618", "72B", "2" …
    d: float
    D: float
    B: float
    C: float  # N (0 when the public catalogue has no rating: angular contact, cylindrical roller)
    C0: float  # N (0 likewise: only deep groove ball bearings need it)
    entry: Entry | None  # the catalogue row (deep groove ball), for the seal counterface
    seal: str  # from the suffix: "none", "RSH", "2RSH", "Z" …

    @property
    def dm(self) -> float:
        return 0.5 * (self.d + self.D)

    @property
    def kind_name(self) -> str:
        return KIND_NAMES[self.kind]


def _rs(data: BearingData) -> tuple[float, float, float, float, float, float]:
    """R1, R2, R3, S1, S2, S3 of the bearing's series (R4, S4, S5 do not occur for these types)."""
    r1, r2, r3, _r4, s1, s2, s3, _s4, _s5 = rs_constants(TYPES[data.kind], data.series)
    return r1, r2, r3, s1, s2, s3


_ACBB_RE = re.compile(r"^(7[23])(\d\d)(BE|B|AC)[A-Z]*$")
# NU 2xx/3xx/10xx/22xx: a two-digit bore code after the dimension series (NU 2206 is series 22)
_CRB_RE = re.compile(r"^(NUP|NU|NJ|N)(10|22|2|3)(\d\d)([A-Z][A-Z0-9]*)?$")
# the deep groove series whose rows give the boundary dimensions (ISO 15 dimension series)
_SAME_DIMENSIONS = {"72": "62", "73": "63", "2": "62", "3": "63", "10": "60", "22": "622"}


def designations() -> list[str]:
    """The deep groove ball designations of the catalogue; 72xx B / NU 2xx … follow from them."""
    return sorted(catalogue().designations())


def bearing_data(designation: str) -> BearingData:
    """Parse a designation: `6205`, `61811-2RS1`, `6208-RSH`, `6310 M`, `7206 BECBP`, `7306 ACCBM`,
    `NU 206 ECP`, `NU 2208`. A suffix after `/` that starts with a letter (`6205/C3`) is ignored.
    Raises BearingError (with a did-you-mean in `help`) for a designation the catalogue lacks."""
    text = normalise(designation)
    m = _ACBB_RE.match(text)
    if m:
        series, bore, angle = m.groups()
        row = _dimension_row(_SAME_DIMENSIONS[series] + bore, designation)
        key = series + ("AC" if angle == "AC" else "B")
        return BearingData(designation, ACBB, key, row.d, row.D, row.B, 0.0, 0.0, None, "none")
    m = _CRB_RE.match(text)
    if m:
        _prefix, series, bore, _ec = m.groups()
        row = _dimension_row(_SAME_DIMENSIONS[series] + bore, designation)
        return BearingData(designation, CRB, series, row.d, row.D, row.B, 0.0, 0.0, None, "none")
    try:
        entry = lookup(designation)
    except CatalogueError as exc:
        raise BearingError(f"unknown bearing designation `{designation}`: not in the catalogue of deep groove "
                           "ball bearings (60, 618, 619, 160, 62, 63, 64 … with -2Z, -2RS1, -2RSH, -2RSL "
                           "suffixes), nor angular contact ball 72xx/73xx B or AC, nor cylindrical roller "
                           "NU 2xx/3xx/10xx/22xx", exc.help) from None
    return BearingData(designation, DGBB, entry.series, entry.d, entry.D, entry.B, entry.C * 1e3,
                       entry.C0 * 1e3, entry, entry.seal)


def _dimension_row(base: str, designation: str) -> Entry:
    try:
        return dimension_row(base, designation)
    except CatalogueError as exc:
        raise BearingError(exc.message) from None


# ---------------------------------------------------------------------------------- seals, drag


def seal_moment(data: BearingData, seal: str = "auto", d_s: float | None = None) -> float:
    name = data.seal if seal == "auto" else seal
    if seal not in ("auto", data.seal) and data.seal != "none":
        raise BearingError(f"`{data.designation}` has {data.seal} seals by its designation but "
                           f"seal = \"{seal}\"; give the seal in one place only")
    if name not in SEAL_CHOICES or name == "auto":
        raise BearingError(f"unknown seal `{name}`; choose one of {', '.join(SEAL_CHOICES)}")
    if name == "none":
        return 0.0
    both = name.startswith("2")
    kind = name[1:] if both else name
    if kind in _NON_CONTACT:
        return 0.0
    rows = seal_rows(TYPES[data.kind], kind)
    if rows is None:
        raise BearingError(f"no {kind} seal constants for {data.kind_name} bearings")
    row = next((r for r in rows if r.D_over < data.D <= r.D_incl), None)
    if row is None:
        raise BearingError(f"no {kind} seal constants for D = {data.D:g} mm ({data.designation}); "
                           f"the table covers D over {rows[0].D_over:g} to {rows[-1].D_incl:g} mm")
    ds = d_s if d_s else (counterface(data.entry, kind, row.counterface) if data.entry is not None else None)
    if not ds:
        raise BearingError(f"no seal counterface diameter ({' or '.join(row.counterface)}) for "
                           f"`{data.designation}` in the catalogue; give d_s")
    moment = row.KS1 * ds**row.beta + row.KS2
    return moment if both else 0.5 * moment


@functools.cache
def _vm_curves() -> dict[str, tuple[tuple[float, ...], tuple[float, ...], Callable[[float], float]]]:
    from scipy.interpolate import PchipInterpolator

    points: dict[str, list[tuple[float, float]]] = {}
    with open(DATA / "skf_drag_vm.csv", encoding="utf-8") as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.lstrip().startswith("#")]
    for row in csv.DictReader(lines):
        points.setdefault(row["family"], []).append((float(row["H_dm"]), float(row["V_M"])))
    out = {}
    for family, pts in points.items():
        pts.sort()
        xs, ys = zip(*pts)
        out[family] = (xs, ys, PchipInterpolator(xs, ys))
    return out


def drag_loss_factor(h_dm: float, roller: bool = False) -> float:
    """V_M at the relative oil level H/d_m (capped at 1.2; linear to 0 below the first point)."""
    xs, ys, pchip = _vm_curves()["roller" if roller else "ball"]
    h = min(max(h_dm, 0.0), 1.2)
    if h <= xs[0]:
        return ys[0] * h / xs[0]
    return float(pchip(h))


def _drag_coefficients(data: BearingData, K_Z: float, K_L: float, nu: float, H: float) -> tuple[float, float, float]:
    """(V_M, a, b) with M_drag = a·n² + b·n^0.621 [N·mm, n in r/min]; zeros when H ≤ 0."""
    if H <= 0:
        return 0.0, 0.0, 0.0
    d, D, B, dm = data.d, data.D, data.B, data.dm
    h = min(H, 1.2 * dm)
    t = 2.0 * math.acos(max(-1.0, min(1.0, (0.6 * dm - h) / (0.6 * dm))))
    f_t = math.sin(0.5 * t) if t <= math.pi else 1.0
    f_A = 0.05 * K_Z * (D + d) / (D - d)
    R_s = 0.36 * dm**2 * (t - math.sin(t)) * f_A
    roller = data.kind == CRB
    V_M = drag_loss_factor(h / dm, roller)
    if roller:
        l_D = 5.0 * B / dm
        C_w = 2.789e-10 * l_D**3 - 2.786e-4 * l_D**2 + 0.0195 * l_D + 0.6439
        a = 4.0 * V_M * K_L * K_Z * (d + D) / (D - d) * 1e-12 * C_w * B * dm**4
    else:
        i_rw = 1.0  # single-row bearings only in this library
        a = 0.4 * V_M * i_rw * K_Z * (d + D) / (D - d) * 1e-12 * dm**5
    # 1.093e-7·n²·dm³·(n·dm²·f_t/ν)^−1.379·R_s = b·n^0.621
    b = 1.093e-7 * dm**3 * (dm**2 * f_t / nu) ** -1.379 * R_s if f_t > 0 and R_s > 0 else 0.0
    return V_M, a, b


def drag_moment(data: BearingData, n: float, nu: float, H: float, K_Z: float | None = None,
                K_L: float | None = None) -> float:
    """M_drag [N·mm] at n [r/min], ν [mm²/s], oil level H [mm]: the SKF drag formula (SKF 10000 EN)
    term by term (the reference for the split a·n² + b·n^0.621 that the run-time law uses)."""
    if H <= 0 or n <= 0:
        return 0.0
    kz, kl = _KZ[data.kind]
    kz = kz if K_Z is None else K_Z
    kl = kl if K_L is None else K_L
    d, D, B, dm = data.d, data.D, data.B, data.dm
    h = min(H, 1.2 * dm)
    t = 2.0 * math.acos(max(-1.0, min(1.0, (0.6 * dm - h) / (0.6 * dm))))
    f_t = math.sin(0.5 * t) if t <= math.pi else 1.0
    R_s = 0.36 * dm**2 * (t - math.sin(t)) * 0.05 * kz * (D + d) / (D - d)
    V_M = drag_loss_factor(h / dm, data.kind == CRB)
    if data.kind == CRB:
        l_D = 5.0 * B / dm
        C_w = 2.789e-10 * l_D**3 - 2.786e-4 * l_D**2 + 0.0195 * l_D + 0.6439
        first = 4.0 * V_M * (kl * kz * (d + D) / (D - d) * 1e-12) * C_w * B * dm**4 * n**2
    else:
        first = 0.4 * V_M * (1.0 * kz * (d + D) / (D - d) * 1e-12) * dm**5 * n**2
    second = 1.093e-7 * n**2 * dm**3 * (n * dm**2 * f_t / nu) ** -1.379 * R_s if f_t > 0 else 0.0
    return first + second


# ---------------------------------------------------------------------------------- setup


@dataclass(frozen=True)
class SkfSetup:
    """Every constant of one bearing's SKF model, in SKF units (mm, N, mm²/s, N·mm)."""

    data: BearingData
    nu: float  # mm²/s
    K_rs: float
    K_Z: float
    K_L: float
    mu_bl: float
    mu_EHL: float
    M_seal: float  # N·mm
    H: float  # oil level, mm
    V_M: float
    drag_a: float
    drag_b: float

    def factory_params(self, eps: float = EPS_SPEED) -> dict[str, float]:
        """The keyword floats of `skf_torque` (what the generated code binds)."""
        R1, R2, R3, S1, S2, S3 = _rs(self.data)
        return {"kind": float(self.data.kind), "d": self.data.d, "D": self.data.D, "C0": self.data.C0,
                "R1": R1, "R2": R2, "R3": R3, "S1": S1, "S2": S2, "S3": S3, "K_Z": self.K_Z,
                "K_rs": self.K_rs, "nu": self.nu, "mu_bl": self.mu_bl, "mu_EHL": self.mu_EHL,
                "M_seal": self.M_seal, "drag_a": self.drag_a, "drag_b": self.drag_b, "eps": float(eps)}


def skf_setup(bearing: str | BearingData, nu: float, *, lubrication: str = "grease", K_rs: float | None = None,
              seal: str = "auto", d_s: float | None = None, oil_level: float = 0.0, mu_bl: float = MU_BL,
              mu_EHL: float | None = None, K_Z: float | None = None) -> SkfSetup:
    """Resolve and check the parameters (SI: ν m²/s, d_s and oil_level m). Raises BearingError."""
    data = bearing if isinstance(bearing, BearingData) else bearing_data(bearing)
    if not nu > 0 or not math.isfinite(nu):
        raise BearingError(f"the viscosity must be positive, got {nu:g} m²/s")
    if lubrication not in K_RS:
        raise BearingError(f"unknown lubrication `{lubrication}`; choose one of {', '.join(K_RS)}")
    k_rs = K_RS[lubrication] if K_rs is None else K_rs
    kz, kl = _KZ[data.kind]
    kz = kz if K_Z is None else K_Z
    mu_ehl = (MU_EHL_CRB if data.kind == CRB else MU_EHL_MINERAL) if mu_EHL is None else mu_EHL
    for name, value in (("K_rs", k_rs), ("K_Z", kz), ("mu_bl", mu_bl), ("mu_EHL", mu_ehl),
                        ("oil_level", oil_level), ("d_s", d_s or 0.0)):
        if not (value >= 0 and math.isfinite(value)):
            raise BearingError(f"`{name}` must be a finite value ≥ 0, got {value:g}")
    if kz <= 0:
        raise BearingError(f"`K_Z` must be positive, got {kz:g}")
    nu_cst = nu * 1e6
    m_seal = seal_moment(data, seal, d_s * 1e3 if d_s else None)
    h = oil_level * 1e3
    v_m, a, b = _drag_coefficients(data, kz, kl, nu_cst, h)
    return SkfSetup(data, nu_cst, k_rs, kz, kl, mu_bl, mu_ehl, m_seal, h, v_m, a, b)


# ---------------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class SkfMoment:
    """The four components of the SKF frictional moment, in N·m (M_rr already × φ_ish·φ_rs)."""

    M_rr: float
    M_sl: float
    M_seal: float
    M_drag: float
    phi_ish: float
    phi_rs: float
    phi_bl: float
    mu_sl: float
    G_rr: float  # SKF units
    G_sl: float

    @property
    def total(self) -> float:
        return self.M_rr + self.M_sl + self.M_seal + self.M_drag


def skf_moment(bearing: str | BearingData | SkfSetup, omega: float, Fr: float, Fa: float = 0.0,
               nu: float = 20e-6, **options) -> SkfMoment:
    """The SKF frictional moment of one bearing at speed |omega| [rad/s] under |Fr|, |Fa| [N] with
    oil viscosity nu [m²/s]; `options` as `skf_setup` (lubrication, K_rs, seal, d_s [m],
    oil_level [m], mu_bl, mu_EHL, K_Z). Reference implementation: the formulas as written."""
    s = bearing if isinstance(bearing, SkfSetup) else skf_setup(bearing, nu, **options)
    data = s.data
    n = abs(omega) * RPM_PER_RAD_S
    Fr, Fa = abs(Fr), abs(Fa)
    d, D, dm, nu_c = data.d, data.D, data.dm, s.nu
    R1, R2, R3, S1, S2, S3 = _rs(data)
    if data.kind == DGBB:
        if Fa == 0:
            G_rr = R1 * dm**1.96 * Fr**0.54
            G_sl = S1 * dm**-0.26 * Fr ** (5 / 3)
        else:
            sin_a = math.sin(math.radians(24.6 * (Fa / data.C0) ** 0.24))
            G_rr = R1 * dm**1.96 * (Fr + R2 / sin_a * Fa) ** 0.54
            G_sl = S1 * dm**-0.145 * (Fr**5 + S2 * dm**1.5 / sin_a * Fa**4) ** (1 / 3)
    elif data.kind == ACBB:
        Fg_rr = R3 * dm**4 * n**2
        Fg_sl = S3 * dm**4 * n**2
        G_rr = R1 * dm**1.97 * (Fr + Fg_rr + R2 * Fa) ** 0.54
        G_sl = S1 * dm**0.26 * ((Fr + Fg_sl) ** (4 / 3) + S2 * Fa ** (4 / 3))
    else:
        G_rr = R1 * dm**2.41 * Fr**0.31
        G_sl = S1 * dm**0.9 * Fa + S2 * dm * Fr
    phi_ish = 1.0 / (1.0 + 1.84e-9 * (n * dm) ** 1.28 * nu_c**0.64)
    phi_rs = 1.0 / math.exp(s.K_rs * nu_c * n * (d + D) * math.sqrt(s.K_Z / (2.0 * (D - d))))
    M_rr = phi_ish * phi_rs * G_rr * (nu_c * n) ** 0.6
    phi_bl = 1.0 / math.exp(2.6e-8 * (n * nu_c) ** 1.4 * dm)
    mu_sl = phi_bl * s.mu_bl + (1.0 - phi_bl) * s.mu_EHL
    M_sl = G_sl * mu_sl
    M_drag = drag_moment(data, n, nu_c, s.H, s.K_Z, s.K_L)
    return SkfMoment(M_rr * 1e-3, M_sl * 1e-3, s.M_seal * 1e-3, M_drag * 1e-3, phi_ish, phi_rs, phi_bl,
                     mu_sl, G_rr, G_sl)


def skf_torque(*, kind: float, d: float, D: float, C0: float, R1: float, R2: float, R3: float, S1: float,
               S2: float, S3: float, K_Z: float, K_rs: float, nu: float, mu_bl: float, mu_EHL: float,
               M_seal: float, drag_a: float, drag_b: float, eps: float) -> Callable[[float, float, float], float]:
    """Factory of the run-time law T(ω, Fr, Fa) [N·m] (SKF units in the parameters, see
    `SkfSetup.factory_params`): every load-independent constant is computed here, once."""
    exp, log, tanh, sin = math.exp, math.log, math.tanh, math.sin
    dm = 0.5 * (d + D)
    k_n = RPM_PER_RAD_S
    inv_eps = 1.0 / eps
    c_ish = 1.84e-9 * dm**1.28 * nu**0.64  # φ_ish = 1/(1 + c_ish·n^1.28)
    c_rs = K_rs * nu * (d + D) * math.sqrt(K_Z / (2.0 * (D - d)))  # φ_rs = exp(−c_rs·n)
    c_bl = 2.6e-8 * nu**1.4 * dm  # φ_bl = exp(−c_bl·n^1.4)
    # N·mm → N·m folded into every coefficient
    nu06 = nu**0.6 * 1e-3
    sl_ehl, sl_d = mu_EHL * 1e-3, (mu_bl - mu_EHL) * 1e-3
    sl_bl = mu_bl * 1e-3
    seal = M_seal * 1e-3
    da, db = drag_a * 1e-3, drag_b * 1e-3
    drag = da > 0 or db > 0
    kind_i = int(kind)

    # The speed terms, shared by the three closures below (each inlines them: a nested call
    # would cost as much as the loads themselves):
    #   M = G_rr·ν^0.6·n^0.6·φ_rs/(1 + c_ish·n^1.28) + G_sl·(μ_EHL + (μ_bl − μ_EHL)·φ_bl) + M_seal + drag
    if kind_i == DGBB:
        g_rr = R1 * dm**1.96
        g_sl0 = S1 * dm**-0.26
        g_sl1 = S1 * dm**-0.145
        s2 = S2 * dm**1.5
        inv_c0 = 1.0 / C0 if C0 > 0 else 0.0
        alpha = math.radians(24.6)
        third, five_thirds = 1.0 / 3.0, 5.0 / 3.0

        def torque(w: float, Fr: float, Fa: float) -> float:
            if Fr < 0.0:
                Fr = -Fr
            if Fa == 0.0:
                G_rr = g_rr * Fr**0.54
                G_sl = g_sl0 * Fr**five_thirds
            else:
                if Fa < 0.0:
                    Fa = -Fa
                s = sin(alpha * (Fa * inv_c0) ** 0.24)
                fa2 = Fa * Fa
                G_rr = g_rr * (Fr + R2 / s * Fa) ** 0.54
                G_sl = g_sl1 * (Fr**5 + s2 / s * fa2 * fa2) ** third
            n = (w if w >= 0.0 else -w) * k_n
            if n > 0.0:
                ln = log(n)
                M = (G_rr * nu06 * exp(0.6 * ln - c_rs * n) / (1.0 + c_ish * exp(1.28 * ln))
                     + G_sl * (sl_ehl + sl_d * exp(-c_bl * exp(1.4 * ln))) + seal)
                if drag:
                    M += da * n * n + db * exp(0.621 * ln)
            else:
                M = G_sl * sl_bl + seal
            return M * tanh(w * inv_eps)

    elif kind_i == ACBB:
        g_rr = R1 * dm**1.97
        g_sl = S1 * dm**0.26
        fg_rr, fg_sl = R3 * dm**4, S3 * dm**4
        four_thirds = 4.0 / 3.0

        def torque(w: float, Fr: float, Fa: float) -> float:
            if Fr < 0.0:
                Fr = -Fr
            if Fa < 0.0:
                Fa = -Fa
            n = (w if w >= 0.0 else -w) * k_n
            n2 = n * n
            G_rr = g_rr * (Fr + fg_rr * n2 + R2 * Fa) ** 0.54
            G_sl = g_sl * ((Fr + fg_sl * n2) ** four_thirds + S2 * Fa**four_thirds)
            if n > 0.0:
                ln = log(n)
                M = (G_rr * nu06 * exp(0.6 * ln - c_rs * n) / (1.0 + c_ish * exp(1.28 * ln))
                     + G_sl * (sl_ehl + sl_d * exp(-c_bl * exp(1.4 * ln))) + seal)
                if drag:
                    M += da * n2 + db * exp(0.621 * ln)
            else:
                M = G_sl * sl_bl + seal
            return M * tanh(w * inv_eps)

    else:
        g_rr = R1 * dm**2.41
        sa, sr = S1 * dm**0.9, S2 * dm

        def torque(w: float, Fr: float, Fa: float) -> float:
            if Fr < 0.0:
                Fr = -Fr
            if Fa < 0.0:
                Fa = -Fa
            G_rr = g_rr * Fr**0.31
            G_sl = sa * Fa + sr * Fr
            n = (w if w >= 0.0 else -w) * k_n
            if n > 0.0:
                ln = log(n)
                M = (G_rr * nu06 * exp(0.6 * ln - c_rs * n) / (1.0 + c_ish * exp(1.28 * ln))
                     + G_sl * (sl_ehl + sl_d * exp(-c_bl * exp(1.4 * ln))) + seal)
                if drag:
                    M += da * n * n + db * exp(0.621 * ln)
            else:
                M = G_sl * sl_bl + seal
            return M * tanh(w * inv_eps)

    return torque


# ---------------------------------------------------------------------------------- loss tables

#: Most grid points a loss table may have: its values are embedded in the generated code.
MAP_MAX_POINTS = 20000
_TABLE_COLUMNS = {"omega": "1/s", "Fr": "N", "Fa": "N", "T": "N*m"}


class TableError(ValueError):
    """A loss table that cannot be used; `row` is the data row (1-based), `line` the file line."""

    def __init__(self, message: str, row: int | None = None, line: int | None = None):
        super().__init__(message)
        self.message, self.row, self.line = message, row, line

    def where(self) -> str:
        if self.row is not None:
            return f"row {self.row} (line {self.line})"
        return f"line {self.line}" if self.line is not None else ""


@dataclass(frozen=True)
class LossTable:
    """A full grid of loss-torque magnitudes T[i][j][k] at (omega[i], Fr[j], Fa[k]), SI."""

    omega: tuple[float, ...]
    Fr: tuple[float, ...]
    Fa: tuple[float, ...]
    T: tuple[float, ...]  # flattened, Fa fastest

    def factory_params(self, eps: float = EPS_SPEED) -> dict[str, float]:
        """The keyword floats of `map_torque` (axes and values, in order by zero-padded keys)."""
        out = {"eps": float(eps), "nw": float(len(self.omega)), "nr": float(len(self.Fr)),
               "na": float(len(self.Fa))}
        for prefix, seq in (("w", self.omega), ("r", self.Fr), ("a", self.Fa), ("t", self.T)):
            out.update({f"{prefix}{i:06d}": float(v) for i, v in enumerate(seq)})
        return out


def load_loss_table(path: str | Path) -> LossTable:
    """Read and validate a loss table. Raises TableError naming the row.

    Format (CSV, `#` comment lines and blank lines allowed anywhere):
      header row     `omega,Fr,Fa,T` (any order; `Fr` and/or `Fa` may be left out: the loss then
                     does not depend on that load)
      unit row       one unit per column, any unit of bgdsl's unit syntax with the right
                     dimension: omega `rad/s` or `rpm`; Fr, Fa `N` or `kN`; T `N*m` or `N*mm`
      data rows      the full grid, Fa varying fastest, then Fr, then omega, every axis strictly
                     increasing and ≥ 0; T is the magnitude of the loss torque at speed |omega|
                     under loads |Fr|, |Fa| (≥ 0); no NaN or infinite value.
    """
    from bgdsl.paths import MAX_TABLE_BYTES, InputRefused, read_text
    from bgdsl.units import UnitError, parse_unit

    try:
        content = read_text(path, MAX_TABLE_BYTES)  # a regular file, bounded, UTF-8
    except OSError as exc:
        raise TableError(f"cannot read the file ({exc.strerror or exc})") from None
    except InputRefused as exc:
        raise TableError(exc.message if exc.line else f"the file is not read: {exc.message}",
                         line=exc.line) from None
    lines = [(i + 1, ln) for i, ln in enumerate(content.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 3:
        raise TableError("a loss table needs a header row, a unit row and at least one data row")
    (hl, header), (ul, units) = lines[0], lines[1]
    names = [c.strip() for c in header.split(",")]
    unknown = [c for c in names if c not in _TABLE_COLUMNS]
    if unknown or len(set(names)) != len(names) or "omega" not in names or "T" not in names:
        raise TableError(f"the header must name the columns omega, Fr, Fa, T (omega and T required, "
                         f"each once); it is `{header.strip()[:80]}`", line=hl)
    unit_cells = [c.strip() for c in units.split(",")]
    if len(unit_cells) != len(names):
        raise TableError(f"the unit row has {len(unit_cells)} cells for {len(names)} columns", line=ul)
    factors = []
    for name, unit in zip(names, unit_cells):
        try:
            factor, dim, offset = parse_unit(unit)
        except UnitError as exc:
            raise TableError(f"column {name}: {exc.message}", line=ul) from None
        want = parse_unit(_TABLE_COLUMNS[name])[1]
        if dim != want or offset:
            raise TableError(f"column {name} is in `{unit}` ({dim}); it needs a unit of {want} "
                             f"(e.g. {_TABLE_COLUMNS[name]})", line=ul)
        factors.append(factor)
    col = {n: i for i, n in enumerate(names)}
    rows: list[tuple[float, float, float, float, int, int]] = []
    for r, (ln, raw) in enumerate(lines[2:], start=1):
        cells = [c.strip() for c in raw.split(",")]
        if len(cells) != len(names):
            raise TableError(f"{len(cells)} cells for {len(names)} columns", r, ln)
        vals = []
        for name, cell, factor in zip(names, cells, factors):
            try:
                v = float(cell)
            except ValueError:
                raise TableError(f"column {name}: `{cell}` is not a number", r, ln) from None
            if not math.isfinite(v):
                raise TableError(f"column {name}: {cell} (NaN or infinite values are not allowed)", r, ln)
            if v < 0:
                raise TableError(f"column {name}: {cell} is negative (the table holds |omega|, |Fr|, "
                                 "|Fa| and the loss magnitude)", r, ln)
            vals.append(v * factor)
        w, fr, fa = (vals[col[n]] if n in col else 0.0 for n in ("omega", "Fr", "Fa"))
        rows.append((w, fr, fa, vals[col["T"]], r, ln))
    if len(rows) > MAP_MAX_POINTS:
        raise TableError(f"{len(rows)} grid points; at most {MAP_MAX_POINTS} (coarsen the table)")
    # axis sizes from the leading runs: Fa fastest, then Fr, then omega
    na = next((i for i, row in enumerate(rows) if row[:2] != rows[0][:2]), len(rows))
    nra = next((i for i, row in enumerate(rows) if row[0] != rows[0][0]), len(rows))
    axes = {"Fa": [row[2] for row in rows[:na]], "Fr": [rows[i][1] for i in range(0, nra, na)],
            "omega": [rows[i][0] for i in range(0, len(rows), nra)]}
    for name, pos, step in (("Fa", 2, 1), ("Fr", 1, na), ("omega", 0, nra)):
        axis = axes[name]
        for i in range(1, len(axis)):
            if not axis[i] > axis[i - 1]:
                row = rows[i * step]
                raise TableError(f"the {name} axis is not strictly increasing: {name} = {row[pos]:g} "
                                 f"after {axis[i - 1]:g} (SI); the rows must run through the full grid "
                                 "with Fa varying fastest, then Fr, then omega", row[4], row[5])
    nw, nr = len(axes["omega"]), len(axes["Fr"])
    for idx, row in enumerate(rows):
        iw, rest = divmod(idx, nr * na)
        ir, ia = divmod(rest, na)
        if iw >= nw or row[:3] != (axes["omega"][iw], axes["Fr"][ir], axes["Fa"][ia]):
            exp_ = (f"omega = {axes['omega'][iw]:g}, Fr = {axes['Fr'][ir]:g}, Fa = {axes['Fa'][ia]:g}"
                    if iw < nw else "no further row")
            raise TableError(f"not a full grid: expected {exp_} (SI) here, found omega = {row[0]:g}, "
                             f"Fr = {row[1]:g}, Fa = {row[2]:g} (Fa varies fastest, then Fr, then omega)",
                             row[4], row[5])
    if len(rows) != nw * nr * na:
        last = rows[-1]
        raise TableError(f"not a full grid: {len(rows)} rows for {nw} × {nr} × {na} grid points",
                         last[4], last[5])
    if nw < 2:
        raise TableError("the omega axis needs at least two speeds")
    return LossTable(tuple(axes["omega"]), tuple(axes["Fr"]), tuple(axes["Fa"]), tuple(r[3] for r in rows))


def write_loss_table(path: str | Path, omega: Sequence[float], Fr: Sequence[float], Fa: Sequence[float],
                     moment: Callable[[float, float, float], float], comment: str = "") -> None:
    """Write a loss table in SI (rad/s, N, N·m) on the grid omega × Fr × Fa from `moment(ω, Fr, Fa)`."""
    lines = [f"# {ln}" for ln in comment.splitlines()]
    lines += ["omega,Fr,Fa,T", "rad/s,N,N,N*m"]
    lines += [f"{w!r},{r!r},{a!r},{moment(w, r, a)!r}" for w in omega for r in Fr for a in Fa]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def map_torque(**kw: float) -> Callable[[float, float, float], float]:
    """Factory of the run-time law of `bearing.map`: trilinear in (|ω|, |Fr|, |Fa|), clamped at the
    grid's edges, times tanh(ω/ε). Parameters as `LossTable.factory_params`."""
    eps = kw["eps"]
    sizes = [int(kw["nw"]), int(kw["nr"]), int(kw["na"])]
    axes = [[kw[f"{p}{i:06d}"] for i in range(n)] for p, n in zip("wra", sizes)]
    vals = [kw[f"t{i:06d}"] for i in range(sizes[0] * sizes[1] * sizes[2])]
    # an axis with one value becomes two equal layers, so that the code below has no special case
    for ax in (2, 1):
        if sizes[ax] == 1:
            axes[ax] = [axes[ax][0], axes[ax][0] + 1.0]
            outer, inner = (sizes[0] * sizes[1], 1) if ax == 2 else (sizes[0], sizes[2])
            vals = [v for o in range(outer) for v in (vals[o * inner:(o + 1) * inner] * 2)]
            sizes[ax] = 2
    nr, na = sizes[1], sizes[2]
    inv = [[1.0 / (a[i + 1] - a[i]) for i in range(len(a) - 1)] for a in axes]
    (ws, rs, as_), (iws, irs, ias) = axes, inv
    w0, wn, r0, rn, a0, an = ws[0], ws[-1], rs[0], rs[-1], as_[0], as_[-1]
    lw, lr, la = len(ws) - 2, len(rs) - 2, len(as_) - 2
    tanh = math.tanh
    inv_eps = 1.0 / eps
    s_r, s_w = na, nr * na

    def torque(w: float, Fr: float, Fa: float) -> float:
        # the three axis lookups are written out, not a helper: this runs for every bearing at
        # every RHS evaluation, and a call per axis costs more than the interpolation itself
        x = w if w >= 0.0 else -w
        if x <= w0:
            i, u = 0, 0.0
        elif x >= wn:
            i, u = lw, 1.0
        else:
            i = bisect_right(ws, x) - 1
            u = (x - ws[i]) * iws[i]
        x = Fr if Fr >= 0.0 else -Fr
        if x <= r0:
            j, v = 0, 0.0
        elif x >= rn:
            j, v = lr, 1.0
        else:
            j = bisect_right(rs, x) - 1
            v = (x - rs[j]) * irs[j]
        x = Fa if Fa >= 0.0 else -Fa
        if x <= a0:
            k, s = 0, 0.0
        elif x >= an:
            k, s = la, 1.0
        else:
            k = bisect_right(as_, x) - 1
            s = (x - as_[k]) * ias[k]
        b = i * s_w + j * s_r + k
        c00 = vals[b] + s * (vals[b + 1] - vals[b])
        c01 = vals[b + s_r] + s * (vals[b + s_r + 1] - vals[b + s_r])
        b += s_w
        c10 = vals[b] + s * (vals[b + 1] - vals[b])
        c11 = vals[b + s_r] + s * (vals[b + s_r + 1] - vals[b + s_r])
        c0 = c00 + v * (c01 - c00)
        return (c0 + u * (c10 + v * (c11 - c10) - c0)) * tanh(w * inv_eps)

    return torque


# ---------------------------------------------------------------------------------- expansion

_MODULE = "bgdsl.library.bearing"


def _load(ctx, name: str) -> bg.FExpr:
    return ctx.input(name) if name in ctx.inputs else ctx.const(0.0)


def _eps(ctx) -> float:
    return number(ctx, "eps", EPS_SPEED, _dim("rad/s"), lo=0.0, lo_open=True)


def _dim(unit: str):
    from bgdsl.units import parse_unit

    return parse_unit(unit)[1]


def _opt(ctx, key: str, unit: str = "1") -> float | None:
    """An optional number ≥ 0 in SI (None when not given: the model's default applies)."""
    return number(ctx, key, None, _dim(unit), lo=0.0) if key in ctx.params else None


def setup_of_args(args: Mapping[str, object]) -> SkfSetup:
    """The `SkfSetup` of a `bearing.skf` instance from its arguments (SI floats and strings, as
    the expansion checked them and `bgdsl.ir.bondgraph.Instance.builtin` keeps them; an absent
    one takes its default). Raises BearingError."""
    def opt(key: str) -> float | None:
        value = args.get(key)
        return None if value is None else float(value)  # type: ignore[arg-type]

    return skf_setup(bearing_data(str(args.get("series") or "")), float(args["nu"]),  # type: ignore[arg-type]
                     lubrication=str(args.get("lubrication", "grease")), K_rs=opt("K_rs"),
                     seal=str(args.get("seal", "auto")), d_s=opt("d_s"), oil_level=opt("oil_level") or 0.0,
                     mu_bl=float(args.get("mu_bl", MU_BL)), mu_EHL=opt("mu_EHL"), K_Z=opt("K_Z"))  # type: ignore[arg-type]


def _skf(ctx) -> None:
    args = {"series": text(ctx, "series") or "", "lubrication": choice(ctx, "lubrication", "grease", K_RS),
            "seal": choice(ctx, "seal", "auto", SEAL_CHOICES),
            "nu": number(ctx, "nu", None, _dim("m^2/s"), lo=0.0, lo_open=True), "K_rs": _opt(ctx, "K_rs"),
            "d_s": _opt(ctx, "d_s", "m"), "oil_level": _opt(ctx, "oil_level", "m"),
            "mu_bl": number(ctx, "mu_bl", MU_BL, lo=0.0), "mu_EHL": _opt(ctx, "mu_EHL"), "K_Z": _opt(ctx, "K_Z")}
    try:
        setup = setup_of_args(args)
    except BearingError as exc:
        raise ctx.fail(str(exc), help=exc.help) from None
    law = ctx.ext(f"{_MODULE}:skf_torque", setup.factory_params(_eps(ctx)), ctx.law_var("f"),
                  _load(ctx, "Fr"), _load(ctx, "Fa"))
    loss_resistor(ctx, law)


def _map(ctx) -> None:
    name = text(ctx, "table") or ""
    if not name:
        raise ctx.fail("`bearing.map` needs `table`, the path of a loss table (CSV)")
    path = ctx.resolve_path(name)
    if path is None:
        tried = ", ".join(str(d / name) for d in ctx.search_dirs)
        raise ctx.fail(f"loss table `{name}` not found (looked for {tried})",
                       help="a relative path starts at the folder of the model file that declares the "
                            "instance, then at that of the file that declares the component")
    try:
        table = load_loss_table(path)
    except TableError as exc:
        where = exc.where()
        raise ctx.fail(f"loss table `{name}`{', ' + where if where else ''}: {exc.message}",
                       help=f"file {path}; format: see `bgdsl.library.bearing.load_loss_table`") from None
    law = ctx.ext(f"{_MODULE}:map_torque", table.factory_params(_eps(ctx)), ctx.law_var("f"),
                  _load(ctx, "Fr"), _load(ctx, "Fa"))
    loss_resistor(ctx, law)


_PORTS = {"shaft": ROT}


class _Signals(TypedDict):
    """The signals every bearing implementation has, given to `Implementation` as keywords."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]


_SIGNALS: _Signals = {"inputs": ("Fr", "Fa"), "outputs": ("T_loss",)}
_EPS = ParamSpec("eps", "rad/s", "0.1 rad/s", "speed scale of the smooth sign, T = M·tanh(ω/eps); > 0")
_SKF_PARAMS = (
    ParamSpec("series", "", "", "SKF designation with its seal suffix (6205, 6206-2RS1, 7306 AC, NU 206 …)"),
    ParamSpec("nu", "m^2/s", "", "kinematic viscosity of the oil (of the base oil for grease) at operating "
              "temperature; > 0"),
    ParamSpec("lubrication", "", '"grease"', "grease | oil-air | oil-bath | oil-jet: sets K_rs"),
    ParamSpec("K_rs", "", "", "replenishment/starvation constant; default from `lubrication` (6e-8 grease and "
              "oil-air, 3e-8 oil bath and oil jet); ≥ 0"),
    ParamSpec("seal", "", '"auto"', "integral seal: auto (the designation's suffix), none, RSH, 2RSH, RSL, 2RSL, "
              "RS1, 2RS1, LS, 2LS, Z, 2Z, RZ, 2RZ; one side counts half"),
    ParamSpec("d_s", "m", "", "seal counterface diameter; default from the bearing table (d1 or d2); ≥ 0"),
    ParamSpec("oil_level", "m", "0 m", "oil bath level for the drag term; 0: no bath; capped at 1.2·d_m"),
    ParamSpec("mu_bl", "", "0.12", "boundary-lubrication friction coefficient of the sliding term; ≥ 0"),
    ParamSpec("mu_EHL", "", "", "full-film friction coefficient; default 0.05 (0.02 cylindrical roller); ≥ 0"),
    ParamSpec("K_Z", "", "", "bearing-type constant; default 3.1 deep groove, 4.4 angular contact, 5.1 "
              "cylindrical roller; ≥ 0"),
    _EPS,
)
_MAP_PARAMS = (ParamSpec("table", "", "", "loss table (CSV file): a relative path starts at the model file, then "
                         "at the library file"), _EPS)

IMPLEMENTATIONS = (
    Implementation("bearing.ideal", _PORTS, **_SIGNALS, params=(),
                   doc="lossless bearing: a resistor with T = 0", expand=ideal_loss, power_terms=("dissipate",)),
    Implementation("bearing.skf", _PORTS, **_SIGNALS,
                   params=_SKF_PARAMS,
                   required=("series", "nu"),
                   doc="SKF four-component frictional moment (rolling, sliding, seals, drag) of a catalogue "
                       "deep groove ball (60, 618, 619, 160, 62, 63, 64 …), 72/73 angular contact ball or "
                       "NU 2/3/10/22 cylindrical roller bearing; "
                       "T = M(|ω|, |Fr|, |Fa|)·tanh(ω/eps)",
                   expand=_skf, power_terms=("dissipate",)),
    Implementation("bearing.map", _PORTS, **_SIGNALS, params=_MAP_PARAMS,
                   required=("table",),
                   doc="loss table T(|ω|, |Fr|, |Fa|) from a CSV file, trilinear, clamped at the grid's "
                       "edges; T·tanh(ω/eps)",
                   expand=_map, power_terms=("dissipate",)),
)
