"""Shaft helpers: `shaft.spring(k)`, `shaft.damper(d)`, `shaft.compliant(k, d)`.

Interface: ports `a` and `b` (rotational, free causality); optional outputs `T` (the torque the
shaft carries, positive when it resists a twist ω_a > ω_b) and `twist` (the twist angle of the
spring, `shaft.spring` / `shaft.compliant` only; 0 for the damper). Structure (as the Coupling of
docs/language.md):

    a → tq(0) → b        tq → dw(1) → K : C(1/k, q0)   and/or   dw → D : R(d)

The 0-junction carries one torque through the shaft; the 1-junction the twist rate ω_a − ω_b.
The spring's q is the twist (q0 = initial twist). A compliance between two inertias is what keeps
both in integral causality (docs/language.md §13).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from bgdsl.ir import bondgraph as bg
from bgdsl.ir.registry import Implementation, ParamSpec, PortSpec
from bgdsl.library.args import number
from bgdsl.units import DIMENSIONLESS, TORQUE, Dim

if TYPE_CHECKING:
    from bgdsl.ir.expand import ExpandContext

ROT = PortSpec("rotational")
STIFFNESS = TORQUE  # N·m/rad: the radian is dimensionless
DAMPING = TORQUE * Dim(time=1)


def _frame(ctx: ExpandContext, spring: bool, damper: bool) -> None:
    ctx.element("tq", "0")
    ctx.element("dw", "1")
    ctx.bond("a", "tq")  # first bond at tq: `tq.e` is the shaft torque
    ctx.bond("tq", "b")
    ctx.bond("tq", "dw")
    if spring:
        k = number(ctx, "k", None, STIFFNESS, lo=0.0, lo_open=True)
        ctx.element("K", "C", 1.0 / k, initial=number(ctx, "q0", 0.0, DIMENSIONLESS))
        ctx.bond("dw", "K")
    if damper:
        d = number(ctx, "d", None, DAMPING, lo=0.0, lo_open=True)
        ctx.element("D", "R", d)
        ctx.bond("dw", "D")
    if "T" in ctx.outputs:
        ctx.output("T", ctx.var("tq", "e"))
    if "twist" in ctx.outputs:
        ctx.output("twist", ctx.var("K", "q") if spring else bg.FConst(0.0))


_K = ParamSpec("k", "N*m/rad", "", "torsional stiffness; > 0")
_D = ParamSpec("d", "N*m*s/rad", "", "torsional damping coefficient; > 0")
_Q0 = ParamSpec("q0", "rad", "0 rad", "initial twist of the spring")
IMPLEMENTATIONS = (
    Implementation("shaft.spring", {"a": ROT, "b": ROT}, outputs=("T", "twist"), params=(_K, _Q0),
                   required=("k",), doc="torsional spring k [N·m/rad] between shafts a and b",
                   expand=lambda ctx: _frame(ctx, True, False), power_terms=("store",)),
    Implementation("shaft.damper", {"a": ROT, "b": ROT}, outputs=("T", "twist"), params=(_D,),
                   required=("d",), doc="torsional damper d [N·m·s/rad] between shafts a and b",
                   expand=lambda ctx: _frame(ctx, False, True), power_terms=("dissipate",)),
    Implementation("shaft.compliant", {"a": ROT, "b": ROT}, outputs=("T", "twist"), params=(_K, _D, _Q0),
                   required=("k", "d"), doc="compliant shaft: spring k and damper d in parallel",
                   expand=lambda ctx: _frame(ctx, True, True), power_terms=("store", "dissipate")),
)
