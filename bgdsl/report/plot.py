"""`bgdsl plot`: chosen signals of a stored run, drawn to a PNG.

Contract: `plot_signals(table, units, signals, path, title)` draws every signal (a column of the
time series) against time, one panel per unit so that each axis carries one unit (N·m beside
rad/s would share no scale), and writes the PNG atomically. `unknown_signals(columns, signals)`
lists the names that are not columns, each with a did-you-mean. Non-finite samples are left out
(bgdsl.report.figures.finite_or_nan) and said so on the figure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from bgdsl.names import did_you_mean
from bgdsl.report.figures import MAX_POINTS, _note, _save, _title, finite_or_nan

#: Line colours with contrast on white (matplotlib's tab10), in order of the signals.
LINE_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
               "#bcbd22", "#17becf")
PANEL_IN = 2.4  # inches per panel: tick labels of a stacked panel stay clear of the next


def unknown_signals(columns: Sequence[str], signals: Sequence[str]) -> list[tuple[str, str | None]]:
    """(name, hint) for every requested signal that is not a column of the time series."""
    return [(s, did_you_mean(s, columns)) for s in signals if s not in columns]


def plot_signals(table, units: Mapping[str, str], signals: Sequence[str], path: Path, title: str) -> None:
    by_unit: dict[str, list[str]] = {}
    for s in signals:
        by_unit.setdefault(units.get(s, "") or "1", []).append(s)
    n = len(by_unit)
    top, bottom = 0.9, 0.65
    fig = Figure(figsize=(9.5, top + bottom + PANEL_IN * n + 0.35 * (n - 1)))
    h = fig.get_figheight()
    _title(fig, title, ", ".join(signals))
    t = finite_or_nan(table["time"].to_numpy())
    step = max(1, len(t) // MAX_POINTS)
    left_out, k = 0, 0
    axes: list[Any] = []
    for i, (unit, names) in enumerate(by_unit.items()):
        y0 = bottom + (n - 1 - i) * (PANEL_IN + 0.35)
        ax = fig.add_axes((0.1, y0 / h, 0.64, PANEL_IN / h), sharex=axes[0] if axes else None)
        axes.append(ax)
        for name in names:
            y = finite_or_nan(table[name].to_numpy())
            left_out += int(np.isnan(y).sum())
            ax.plot(t[::step], y[::step], linewidth=1.1, color=LINE_COLORS[k % len(LINE_COLORS)], label=name)
            k += 1
        ax.set_ylabel(f"[{unit}]")
        ax.grid(color="#dddddd", linewidth=0.6)
        ax.spines[["top", "right"]].set_visible(False)
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9, frameon=False)
        if i < n - 1:
            for lab in ax.get_xticklabels():
                lab.set_visible(False)
    axes[-1].set_xlabel("time [s]")
    if np.isfinite(t).any():
        lo, hi = float(np.nanmin(t)), float(np.nanmax(t))
        axes[0].set_xlim(lo, hi if hi > lo else lo + 1)
    _note(fig, f"{left_out} non-finite samples left out" if left_out else None)
    _save(fig, path)
