"""The SKF frictional moment: seals, drag, the reference model `skf_moment` and the run-time law
`skf_torque` (the formulas are in the package docstring)."""

from __future__ import annotations

import csv
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

from bgdsl.library.bearing.data import (
    _KZ,
    _NON_CONTACT,
    ACBB,
    CRB,
    DATA,
    DGBB,
    EPS_SPEED,
    K_RS,
    MU_BL,
    MU_EHL_CRB,
    MU_EHL_MINERAL,
    RPM_PER_RAD_S,
    SEAL_CHOICES,
    BearingData,
    BearingError,
    _rs,
    bearing_data,
)
from bgdsl.library.bearing_catalogue import (
    TYPES,
    counterface,
    seal_rows,
)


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
