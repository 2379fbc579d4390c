"""The per-cycle part of a variant's report: summary.json's `cycles`, cycles.csv and the
report.md section, from a `Cycles` analysis (bgdsl.energy.cycles) of stored results.

Contract: `cycles_section(c)` is the JSON-ready `cycles` document (keys in docs/outputs.md), in
which every mean power is over the last K whole cycles; `cycles_frame(c)` has one row per whole
cycle (columns `CYCLE_COLUMNS`, then `dissipated_J:<category>`); `cycles_md(doc, csv_name)` the
Markdown lines, `cycles_line(doc)` the console's line.
"""

from __future__ import annotations

import math

import pandas as pd

from bgdsl.energy.cycles import Cycles
from bgdsl.energy.ledger import Ledger
from bgdsl.report.fmt import fmt_pct, num
from bgdsl.report.table import md_table

CYCLE_COLUMNS = ("cycle", "t_start_s", "t_end_s", "period_s", "supplied_J", "stored_J", "dissipated_J",
                 "mean_input_power_W", "change")


def _shares(ledger: Ledger) -> dict[str, float | None]:
    total = sum(ledger.by_category.values())
    return {c: (v / total if total > 0 else None) for c, v in sorted(ledger.by_category.items())}


def cycles_section(c: Cycles, flow_unit: str = "") -> dict:
    """`flow_unit`: the unit of the counted flow's column (columns.csv), which names the angle's."""
    spec, w = c.spec, c.window
    doc: dict = {
        "kind": spec.kind, "period_s": spec.period, "angle_rad": spec.angle, "of": spec.of,
        "angle_unit": flow_unit.removesuffix("/s") if spec.kind == "angle" and flow_unit.endswith("/s") else None,
        "boundaries": "output grid" if c.on_grid else "interpolated",
        "count": c.count, "last": c.last, "window": None if w is None else [w.t_start, w.t_end],
        "mean_period_s": c.mean_period_s,
        "steady": None if spec.steady is None else {
            "tol": spec.steady.tol, "max_cycles": spec.steady.max_cycles, "reached": c.steady_at is not None,
            "at_cycle": c.steady_at, "last_change": c.changes[-1] if c.changes else None},
        "per_cycle": None, "mean_input_power_W": None, "mean_dissipated_power_W": None,
        "mean_stored_power_W": None, "mean_power_by_category_W": None, "shares": None,
        "warnings": [{"code": code, "message": msg} for code, msg in c.notes],
    }
    if w is not None:
        b, k, d = w.balance, c.last, w.duration
        doc.update({
            "per_cycle": {"supplied_J": b.supplied_J / k, "stored_J": b.stored_J / k,
                          "dissipated_J": b.dissipated_J / k,
                          "by_category_J": {cat: v / k for cat, v in sorted(w.by_category.items())}},
            "mean_input_power_W": b.supplied_J / d, "mean_dissipated_power_W": b.dissipated_J / d,
            "mean_stored_power_W": b.stored_J / d,
            "mean_power_by_category_W": {cat: v / d for cat, v in sorted(w.by_category.items())},
            "shares": _shares(w)})
    return doc


def cycles_frame(c: Cycles) -> pd.DataFrame:
    cats = sorted({cat for lg in c.ledgers for cat in lg.by_category})
    rows = []
    for i, (lg, change) in enumerate(zip(c.ledgers, c.changes), start=1):
        b = lg.balance
        rows.append({"cycle": i, "t_start_s": lg.t_start, "t_end_s": lg.t_end, "period_s": lg.duration,
                     "supplied_J": b.supplied_J, "stored_J": b.stored_J, "dissipated_J": b.dissipated_J,
                     "mean_input_power_W": b.supplied_J / lg.duration, "change": change,
                     **{f"dissipated_J:{cat}": lg.by_category.get(cat, 0.0) for cat in cats}})
    return pd.DataFrame(rows, columns=[*CYCLE_COLUMNS, *(f"dissipated_J:{cat}" for cat in cats)])


def cycles_md(doc: dict, csv_name: str | None = "cycles.csv") -> list[str]:
    """The report.md section "Per cycle" (the headline mean powers are these)."""
    what = (f"a period of {num(doc['period_s'])} s" if doc["kind"] == "period"
            else f"{_amount(doc)} of `{doc['of']}` per cycle")
    out = ["## Per cycle", "",
           f"The cycle is {what}; the run holds {doc['count']} whole cycle(s). Every mean power here is over the "
           f"last {doc['last']} whole cycle(s) ({_window(doc)}), energies at the cycle boundaries are read "
           f"from the cumulative ledger ({doc['boundaries']})."
           + (f" Every cycle: [`{csv_name}`]({csv_name})." if csv_name else ""), ""]
    st = doc["steady"]
    if st is not None:
        out += [(f"Cyclic steady state reached at cycle {st['at_cycle']} (change per cycle below {num(st['tol'])})."
                 if st["reached"] else
                 f"⚠ **No cyclic steady state** within {doc['count']} cycles (max_cycles = {st['max_cycles']}, "
                 f"tol = {num(st['tol'])})."), ""]
    for w in doc["warnings"]:
        out += [f"⚠ {w['code']}: {w['message']}", ""]
    if doc["per_cycle"] is None:
        return out
    pc = doc["per_cycle"]
    out += [f"**Mean input power over whole cycles: {num(doc['mean_input_power_W'])} W**; dissipated "
            f"{num(doc['mean_dissipated_power_W'])} W; per cycle {num(pc['supplied_J'])} J supplied, "
            f"{num(pc['dissipated_J'])} J dissipated, {num(pc['stored_J'])} J Δ stored.", ""]
    rows = [[f"`{cat}`", num(j), num(doc["mean_power_by_category_W"][cat]),
             fmt_pct(doc["shares"][cat]) if doc["shares"][cat] is not None else "—"]
            for cat, j in pc["by_category_J"].items()]
    if rows:
        out += [*md_table(["category", "dissipated per cycle [J]", "mean power [W]", "share"], rows, "lrrr"), ""]
    return out


def cycles_line(doc: dict) -> str:
    """One line for the console: the mean input power over whole cycles and the steady state."""
    st = doc["steady"]
    state = "" if st is None else (f", steady at cycle {st['at_cycle']}" if st["reached"] else ", not steady")
    if doc["per_cycle"] is None:
        return f"cycles: {doc['count']} whole cycle(s){state}: too few for the per-cycle figures"
    return (f"per cycle (last {doc['last']} of {doc['count']} whole cycles{state}): "
            f"{doc['per_cycle']['supplied_J']:.4g} J supplied, mean input power {doc['mean_input_power_W']:.4g} W")


def _amount(doc: dict) -> str:
    """The angle per cycle in the unit of the flow's integral; a shaft's in degrees too."""
    unit = doc.get("angle_unit")
    if unit == "rad":
        return f"{num(doc['angle_rad'])} rad ({num(math.degrees(doc['angle_rad']))}°)"
    return f"{num(doc['angle_rad'])} {unit}" if unit else num(doc["angle_rad"])


def _window(doc: dict) -> str:
    t1, t2 = doc["window"]
    return f"{num(t1)} … {num(t2)} s, mean period {num(doc['mean_period_s'])} s"
