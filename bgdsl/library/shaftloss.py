"""The one-port shaft loss that bearings and seals share: a resistor on the shaft port.

Contract: `loss_resistor(ctx, law)` adds the resistor `r` with the law e = law(f) (torque from
shaft speed — the causality every loss fidelity keeps), bonds the port `shaft` to it and defines
the optional output `T_loss`; `ideal_loss(ctx)` is the lossless fidelity with the same causality
(e = 0·f), so swapping ideal ↔ lossy changes no state and no column.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from bgdsl.ir import bondgraph as bg

if TYPE_CHECKING:
    from bgdsl.ir.expand import ExpandContext


def loss_resistor(ctx: ExpandContext, law: bg.FExpr) -> None:
    ctx.element("r", "R", law=("e", "f", law))
    ctx.bond("shaft", "r")
    if "T_loss" in ctx.outputs:
        ctx.output("T_loss", ctx.var("r", "e"))


def ideal_loss(ctx: ExpandContext) -> None:
    loss_resistor(ctx, bg.FBin("*", bg.FConst(0.0), ctx.law_var("f")))
