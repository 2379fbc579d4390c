"""What `bgdsl energy` prints: the energy tables of a stored run over a window, as text, CSV or JSON.

Contract: `window_tables(stored, window, limits)` returns the tables of a `Window` (bgdsl.energy.
window) as pandas DataFrames keyed `element`, `category`, `component`, `source`, `two_port` and
`bearing` (the last from bgdsl.report.bearings, over the same window); `window_text(...)` the
readable Markdown of them, `window_json(...)` one JSON-ready dict. Stored results only.
"""

from __future__ import annotations

import pandas as pd

from bgdsl.energy.throughput import component_flows, gross_input_J, source_flows
from bgdsl.energy.window import StoredRun, Window
from bgdsl.report.bearings import Limits, bearing_frame, bearing_rows
from bgdsl.report.data import ENERGY_COLUMNS, by_category, energy_frame, json_safe, throughput_section
from bgdsl.report.fmt import num
from bgdsl.report.sections import bearings_md, throughput_md
from bgdsl.report.table import md_table

TABLES = ("element", "category", "component", "source", "two_port", "bearing")


def window_tables(stored: StoredRun, window: Window, limits: Limits) -> dict[str, pd.DataFrame]:
    ledger = window.ledger
    cats = by_category(ledger)
    comps = [{"component": c.name, "type": c.type_name, "category": c.category, "fidelity": c.fidelity,
              "supplied_J": c.supplied_J, "stored_J": c.stored_J, "dissipated_J": c.dissipated_J,
              "residual_J": c.balance.residual_J, "activity_J": c.activity_J,
              "mean_loss_power_W": c.dissipated_J / ledger.duration} for c in ledger.components]
    sources = [{"source": s.element, "component": s.component, "category": s.category, "delivered_J": s.delivered_J,
                "absorbed_J": s.absorbed_J, "net_J": s.net_J} for s in source_flows(ledger)]
    flows = [{"component": f.name, "type": f.type_name, "fidelity": f.fidelity, "in_J": f.in_J, "out_J": f.out_J,
              "lost_J": f.lost_J, "stored_J": f.stored_J, "efficiency": f.efficiency} for f in component_flows(ledger)]
    bearings = bearing_rows(stored.table, stored.summary.get("fidelity") or {}, ledger, limits)
    return {"element": energy_frame(ledger),
            "category": pd.DataFrame([{"category": k, **v} for k, v in cats.items()]),
            "component": pd.DataFrame(comps), "source": pd.DataFrame(sources), "two_port": pd.DataFrame(flows),
            "bearing": bearing_frame(bearings)}


def _header(stored: StoredRun, window: Window) -> list[str]:
    s = stored.summary
    led = window.ledger
    b = led.balance
    gross = gross_input_J(led)
    label = f"{s['model']['name']} / {s['variant']['name']}"
    return [f"# Energy over {num(led.t_start, 9)} … {num(led.t_end, 9)} s: {label}", "",
            f"{led.method} ledger, from the stored cumulative energies (docs/outputs.md); duration "
            f"{num(led.duration)} s. Mean input power {num(led.mean_input_power_W)} W net, "
            f"{num(gross / led.duration if led.duration > 0 else 0.0)} W gross.", "",
            f"Balance: supplied {num(b.supplied_J, 8)} J = Δ stored {num(b.stored_J, 8)} J + dissipated "
            f"{num(b.dissipated_J, 8)} J + residual {num(b.residual_J, 3)} J"
            + (f" ({num(abs(b.residual_J) / gross, 3)} of the gross supplied {num(gross)} J)." if gross > 0 else "."),
            ""]


def window_text(stored: StoredRun, window: Window, limits: Limits) -> str:
    ledger = window.ledger
    out = _header(stored, window)
    cats = by_category(ledger)
    out += ["## By category", ""]
    out += md_table(["category", "dissipated [J]", "Δ stored [J]", "supplied [J]", "activity [J]"],
                    [[f"`{c}`", num(v["dissipated_J"]), num(v["stored_J"]), num(v["supplied_J"]), num(v["activity_J"])]
                     for c, v in cats.items()])
    out += ["", "## By element", ""]
    rows = [[f"`{e.element}`", e.kind, e.role, num(e.supplied_J), num(e.stored_J), num(e.dissipated_J),
             num(e.transferred_J), num(e.activity_J), num(e.mean_power_W)]
            for e in ledger.elements if e.role != "lossless"]
    out += md_table(["element", "kind", "role", "supplied [J]", "Δ stored [J]", "dissipated [J]", "transferred [J]",
                     "activity [J]", "mean power [W]"], rows, "lllrrrrrr")
    out += [""]
    out += throughput_md(throughput_section(ledger), ledger.duration)
    bearings = bearing_rows(stored.table, stored.summary.get("fidelity") or {}, ledger, limits)
    out += bearings_md(bearings, limits, csv_name=None)
    return "\n".join(out).rstrip() + "\n"


def window_json(stored: StoredRun, window: Window, limits: Limits) -> dict:
    tables = window_tables(stored, window, limits)
    led = window.ledger
    b = led.balance
    return json_safe({"t_start": led.t_start, "t_end": led.t_end, "requested": list(window.requested),
                      "method": led.method,
                      "balance": {"supplied_J": b.supplied_J, "stored_J": b.stored_J, "dissipated_J": b.dissipated_J,
                                  "residual_J": b.residual_J, "relative": b.relative},
                      "throughput": throughput_section(led),
                      **{name: df.to_dict("records") for name, df in tables.items()}})


__all__ = ["ENERGY_COLUMNS", "TABLES", "window_json", "window_tables", "window_text"]
