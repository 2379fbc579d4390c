"""Number formatting shared by the reports (Markdown tables, figure labels)."""

from __future__ import annotations


def num(x: float | None, digits: int = 4) -> str:
    """A number with `digits` significant digits; "—" for a missing one."""
    if x is None:
        return "—"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def fmt_J(x: float) -> str:
    """Energy with an SI prefix and 3 significant digits ("not finite" for inf/NaN)."""
    if x != x or x in (float("inf"), float("-inf")):
        return "not finite"
    ax = abs(x)
    for factor, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n")):
        if ax >= factor:
            return f"{x / factor:.3g} {prefix}J"
    return f"{x:.3g} J" if ax else "0 J"


def fmt_pct(share: float) -> str:
    """A fraction as a percentage: one decimal, two significant digits below 0.1 %."""
    p = 100 * share
    if p == 0:
        return "0 %"
    return f"{p:.1f} %" if abs(p) >= 0.1 else f"{p:.2g} %"
