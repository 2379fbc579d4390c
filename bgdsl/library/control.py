"""Control and signal blocks, and sensors: `control.pi`, `control.lowpass`, `control.gain`,
`control.sum`, `sensor.power`, `sensor.angle`.

Signal blocks have no power ports: their inputs and outputs are signals, so they never appear in
the energy ledger. Their states are signal states of the instance (ExpandContext.integrator /
lowpass, shown as `<inst>.<state>.y` in the results).

Sensing. Most measurements need no block: a `signal` reads any variable without changing the
dynamics — `signal w = shaft.f` (the speed of a 1-junction), `signal T = tq.e` (the torque of a
0-junction), `signal P = gear.a.e * gear.a.f` (the power into a component port), then
`w -> ctrl.w`. The two sensors add what a `signal` cannot:
  sensor.power   a through two-port a → b (a two-bond 1-junction, no element: e and f pass
                 unchanged, so it takes no power) that names the power of a connection between
                 two elements which has no variable of its own; outputs P (from a to b), e, f.
  sensor.angle   a one-port whose element is a compliance with law e = 0 (zero stiffness: it adds
                 zero torque to the junction it hangs on and stores no energy); its state q = ∫ω dt
                 is the shaft angle; outputs angle, speed.

control.pi — the mean-speed controller (low bandwidth): e = w_ref − w,
    torque = sat(kp·e + ki·x + T_ff),   x' = e + (torque − (kp·e + ki·x + T_ff))/kp
(back-calculation anti-windup with tracking time kp/ki; without T_max there is no saturation and
x' = e). Gains are given directly (kp, ki), or placed from the inertia J it drives and a closed-loop
bandwidth: for the loop J·ω' = torque − load, ω_n = 2π·bandwidth, kp = 2ζ·ω_n·J, ki = ω_n²·J
(bandwidth in Hz, which the language stores as cycles per second — the same convention as
`via lowpass(fc = …)`). The reference is the input `w_ref` when the component declares it, else
the parameter `w_ref`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from bgdsl.ir import bondgraph as bg
from bgdsl.ir.registry import Implementation, ParamSpec, PortSpec
from bgdsl.library.args import number
from bgdsl.units import DIMENSIONLESS, TORQUE, Dim

if TYPE_CHECKING:
    from bgdsl.ir.expand import ExpandContext

ROT = PortSpec("rotational")
ANGULAR_VELOCITY = Dim(time=-1)
FREQUENCY = Dim(time=-1)
INERTIA = Dim(mass=1, length=2)


def _out(ctx: ExpandContext, name: str, expr: bg.FExpr) -> None:
    if name in ctx.outputs:
        ctx.output(name, expr)


def _pi(ctx: ExpandContext) -> None:
    if "kp" in ctx.params or "ki" in ctx.params:
        kp = number(ctx, "kp", None, TORQUE * Dim(time=1), lo=0.0, lo_open=True)
        ki = number(ctx, "ki", 0.0, TORQUE, lo=0.0)
    else:
        j = number(ctx, "J", None, INERTIA, lo=0.0, lo_open=True)
        bw = number(ctx, "bandwidth", 1.0, FREQUENCY, lo=0.0, lo_open=True)
        zeta = number(ctx, "zeta", 1.0, DIMENSIONLESS, lo=0.0, lo_open=True)
        wn = 2.0 * math.pi * bw
        kp, ki = 2.0 * zeta * wn * j, wn * wn * j
    t_max = number(ctx, "T_max", 0.0, TORQUE, lo=0.0)
    t_ff = number(ctx, "T_ff", 0.0, TORQUE)
    w_ref = ctx.input("w_ref") if "w_ref" in ctx.inputs else bg.FConst(number(ctx, "w_ref", 0.0, ANGULAR_VELOCITY))
    err = ctx.signal("err", bg.FBin("-", w_ref, ctx.input("w")))
    e = bg.FSig(err)
    x = bg.FSig(f"{ctx.name}.x")  # the integral state, defined below (names are resolved later)
    raw = ctx.signal("u", bg.FBin("+", bg.FBin("+", bg.FBin("*", bg.FConst(kp), e),
                                              bg.FBin("*", bg.FConst(ki), x)), bg.FConst(t_ff)))
    u = bg.FSig(raw)
    if t_max > 0:
        sat = ctx.signal("sat", bg.FCall("max", (bg.FConst(-t_max), bg.FCall("min", (u, bg.FConst(t_max))))))
        rate: bg.FExpr = bg.FBin("+", e, bg.FBin("/", bg.FBin("-", bg.FSig(sat), u), bg.FConst(kp)))
        torque: bg.FExpr = bg.FSig(sat)
    else:
        rate, torque = e, u
    ctx.integrator("x", rate, number(ctx, "x0", 0.0, DIMENSIONLESS))
    _out(ctx, "torque", torque)
    _out(ctx, "error", e)


def _lowpass(ctx: ExpandContext) -> None:
    fc = number(ctx, "fc", None, FREQUENCY, lo=0.0, lo_open=True)
    y = ctx.lowpass("state", ctx.input("u"), fc, number(ctx, "y0", 0.0))  # not "y": that is the output
    _out(ctx, "y", y)


def _gain(ctx: ExpandContext) -> None:
    _out(ctx, "y", bg.FBin("*", bg.FConst(number(ctx, "k", 1.0)), ctx.input("u")))


def _sum(ctx: ExpandContext) -> None:
    expr: bg.FExpr | None = None
    for n in ("a", "b", "c"):
        if n in ctx.inputs:
            term = bg.FBin("*", bg.FConst(number(ctx, f"k{n}", 1.0)), ctx.input(n))
            expr = term if expr is None else bg.FBin("+", expr, term)
    _out(ctx, "y", expr if expr is not None else bg.FConst(0.0))


def _power(ctx: ExpandContext) -> None:
    # a → m(1) → b: a 1-junction with two bonds passes e and f through unchanged (no element, no
    # power taken); `m.e`, `m.f` are those of its first bond a→m, so P > 0 means power from a to b
    ctx.element("m", "1")
    ctx.bond("a", "m")
    ctx.bond("m", "b")
    e, f = ctx.var("m", "e"), ctx.var("m", "f")
    _out(ctx, "e", e)
    _out(ctx, "f", f)
    _out(ctx, "P", bg.FBin("*", e, f))


def _angle(ctx: ExpandContext) -> None:
    ctx.element("c", "C", law=("e", "q", bg.FConst(0.0)), initial=number(ctx, "theta0", 0.0, DIMENSIONLESS))
    ctx.bond("shaft", "c")
    _out(ctx, "angle", ctx.var("c", "q"))
    _out(ctx, "speed", ctx.var("c", "f"))


_PI_PARAMS = (
    ParamSpec("kp", "N*m*s/rad", "", "proportional gain; > 0; with ki instead of J and bandwidth"),
    ParamSpec("ki", "N*m/rad", "0 N*m/rad", "integral gain; ≥ 0"),
    ParamSpec("J", "kg*m^2", "", "inertia the controller drives: places kp and ki for the bandwidth; > 0"),
    ParamSpec("bandwidth", "Hz", "1 Hz", "closed-loop bandwidth when the gains are placed from J; > 0"),
    ParamSpec("zeta", "", "1", "damping ratio of the placed closed loop; > 0"),
    ParamSpec("T_max", "N*m", "0 N*m", "output limit with back-calculation anti-windup; 0: none"),
    ParamSpec("T_ff", "N*m", "0 N*m", "constant feed-forward torque added to the PI output"),
    ParamSpec("w_ref", "rad/s", "0 rad/s", "constant speed reference when the input w_ref is not connected"),
    ParamSpec("x0", "", "0", "initial value of the integral state"),
)
IMPLEMENTATIONS = (
    Implementation("control.pi", {}, inputs=("w", "w_ref"), outputs=("torque", "error"),
                   params=_PI_PARAMS,
                   doc="PI speed controller: torque = sat(kp·e + ki·∫e + T_ff), e = w_ref − w; gains kp, ki "
                       "or placed from J and a bandwidth [Hz]; back-calculation anti-windup with T_max",
                   expand=_pi),
    Implementation("control.lowpass", {}, inputs=("u",), outputs=("y",),
                   params=(ParamSpec("fc", "Hz", "", "cut-off frequency; > 0"),
                           ParamSpec("y0", "", "0", "initial output")),
                   required=("fc",),
                   doc="first-order low-pass y' = 2π·fc·(u − y)", expand=_lowpass),
    Implementation("control.gain", {}, inputs=("u",), outputs=("y",), params=(ParamSpec("k", "", "1", "gain"),),
                   doc="y = k·u",
                   expand=_gain),
    Implementation("control.sum", {}, inputs=("a", "b", "c"), outputs=("y",),
                   params=tuple(ParamSpec(f"k{n}", "", "1", f"weight of input {n}") for n in "abc"),
                   doc="y = ka·a + kb·b + kc·c over the inputs the component declares", expand=_sum),
    Implementation("sensor.power", {"a": ROT, "b": ROT}, outputs=("P", "e", "f"),
                   doc="power meter in series on a rotational connection (takes no power): P = e·f from a to b",
                   expand=_power, power_terms=("transfer",)),
    Implementation("sensor.angle", {"shaft": ROT}, outputs=("angle", "speed"),
                   params=(ParamSpec("theta0", "rad", "0 rad", "angle at the start"),),
                   doc="shaft angle ∫ω dt and speed of the junction it hangs on (a zero-stiffness "
                       "compliance: no torque, no energy)", expand=_angle, power_terms=("store",)),
)
