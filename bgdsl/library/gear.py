"""Gear stages: `gear.ideal` (a transformer) — see loss-models.md §6 for the lossy fidelities.

Interface of every gear implementation: ports `a` (input shaft) and `b` (output shaft), both
rotational with free causality; parameter `ratio` = ω_a / ω_b (so T_b = ratio·T_a for an ideal
stage). Bond-graph convention (bgdsl.compiler.primitives): TF(n) has e1 = n·e2, f2 = n·f1; with
port 1 on shaft b… we bond b-side as port 1: T_b = ratio·T_a and ω_a = ratio·ω_b.
"""

from __future__ import annotations

from bgdsl.library.registry import Implementation, PortSpec

ROT = PortSpec("rotational")


def _ideal(ctx) -> None:
    ratio = float(ctx.param("ratio"))
    if ratio <= 0:
        raise ctx.fail(f"gear ratio must be positive, got {ratio:g}")
    # TF(n): e1 = n·e2, f2 = n·f1 with port 1 = shaft a (input), port 2 = shaft b.
    # With n = 1/ratio: T_a = T_b/ratio and ω_b = ω_a/ratio, i.e. ω_a/ω_b = ratio.
    ctx.element("g", "TF", 1.0 / ratio)
    ctx.bond("a", "g")
    ctx.bond("g", "b")


IMPLEMENTATIONS = (
    Implementation("gear.ideal", {"a": ROT, "b": ROT}, params=("ratio",), required=("ratio",),
                   doc="lossless gear stage: ω_a = ratio·ω_b, T_b = ratio·T_a", expand=_ideal,
                   power_terms=("lossless",)),
)
