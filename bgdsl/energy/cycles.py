"""Per-cycle energies of a stored run: the cycle boundaries, each whole cycle's ledger, the test
for cyclic steady state, and the means over the last K whole cycles.

Contract: `cycle_spec(settings)` reads the evaluated `simulate { cycle …, steady { … } }` settings
(None when no cycle is declared). `analyse(stored, spec)` takes a `StoredRun` (bgdsl.energy.window)
and returns `Cycles`: the boundaries t_0 < t_1 < … of every whole cycle inside the run (t_0 is the
run's start), one `Ledger` per whole cycle, the relative change of each cycle against the one before,
whether and where steady state was reached, and the ledger over the last K = `last` whole cycles
(`window`), from which every mean power is taken. Energies are differences of the cumulative
`X.energy` columns at the boundaries (bgdsl.energy.window.ledger_between), so a cycle's ledger is
as exact as the run's ledger wherever a boundary is an output time.

Boundaries. A period T: t_k = t_start + k·T, exact output times when T is a multiple of the output
step (else interpolated, with warning WX081). An angle per cycle of a flow: the angle is the
trapezoidal integral of that flow's column on the output grid, and t_k is where it first reaches
k·angle, interpolated linearly between the two output times around it; the energies there are
interpolated linearly too. Both errors are of second order in the output step (the speed's and the
cumulative energy's curvature over one step).

Steady state: each cycle's energies (supplied, stored, dissipated and dissipated per category) are
compared with the previous cycle's, relative to the largest of the cycle's supplied, dissipated and
stored energy; steady state is reached at the first cycle n that ends `last` consecutive cycles each
changing less than `tol`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from bgdsl.energy.ledger import Ledger
from bgdsl.energy.window import StoredRun, ledger_between

DEFAULT_LAST = 3  # whole cycles the means are taken over when `steady { last = … }` is not given
DEFAULT_TOL = 1e-4
DEFAULT_MAX_CYCLES = 50


@dataclass(frozen=True)
class SteadySpec:
    tol: float = DEFAULT_TOL
    max_cycles: int = DEFAULT_MAX_CYCLES


@dataclass(frozen=True)
class CycleSpec:
    period: float | None = None  # s, a period cycle
    angle: float | None = None  # rad per cycle of the flow `of`
    of: str | None = None
    last: int = DEFAULT_LAST
    steady: SteadySpec | None = None

    @property
    def kind(self) -> str:
        return "period" if self.period is not None else "angle"


def cycle_spec(settings: Mapping[str, Any]) -> CycleSpec | None:
    """The declared cycle of evaluated simulate settings (SI), or None."""
    cycle = settings.get("cycle")
    if cycle is None:
        return None
    steady = settings.get("steady")
    last = DEFAULT_LAST
    spec_steady = None
    if isinstance(steady, dict):
        last = int(steady.get("last", DEFAULT_LAST))
        spec_steady = SteadySpec(float(steady.get("tol", DEFAULT_TOL)),
                                 int(steady.get("max_cycles", DEFAULT_MAX_CYCLES)))
    if isinstance(cycle, dict):
        return CycleSpec(angle=float(cycle["angle"]), of=str(cycle["of"]), last=last, steady=spec_steady)
    return CycleSpec(period=float(cycle), last=last, steady=spec_steady)


@dataclass(frozen=True)
class Cycles:
    spec: CycleSpec
    boundaries: tuple[float, ...]  # s: t_0 … t_n of the n whole cycles
    ledgers: tuple[Ledger, ...]  # one per whole cycle
    changes: tuple[float | None, ...]  # relative change against the previous cycle (None for the first)
    steady_at: int | None  # 1-based cycle at which steady state was reached, None if not (or not asked)
    window: Ledger | None  # over the last K whole cycles
    last: int  # K actually used (fewer when the run holds fewer whole cycles)
    on_grid: bool  # every boundary is an output time
    notes: tuple[tuple[str, str], ...] = ()

    @property
    def count(self) -> int:
        return len(self.ledgers)

    @property
    def mean_period_s(self) -> float | None:
        return self.window.duration / self.last if self.window is not None else None


def column_of(stored: StoredRun, name: str) -> str:
    """The time-series column of a cycle's flow: the signal `name`, else the element's `name.f`."""
    return name if name in stored.table.columns else f"{name}.f"


def boundaries(stored: StoredRun, spec: CycleSpec) -> np.ndarray:
    """t_0 = the run's start, then the end of every whole cycle inside the run (s)."""
    t = stored.table["time"].to_numpy(dtype=float)
    t0, t1 = float(t[0]), float(t[-1])
    slack = 1e-9 * max(t1 - t0, 1e-300)
    if spec.period is not None:
        n = math.floor((t1 - t0 + slack) / spec.period)
        return t0 + spec.period * np.arange(n + 1)
    flow = stored.table[column_of(stored, str(spec.of))].to_numpy(dtype=float)
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (flow[1:] + flow[:-1]) * np.diff(t))])
    if theta[-1] < 0:  # a shaft that turns backwards still counts whole turns
        theta = -theta
    reached = np.maximum.accumulate(theta)  # first time each level is reached
    levels = spec.angle * np.arange(1, math.floor(reached[-1] / spec.angle * (1 + 1e-12)) + 1)
    out = [t0]
    for level in levels:
        i = int(np.searchsorted(reached, level))
        i = min(max(i, 1), len(t) - 1)
        a, b = reached[i - 1], reached[i]
        frac = 1.0 if b <= a else (level - a) / (b - a)
        out.append(float(t[i - 1] + frac * (t[i] - t[i - 1])))
    return np.asarray(out)


def _vector(ledger: Ledger, categories: list[str]) -> np.ndarray:
    b = ledger.balance
    return np.array([b.supplied_J, b.stored_J, b.dissipated_J, *(ledger.by_category.get(c, 0.0) for c in categories)])


def relative_changes(ledgers: tuple[Ledger, ...]) -> list[float | None]:
    """Each cycle's largest change of energy against the previous cycle, relative to the largest
    of its supplied, dissipated and stored energy (None for the first cycle)."""
    categories = sorted({c for lg in ledgers for c in lg.by_category})
    out: list[float | None] = [None] if ledgers else []
    for prev, cur in zip(ledgers, ledgers[1:]):
        b = cur.balance
        scale = max(abs(b.supplied_J), abs(b.dissipated_J), abs(b.stored_J))
        diff = float(np.max(np.abs(_vector(cur, categories) - _vector(prev, categories))))
        out.append(0.0 if scale == 0 and diff == 0 else diff / scale if scale > 0 else math.inf)
    return out


def steady_cycle(changes: list[float | None], tol: float, last: int) -> int | None:
    """The first 1-based cycle n ending `last` consecutive changes below `tol`, else None."""
    run = 0
    for n, c in enumerate(changes, start=1):
        run = run + 1 if c is not None and c < tol else 0
        if run >= last:
            return n
    return None


def analyse(stored: StoredRun, spec: CycleSpec) -> Cycles:
    """The per-cycle analysis of a stored run (see the module contract)."""
    t = stored.table["time"].to_numpy(dtype=float)
    edges = boundaries(stored, spec)
    step = float(np.min(np.diff(t))) if len(t) > 1 else 0.0
    tol_grid = 1e-6 * step
    on_grid = bool(all(np.min(np.abs(t - b)) <= tol_grid for b in edges))
    pairs = [ledger_between(stored, float(a), float(b)) for a, b in zip(edges, edges[1:])]
    ledgers = tuple(lg for lg, _ in pairs)
    changes = relative_changes(ledgers)
    notes: list[tuple[str, str]] = []
    left_out = sorted({n for _, names in pairs for n in names})
    if left_out:
        notes.append(("WX051", "left out of the per-cycle ledgers (their energies are stored for the whole run "
                               "only): " + ", ".join(f"`{n}`" for n in left_out)
                               + " — each cycle's residual includes their change of energy"))
    if not on_grid and spec.period is not None:
        notes.append(("WX081", f"the period {spec.period:g} s is not a multiple of the output step {step:g} s: "
                               "energies at the cycle boundaries are interpolated between output times"))
    k = min(spec.last, len(ledgers))
    if k < spec.last:
        notes.append(("WX082", f"the run holds {len(ledgers)} whole cycle(s), fewer than the {spec.last} "
                               "the means are to be taken over" + ("" if k else ": no per-cycle figures")))
    steady_at = steady_cycle(changes, spec.steady.tol, spec.last) if spec.steady is not None else None
    if spec.steady is not None and steady_at is None:
        last_change = next((c for c in reversed(changes) if c is not None), None)
        notes.append(("WX080", f"no cyclic steady state within {len(ledgers)} cycle(s) (max_cycles = "
                               f"{spec.steady.max_cycles}): the last change per cycle is "
                               f"{'—' if last_change is None else f'{last_change:.3g}'}, above tol = "
                               f"{spec.steady.tol:g}"))
    window = ledger_between(stored, float(edges[-1 - k]), float(edges[-1]))[0] if k else None
    return Cycles(spec, tuple(float(x) for x in edges), ledgers, tuple(changes), steady_at, window, k, on_grid,
                  tuple(notes))
