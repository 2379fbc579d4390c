"""Cam & roller follower units: `cam.ideal` (a modulated transformer) and `cam.loss` (rolling, sliding,
roller-bearing and guide losses).

Interface: port `shaft` (rotational: the cam shaft), port `follower` (translational: the follower
stroke s; the follower load is whatever is bonded to it — a spring, a contact stiffness, the sley
through a compliance). Optional outputs: `theta` (cam angle), `s` (follower displacement), `ratio`
(ds/dθ), `T_loss` (loss torque on the cam shaft, `cam.loss` only).

Kinematics. The cam angle is a signal state of the instance, θ = ∫ω dt with θ(0) = theta0
(ExpandContext.integrator: no bond, no power term, so it observes the shaft without changing its
dynamics — cleaner than a compliance with zero stiffness in the power path, and the same mechanism
serves the PI controller's integral). The follower moves with s(θ) of a rise–dwell–return–dwell
law over one revolution (θ_m = (θ − phase) mod 2π):
    rise   0 ≤ θ_m < β_r                 s = h·F(u),        u = θ_m/β_r
    dwell  β_r ≤ θ_m < β_r + β_d         s = h
    return β_r + β_d ≤ θ_m < … + β_f     s = h·(1 − F(u)),  u = (θ_m − β_r − β_d)/β_f
    dwell  elsewhere                     s = 0
with F one of: poly345 10u³ − 15u⁴ + 6u⁵; poly4567 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷ (jerk-continuous);
cycloidal u − sin(2πu)/(2π); harmonic (1 − cos πu)/2. The transformer is
    g : MTF(ds/dθ)   shaft → g → follower:  v = (ds/dθ)·ω,  T = (ds/dθ)·F      (TF: e1 = n·e2, f2 = n·f1)
so the transmitted power is balanced exactly. It needs the follower side to set the force (a
spring or compliance on the follower): with a follower inertia the MTF would divide by ds/dθ,
which is zero in the dwells — bond graphs give such a model derivative causality anyway.
Solver note: while every follower dwells and nothing else moves, the solution is a polynomial and
a variable-step solver may grow its step over a whole lift that follows; bound `max_step` in the
`simulate` block below the duration of the shortest rise or return in such test models.

Losses (`cam.loss`, shaft → j(1) → g → jf(1) → follower, j → loss : R). With the pitch radius
r = R_base + R_roller + s, the pressure angle φ (tan φ = s'/r, radial translating follower), the
contact normal load N = max(|F|/cos φ, 2·F_pre) (a linear-elastic preloaded conjugate pair shares
2·F_pre until one roller unloads), the pitch-curve radius of curvature ρ_p = (r² + s'²)^{3/2} /
(r² + 2s'² − r·s''), the cam-surface radius ρ_c = ρ_p − R_roller and the rolling speed
u = |ω|·R_u, R_u = √(r² + s'²)·ρ_c/ρ_p, every loss path is a force times a speed ∝ |ω|, so it is
written as a torque on the cam shaft directly (no P/ω, hence no division near standstill):
    rolling (coefficient)   f_roll·N·R_u                           (f_roll ≈ 0.001–0.005 for a roller on a cam)
    rolling (EHL)           F_R(u)·R_u, Goksem–Hargreaves F_R = (4.318/α)·(G·U)^0.658·W'^0.0126·R_x·L
    sliding                 mu_s·slip·N·R_u                        (slip = sliding fraction of u; 0 = pure rolling)
    roller bearing          (0.5·mu_b·N·d_b + M0)·R_u/R_roller     (SKF simple M = ½·μ·P·d, roller speed u/R_roller)
    follower guide          mu_guide·N·|sin φ|·|s'|                (side load F_n·sin φ at the follower speed)
The sum M(θ, F) multiplies the smooth sign ω/√(ω² + w_eps²) — M0·tanh-like, passive (T·ω ≥ 0),
C¹, exact for |ω| ≫ w_eps. The EHL term's u^0.658 is regularised the same way:
|ω|^0.658·sgn ω → ω·(ω² + w_eps²)^(−0.171). The Gaussian form of the paper, P/(ω + gauss(ω/ε)),
is not used: its denominator vanishes at ω ≈ −0.65ε (the cam shaft may turn backwards).
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

from bgdsl.ir import bondgraph as bg
from bgdsl.ir.registry import Implementation, ParamSpec, PortSpec
from bgdsl.library.args import choice, number
from bgdsl.units import DIMENSIONLESS, FORCE, LENGTH, PRESSURE, TORQUE, Dim

if TYPE_CHECKING:
    from bgdsl.ir.expand import ExpandContext

ROT = PortSpec("rotational")
TRANS = PortSpec("translational")
ANGULAR_VELOCITY = Dim(time=-1)
VISCOSITY = Dim(mass=1, length=-1, time=-1)
LAWS = {"poly345": 0.0, "cycloidal": 1.0, "harmonic": 2.0, "poly4567": 3.0}
OUTPUTS = ("theta", "s", "ratio", "T_loss")
TWO_PI = 2.0 * math.pi


def _rise(code: int):
    """F(u), F'(u), F''(u) on 0 ≤ u ≤ 1 of the normalised rise law."""
    if code == 0:
        return lambda u: (u * u * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u * u * (1.0 - u) ** 2,
                          60.0 * u * (1.0 + u * (-3.0 + 2.0 * u)))
    if code == 1:
        return lambda u: (u - math.sin(TWO_PI * u) / TWO_PI, 1.0 - math.cos(TWO_PI * u),
                          TWO_PI * math.sin(TWO_PI * u))
    if code == 2:
        return lambda u: (0.5 * (1.0 - math.cos(math.pi * u)), 0.5 * math.pi * math.sin(math.pi * u),
                          0.5 * math.pi ** 2 * math.cos(math.pi * u))
    return lambda u: (u ** 4 * (35.0 + u * (-84.0 + u * (70.0 - 20.0 * u))),
                      140.0 * u ** 3 * (1.0 - u) ** 3, 420.0 * u * u * (1.0 - u) ** 2 * (1.0 - 2.0 * u))


class CamLaw:
    """s(θ), ds/dθ, d²s/dθ² of the rise–dwell–return–dwell law in the module docstring."""

    def __init__(self, law: float, stroke: float, rise: float, dwell: float, ret: float, phase: float = 0.0):
        self.f = _rise(int(law))
        self.h, self.rise, self.dwell, self.ret, self.phase = stroke, rise, dwell, ret, phase
        self.t_ret = rise + dwell
        self.t_end = rise + dwell + ret
        self._last, self._value = math.nan, (0.0, 0.0, 0.0)

    def __call__(self, theta: float) -> tuple[float, float, float]:
        if theta == self._last:  # the MTF, the loss law and the outputs ask for the same θ
            return self._value
        self._last, self._value = theta, self._eval(theta)
        return self._value

    def _eval(self, theta: float) -> tuple[float, float, float]:
        tm = (theta - self.phase) % TWO_PI
        if tm < self.rise:
            f, d1, d2 = self.f(tm / self.rise)
            return self.h * f, self.h / self.rise * d1, self.h / self.rise ** 2 * d2
        if tm < self.t_ret:
            return self.h, 0.0, 0.0
        if tm < self.t_end:
            f, d1, d2 = self.f((tm - self.t_ret) / self.ret)
            return self.h * (1.0 - f), -self.h / self.ret * d1, -self.h / self.ret ** 2 * d2
        return 0.0, 0.0, 0.0


@functools.lru_cache(maxsize=256)
def _shared(law: float, stroke: float, rise: float, dwell: float, ret: float, phase: float) -> CamLaw:
    """One CamLaw per parameter set, so the lift, ratio and loss functions of one cam share its
    one-entry memo: the law is evaluated once per θ, not once per use."""
    return CamLaw(law, stroke, rise, dwell, ret, phase)


def cam_lift(law: float, stroke: float, rise: float, dwell: float, ret: float, phase: float):
    """s(θ)."""
    cam = _shared(law, stroke, rise, dwell, ret, phase)
    return lambda theta: cam(theta)[0]


def cam_ratio(law: float, stroke: float, rise: float, dwell: float, ret: float, phase: float):
    """ds/dθ(θ): the modulus of the cam's MTF."""
    cam = _shared(law, stroke, rise, dwell, ret, phase)
    return lambda theta: cam(theta)[1]


def ehl_rolling_force(w: float, u: float, r_x: float, length: float, eta0: float, alpha: float,
                      e_red: float) -> float:
    """Goksem & Hargreaves (1978) rolling resistance of a lubricated line contact [N] (Goksem, P. G.;
    Hargreaves, R. A., ASME J. Lubr. Technol., 1978; its coefficients are quoted from secondary
    literature and were not checked against the paper): F_R = (4.318/α)·(G·U)^0.658·W'^0.0126·R_x·L, U = η0·u/(E'·R_x),
    G = α·E', W' = w/(E'·R_x·L)."""
    g = alpha * e_red
    uu = eta0 * u / (e_red * r_x)
    wl = w / (e_red * r_x * length)
    return 4.318 / alpha * (g * uu) ** 0.658 * wl ** 0.0126 * r_x * length


def cam_loss(law: float, stroke: float, rise: float, dwell: float, ret: float, phase: float, R_p: float,
             R_r: float, length: float, f_roll: float, ehl: float, eta0: float, alpha_pv: float, E_red: float,
             mu_b: float, d_b: float, M0: float, mu_s: float, slip: float, mu_guide: float, F_pre: float,
             w_eps: float):
    """T_loss(ω, θ, F) on the cam shaft: the sum of the loss paths in the module docstring."""
    cam = _shared(law, stroke, rise, dwell, ret, phase)
    use_ehl = ehl > 0.5
    w_eps2 = w_eps * w_eps
    k_rs = (0.0 if use_ehl else f_roll) + mu_s * slip  # rolling (coefficient) + sliding, per N·R_u
    k_bear = 0.5 * mu_b * d_b / R_r
    m_bear = M0 / R_r
    # Goksem–Hargreaves with u = |ω|·R_u: F_R·R_u = c1·R_u^1.658·R_x^0.342·(N/(R_x·L))^0.0126·L·|ω|^0.658
    c1 = 4.318 / alpha_pv * (alpha_pv * eta0) ** 0.658 * E_red ** -0.0126
    sqrt = math.sqrt

    def loss(w: float, theta: float, force: float) -> float:
        s, d1, d2 = cam(theta)
        r = R_p + s
        arc = sqrt(r * r + d1 * d1)
        normal = max(abs(force) * arc / r, 2.0 * F_pre)
        denom = r * r + 2.0 * d1 * d1 - r * d2
        rho_p = arc ** 3 / denom if denom != 0.0 else math.inf
        rho_c = rho_p - R_r
        r_u = arc * rho_c / rho_p if math.isfinite(rho_p) else arc
        m = normal * ((k_rs + k_bear) * r_u + mu_guide * d1 * d1 / arc) + m_bear * r_u
        out = m * w / sqrt(w * w + w_eps2)
        if use_ehl and normal > 0.0:
            inv_rx = 1.0 / R_r + (1.0 / rho_c if math.isfinite(rho_c) and rho_c != 0.0 else 0.0)
            r_x = 1.0 / inv_rx if inv_rx > 0.0 else R_r
            # |ω|^0.658·sgn ω regularised as ω·(ω² + w_eps²)^(−0.171)
            out += (c1 * r_u ** 1.658 * r_x ** 0.342 * (normal / (r_x * length)) ** 0.0126 * length
                    * w * (w * w + w_eps2) ** -0.171)
        return out

    return loss


def _law_params(ctx: ExpandContext) -> dict[str, float]:
    law = choice(ctx, "law", "poly345", tuple(LAWS))
    stroke = number(ctx, "stroke", None, LENGTH, lo=0.0, lo_open=True)
    rise = number(ctx, "rise", math.radians(120.0), DIMENSIONLESS, lo=0.0, lo_open=True)
    dwell = number(ctx, "dwell", 0.0, DIMENSIONLESS, lo=0.0)
    ret = number(ctx, "ret", rise, DIMENSIONLESS, lo=0.0, lo_open=True)
    phase = number(ctx, "phase", 0.0, DIMENSIONLESS)
    if rise + dwell + ret > TWO_PI * (1.0 + 1e-12):
        raise ctx.fail(f"rise + dwell + ret = {math.degrees(rise + dwell + ret):.1f}° exceeds one revolution")
    return {"law": LAWS[law], "stroke": stroke, "rise": rise, "dwell": dwell, "ret": ret, "phase": phase}


def _angle(ctx: ExpandContext) -> bg.FExpr:
    theta0 = number(ctx, "theta0", 0.0, DIMENSIONLESS)
    return ctx.integrator("angle", ctx.port_var("shaft", "f"), theta0)  # not "theta": that is an output


def _ratio(ctx: ExpandContext, law, theta) -> bg.FExpr:
    """ds/dθ as one signal of the instance (the MTF's two equations and the output share it)."""
    return bg.FSig(ctx.signal("n", ctx.ext("bgdsl.library.cam:cam_ratio", law, theta)))


def _outputs(ctx: ExpandContext, theta, law, ratio, t_loss) -> None:
    values = {"theta": theta, "s": ctx.ext("bgdsl.library.cam:cam_lift", law, theta), "ratio": ratio,
              "T_loss": t_loss}
    for name in OUTPUTS:
        if name in ctx.outputs:
            ctx.output(name, values[name] if values[name] is not None else bg.FConst(0.0))


def _ideal(ctx: ExpandContext) -> None:
    law = _law_params(ctx)
    theta = _angle(ctx)
    ratio = _ratio(ctx, law, theta)
    ctx.element("g", "MTF", ratio)
    ctx.bond("shaft", "g")
    ctx.bond("g", "follower")
    _outputs(ctx, theta, law, ratio, None)


def _loss(ctx: ExpandContext) -> None:
    law = _law_params(ctx)
    r_base = number(ctx, "R_base", 0.06, LENGTH, lo=0.0, lo_open=True)
    r_r = number(ctx, "R_roller", 0.02, LENGTH, lo=0.0, lo_open=True)
    rolling = choice(ctx, "rolling", "coefficient", ("coefficient", "ehl"))
    p = {**law, "R_p": r_base + r_r, "R_r": r_r,
         "length": number(ctx, "L", 0.015, LENGTH, lo=0.0, lo_open=True),
         "f_roll": number(ctx, "f_roll", 0.002, DIMENSIONLESS, lo=0.0),
         "ehl": 1.0 if rolling == "ehl" else 0.0,
         "eta0": number(ctx, "eta0", 0.06, VISCOSITY, lo=0.0, lo_open=True),
         "alpha_pv": number(ctx, "alpha_pv", 2e-8, PRESSURE ** -1, lo=0.0, lo_open=True),
         "E_red": number(ctx, "E_red", 2.31e11, PRESSURE, lo=0.0, lo_open=True),
         "mu_b": number(ctx, "mu_b", 0.002, DIMENSIONLESS, lo=0.0),
         "d_b": number(ctx, "d_b", r_r, LENGTH, lo=0.0),
         "M0": number(ctx, "M0", 0.0, TORQUE, lo=0.0),
         "mu_s": number(ctx, "mu_s", 0.05, DIMENSIONLESS, lo=0.0),
         "slip": number(ctx, "slip", 0.0, DIMENSIONLESS, lo=0.0, hi=1.0),
         "mu_guide": number(ctx, "mu_guide", 0.0, DIMENSIONLESS, lo=0.0),
         "F_pre": number(ctx, "F_pre", 0.0, FORCE, lo=0.0),
         "w_eps": number(ctx, "w_eps", 0.5, ANGULAR_VELOCITY, lo=0.0, lo_open=True)}
    _check_profile(ctx, CamLaw(law["law"], law["stroke"], law["rise"], law["dwell"], law["ret"]), p["R_p"], r_r)
    theta = _angle(ctx)
    ctx.element("j", "1")
    ratio = _ratio(ctx, law, theta)
    ctx.element("g", "MTF", ratio)
    ctx.element("jf", "1")
    ctx.bond("shaft", "j")
    ctx.bond("j", "loss")
    ctx.bond("j", "g")
    ctx.bond("g", "jf")  # first bond at jf: `jf.e` is the follower force F (MTF port 2)
    ctx.bond("jf", "follower")
    ctx.element("loss", "R", law=("e", "f", ctx.ext("bgdsl.library.cam:cam_loss", p, ctx.law_var("f"), theta,
                                                    ctx.var("jf", "e"))))
    _outputs(ctx, theta, law, ratio, ctx.var("loss", "e"))


def _check_profile(ctx: ExpandContext, cam: CamLaw, r_p: float, r_r: float) -> None:
    """Reject an undercut cam (pitch-curve radius of curvature between 0 and R_roller: the cam
    surface would have a cusp) — checked at 3600 angles over one revolution."""
    for k in range(3600):
        s, d1, d2 = cam(TWO_PI * k / 3600)
        r = r_p + s
        denom = r * r + 2.0 * d1 * d1 - r * d2
        if denom > 0.0:
            rho_p = (r * r + d1 * d1) ** 1.5 / denom
            if rho_p < r_r:
                raise ctx.fail(f"the cam is undercut at θ = {360.0 * k / 3600:.1f}°: the pitch curve's radius "
                               f"of curvature {rho_p * 1e3:.2f} mm is below the roller radius {r_r * 1e3:.2f} mm",
                               help="increase R_base or the rise/return angles, or use a smaller roller")


_LAW = (
    ParamSpec("law", "", '"poly345"', "motion law of rise and return: poly345 | poly4567 | cycloidal | harmonic"),
    ParamSpec("stroke", "m", "", "follower stroke; > 0"),
    ParamSpec("rise", "rad", "120 deg", "cam angle of the rise; > 0"),
    ParamSpec("dwell", "rad", "0 deg", "cam angle of the dwell at full stroke; ≥ 0"),
    ParamSpec("ret", "rad", "", "cam angle of the return; > 0; default: equal to rise"),
    ParamSpec("phase", "rad", "0 deg", "cam angle where the rise starts"),
    ParamSpec("theta0", "rad", "0 rad", "cam angle at the start"),
)
_LOSS = (
    ParamSpec("R_base", "m", "60 mm", "base circle radius; > 0"),
    ParamSpec("R_roller", "m", "20 mm", "roller radius; > 0"),
    ParamSpec("L", "m", "15 mm", "length of the line contact; > 0"),
    ParamSpec("rolling", "", '"coefficient"', "rolling resistance: coefficient (f_roll) or ehl (from the film)"),
    ParamSpec("f_roll", "", "0.002", "rolling resistance coefficient; ≥ 0; 0.001 to 0.005 for a roller on a cam"),
    ParamSpec("eta0", "Pa*s", "0.06 Pa*s", "dynamic viscosity at ambient pressure (ehl); > 0"),
    ParamSpec("alpha_pv", "1/Pa", "2e-8 1/Pa", "pressure-viscosity coefficient (ehl); > 0"),
    ParamSpec("E_red", "Pa", "2.31e11 Pa", "reduced modulus E' of the contact, steel on steel 2.31e11 Pa; > 0"),
    ParamSpec("mu_b", "", "0.002", "friction coefficient of the roller bearing, M = ½·mu_b·N·d_b; ≥ 0"),
    ParamSpec("d_b", "m", "", "bore of the roller bearing; default: R_roller; ≥ 0"),
    ParamSpec("M0", "N*m", "0 N*m", "load-independent moment of the roller bearing (seals); ≥ 0"),
    ParamSpec("mu_s", "", "0.05", "sliding friction coefficient while the roller slips; ≥ 0"),
    ParamSpec("slip", "", "0", "sliding fraction of the rolling speed; 0 (pure rolling) to 1"),
    ParamSpec("mu_guide", "", "0", "friction coefficient of the follower guide under the side load; ≥ 0"),
    ParamSpec("F_pre", "N", "0 N", "preload of each roller of a conjugate cam pair; ≥ 0"),
    ParamSpec("w_eps", "rad/s", "0.5 rad/s", "speed scale of the smooth sign ω/√(ω² + w_eps²); > 0"),
)
_PORTS = {"shaft": ROT, "follower": TRANS}
IMPLEMENTATIONS = (
    Implementation("cam.ideal", _PORTS, outputs=OUTPUTS, params=_LAW, required=("stroke",),
                   doc="lossless cam: MTF(ds/dθ) from a rise–dwell–return law (poly345, poly4567, "
                       "cycloidal, harmonic); cam angle θ = ∫ω dt as an internal signal state",
                   expand=_ideal, power_terms=("lossless",)),
    Implementation("cam.loss", _PORTS, outputs=OUTPUTS,
                   params=(*_LAW, *_LOSS),
                   required=("stroke",),
                   doc="cam & roller follower with rolling resistance (coefficient or EHL), sliding, "
                       "roller bearing and guide friction as one loss torque on the cam shaft, "
                       "smooth sign ω/√(ω² + w_eps²) (no division by ω)",
                   expand=_loss, power_terms=("lossless", "dissipate")),
)
