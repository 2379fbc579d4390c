"""The energy ledger over a time window [t1, t2] of a stored run, without simulating again.

Contract: `energy_window(run, t1, t2)` takes a run directory (or a `StoredRun` from `load_run`)
and returns a `Window` whose `ledger` is a `Ledger` over [t1, t2]: every element's energy is the
difference of its cumulative `X.energy` / `X.activity` columns (bgdsl.energy.cumulative) at the
two grid points, so the window is exactly the ledger the run would report for that interval
(the exact ledger to the solver's tolerance, the postprocessed one to its rectangle rule). The
window ends are moved to the nearest stored output times (a note says so when they move). The
co-simulated units' own energies (the `inst.3D` rows) are known over the whole run only: a window
of such a run leaves them out and says so. Bad windows raise `WindowError` with a code of
bgdsl.codes (EX050–EX053) and a help text; `parse_window("0.4..0.6 s")` reads the CLI form.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bgdsl.energy.cumulative import ACTIVITY_SUFFIX, ENERGY_SUFFIX
from bgdsl.energy.ledger import Ledger, assemble, element_energy
from bgdsl.units import TIME, UnitError, parse_unit


class WindowError(ValueError):
    """A window that cannot be taken: `code` (EX050–EX053), the message, and `help`."""

    def __init__(self, code: str, message: str, help: str | None = None):
        super().__init__(message)
        self.code = code
        self.help = help


@dataclass(frozen=True)
class StoredRun:
    """What a run directory holds that the analysis needs: the time series (with the cumulative
    energy columns), energy.csv and summary.json."""

    directory: Path | None
    table: pd.DataFrame
    energy: pd.DataFrame
    summary: dict


@dataclass(frozen=True)
class Window:
    requested: tuple[float, float]  # s, as asked for
    ledger: Ledger  # over the grid points used: ledger.t_start … ledger.t_end
    notes: tuple[tuple[str, str], ...] = ()  # (warning code, message)


def load_run(directory: str | Path) -> StoredRun:
    """Read a run directory written by `bgdsl run` (raises WindowError EX053 when it is not one)."""
    d = Path(directory)
    summary_path = d / "summary.json"
    if not summary_path.is_file():
        raise WindowError("EX053", f"`{d}` holds no stored run (no summary.json)",
                          help="give the directory of one variant, OUT/<model>/<variant>, written by `bgdsl run`")
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    name = (summary.get("files") or {}).get("timeseries")
    series = [d / name] if name else [d / "timeseries.csv", d / "timeseries.parquet"]
    path = next((p for p in series if p.is_file()), None)
    if path is None:
        raise WindowError("EX053", f"`{d}` has no time series", help="run the variant again with `bgdsl run`")
    table = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    energy = pd.read_csv(d / "energy.csv", keep_default_na=False)
    return StoredRun(d, table, energy, summary)


_SIDE_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S.*?)?\s*$")
_HELP = "write START..END with a time unit, e.g. `0.4..0.6 s` or `400..600 ms`"


def parse_window(text: str) -> tuple[float, float]:
    """`T1..T2 UNIT` or `T1 UNIT..T2 UNIT` (a time unit; seconds when none is given) → SI seconds."""
    parts = text.split("..")
    sides = [_SIDE_RE.match(p) for p in parts] if len(parts) == 2 else []
    if len(sides) != 2 or not all(sides):
        raise WindowError("EX052", f"cannot read the window `{text}`", help=_HELP)
    (a, unit_a), (b, unit_b) = (m.groups() for m in sides)  # type: ignore[union-attr]
    values = []
    for number, unit in ((a, unit_a or unit_b), (b, unit_b or unit_a)):
        factor = 1.0
        if unit:
            try:
                factor, dim, _offset = parse_unit(unit)
            except UnitError as exc:
                raise WindowError("EX052", f"the window `{text}`: {exc}", help=_HELP) from None
            if dim != TIME:
                raise WindowError("EX052", f"the window `{text}` is in `{unit}`, which is not a time",
                                  help=_HELP)
        values.append(float(number) * factor)
    return values[0], values[1]


def _grid_index(t: np.ndarray, when: float) -> int:
    return int(np.argmin(np.abs(t - when)))


def energy_window(run: StoredRun | str | Path, t1: float, t2: float) -> Window:
    """The ledger over [t1, t2] (s) from stored results; see the module contract."""
    stored = run if isinstance(run, StoredRun) else load_run(run)
    table = stored.table
    t = table["time"].to_numpy(dtype=float)
    if not any(c.endswith(ENERGY_SUFFIX) for c in table.columns):
        raise WindowError("EX053", "the stored time series has no cumulative energy columns (`X.energy`)",
                          help="it was written by an older bgdsl; run the variant again")
    if not (math.isfinite(t1) and math.isfinite(t2)) or t1 >= t2:
        raise WindowError("EX051", f"the window {t1:g} … {t2:g} s is empty or reversed",
                          help="give START..END with START < END")
    lo, hi = float(t[0]), float(t[-1])
    slack = 1e-9 * max(hi - lo, 1e-300)  # the grid's own round-off, not a real excess
    if t1 < lo - slack or t2 > hi + slack:
        raise WindowError("EX050", f"the window {t1:g} … {t2:g} s is outside the stored run {lo:g} … {hi:g} s",
                          help="choose a window inside the run, or run longer (`simulate { t_end = … }`)")
    i1, i2 = _grid_index(t, t1), _grid_index(t, t2)
    if i1 >= i2:
        raise WindowError("EX051", f"the window {t1:g} … {t2:g} s holds no output step of the run "
                          f"(output grid spacing about {(hi - lo) / max(len(t) - 1, 1):g} s)",
                          help="widen the window or run with a finer `simulate { output_step = … }`")
    notes: list[tuple[str, str]] = []
    g1, g2 = float(t[i1]), float(t[i2])
    if abs(g1 - t1) > slack or abs(g2 - t2) > slack:
        notes.append(("WX050", f"the window {t1:g} … {t2:g} s was moved to the stored output times "
                               f"{g1:.9g} … {g2:.9g} s (energies are exact at grid points only)"))
    ledger, left_out = ledger_between(stored, g1, g2)
    if left_out:
        notes.append(("WX051", "left out (their energies are stored for the whole run only): "
                               + ", ".join(f"`{n}`" for n in left_out)
                               + " — the window's residual includes their change of energy"))
    return Window((t1, t2), ledger, tuple(notes))


def ledger_between(stored: StoredRun, t1: float, t2: float) -> tuple[Ledger, list[str]]:
    """The ledger over [t1, t2] (s, inside the stored run) and the elements left out (energies
    stored for the whole run only). The cumulative columns are read at t1 and t2 by linear
    interpolation on the output grid: exact at grid points, between them in error by the curvature
    of the cumulative energy over one output step (bgdsl.energy.cycles uses this for boundaries
    that fall between steps)."""
    table, summary = stored.table, stored.summary
    t = table["time"].to_numpy(dtype=float)
    duration = t2 - t1
    rows = []
    left_out = []
    for rec in stored.energy.to_dict("records"):
        name = rec["element"]
        col = name + ENERGY_SUFFIX
        if col not in table:
            left_out.append(name)
            continue
        e = table[col].to_numpy(dtype=float)
        a = table[name + ACTIVITY_SUFFIX].to_numpy(dtype=float)
        rows.append(element_energy(name, rec["kind"], rec["role"], rec["component"], rec["category"],
                                   float(np.interp(t2, t, e) - np.interp(t1, t, e)),
                                   float(np.interp(t2, t, a) - np.interp(t1, t, a)), duration))
    instances = [(n, f["type"], f["category"], f["fidelity"]) for n, f in (summary.get("fidelity") or {}).items()]
    method = (summary.get("ledger") or {}).get("method", "exact")
    return assemble(method, t1, t2, rows, instances), left_out
