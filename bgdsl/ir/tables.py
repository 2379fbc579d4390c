"""Interpolation tables of the language: their data and the one Python interpolation.

Contract: a `TableData` is a checked grid (from `bgdsl.compiler.tables`): 1 to 3 axes, each
strictly increasing with at least two points, and the values in C order (the last axis varies
fastest), all in SI. `interpolate(table, xs)` is multilinear interpolation on that grid; outside
the axes it follows `table.outside`:

  clamp        the argument is held at the nearest end of its axis
  extrapolate  the end cell's linear law is continued
  error        `TableRangeError` naming the table, the axis and the range

The C back end's `bg_table` (bgdsl/native/kernels/00_common.c) computes the same, cell by cell;
the generated Python calls this function.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

OUTSIDE_POLICIES = ("clamp", "extrapolate", "error")
MAX_AXES = 3


class TableRangeError(ArithmeticError):
    """An argument outside the axis of a table whose policy is `error`."""


@dataclass(frozen=True)
class TableData:
    name: str
    path: str  # as shown in messages
    axis_names: tuple[str, ...]
    axes: tuple[tuple[float, ...], ...]
    values: tuple[float, ...]
    outside: str

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes)


def _cell(axis: tuple[float, ...], x: float, outside: str, table: TableData, k: int) -> tuple[int, float]:
    """The cell `i` (axis[i] ≤ x ≤ axis[i+1]) and the weight of its upper end."""
    lo, hi = axis[0], axis[-1]
    if not lo <= x <= hi:  # NaN falls here too and stays NaN through every policy
        if outside == "error" and not math.isnan(x):
            raise TableRangeError(f"table `{table.name}`: {table.axis_names[k]} = {x:.10g} is outside "
                                  f"[{lo:g}, {hi:g}] (SI units)")
        if outside == "clamp":
            x = lo if x < lo else hi if x > hi else x
    i = min(max(bisect.bisect_right(axis, x) - 1, 0), len(axis) - 2)
    return i, (x - axis[i]) / (axis[i + 1] - axis[i])


def interpolate(table: TableData, *xs: float) -> float:
    """The table's value at `xs` (one argument per axis, SI); see the module docstring."""
    cells = [_cell(axis, float(x), table.outside, table, k) for k, (axis, x) in enumerate(zip(table.axes, xs))]
    shape = table.shape
    total = 0.0
    for corner in range(1 << len(cells)):
        weight, index = 1.0, 0
        for k, (i, w) in enumerate(cells):
            up = (corner >> k) & 1
            weight *= w if up else 1.0 - w
            index = index * shape[k] + i + up
        total += weight * table.values[index]
    return total
