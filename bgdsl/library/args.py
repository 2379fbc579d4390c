"""Reading the arguments of a built-in implementation: numbers with their dimension, and choices.

Contract: helpers for `expand(ctx)` functions of the library modules. `number` returns an SI float
and fails (EU003, pointing at the fidelity line) when the argument has the wrong dimension or lies
outside its range; a bare number is taken to be in SI, as for primitive element arguments. `choice`
returns one of a fixed set of strings. Nothing here is used at run time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from bgdsl.ir.expand import ExpandContext, fail_unknown
from bgdsl.units import DIMENSIONLESS, Dim, Quantity

_MISSING = object()


def number(ctx: ExpandContext, name: str, default: float | object | None = _MISSING, dim: Dim | None = None,
           *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
           hi_open: bool = False) -> float:
    """The argument `name` as an SI float (`default` when it is not given; required without one)."""
    raw = ctx.params.get(name, _MISSING)
    if raw is _MISSING:
        if default is _MISSING or default is None:
            raise ctx.fail(f"needs the argument `{name}`")
        return float(default)  # type: ignore[arg-type]
    if isinstance(raw, str):
        raise ctx.fail(f"`{name}` must be a number, got the string \"{raw}\"")
    if isinstance(raw, Quantity):
        if dim is not None and raw.dim != dim and not raw.dim.is_dimensionless:
            raise ctx.fail(f"dimension mismatch: `{name}` is {raw.dim.in_words()}, it should be {dim.in_words()}",
                           help=f"give `{name}` in a unit of {dim}")
        if dim is not None and dim == DIMENSIONLESS and not raw.dim.is_dimensionless:
            raise ctx.fail(f"`{name}` must be dimensionless, it is {raw.dim.in_words()}")
        value = float(raw.value)
    else:
        value = float(raw)  # type: ignore[arg-type]
    if not math.isfinite(value):
        raise ctx.fail(f"`{name}` must be finite, got {value:g}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise ctx.fail(f"`{name}` must be {'>' if lo_open else '≥'} {lo:g}, got {value:g}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        raise ctx.fail(f"`{name}` must be {'<' if hi_open else '≤'} {hi:g}, got {value:g}")
    return value


def choice(ctx: ExpandContext, name: str, default: str, choices: Iterable[str]) -> str:
    """The string argument `name`, one of `choices`."""
    options = tuple(choices)
    raw = ctx.params.get(name, default)
    if not isinstance(raw, str):
        raise ctx.fail(f"`{name}` must be a string: one of {', '.join(repr(c) for c in options)}")
    if raw not in options:
        raise fail_unknown(ctx, name, raw, options)
    return raw


def text(ctx: ExpandContext, name: str, default: str | None = None) -> str | None:
    """A free string argument (a file name), or `default`."""
    raw = ctx.params.get(name, default)
    if raw is not None and not isinstance(raw, str):
        raise ctx.fail(f"`{name}` must be a string")
    return raw
