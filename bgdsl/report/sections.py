"""report.md sections of the energy analysis: throughput and efficiency, bearing diagnostics.

Contract: each function returns Markdown lines from the summary document (`summary.json`'s
`throughput`) or the diagnosed rows (bgdsl.report.bearings) — stored results only; `report_md`
places them. Also used by `bgdsl energy` to print a window's tables.
"""

from __future__ import annotations

from bgdsl.report.bearings import PARTS, BearingRow, Limits
from bgdsl.report.fmt import fmt_pct, num
from bgdsl.report.table import md_cell, md_table

WARN = "⚠"


def throughput_md(throughput: dict, duration: float) -> list[str]:
    """Sources (delivered and absorbed separately) and the components with two or more power ends
    (no section when the model has neither)."""
    if not throughput["sources"] and not throughput["components"]:
        return []
    out = ["## Throughput and efficiency", "",
           "What each source delivered and absorbed (the net is their difference: a load modelled as a source "
           "absorbs), and for every component with two or more power ends — ports and inner sources — the "
           "energy in, out, lost inside and its efficiency out/in over the run (the direction of a port is the "
           "sign of its energy).", ""]
    rows = [[f"`{n}`", num(s["delivered_J"]), num(s["absorbed_J"]), num(s["net_J"]),
             num(s["delivered_J"] / duration) if duration > 0 else "—"] for n, s in throughput["sources"].items()]
    if rows:
        out += md_table(["source", "delivered [J]", "absorbed [J]", "net [J]", "mean delivered power [W]"], rows,
                        "lrrrr")
        out += [""]
    comps = throughput["components"]
    if comps:
        rows = [[f"`{n}`", md_cell(f"{c['type']} · {c['fidelity']}"), num(c["in_J"]), num(c["out_J"]),
                 num(c["lost_J"]), num(c["stored_J"]),
                 fmt_pct(c["efficiency"]) if c["efficiency"] is not None else "—"] for n, c in comps.items()]
        out += md_table(["component", "type · fidelity", "in [J]", "out [J]", "lost [J]", "Δ stored [J]",
                         "efficiency"], rows, "llrrrrr")
        out += [""]
    return out


def bearings_md(rows: list[BearingRow], limits: Limits, csv_name: str | None = "bearings.csv") -> list[str]:
    """Every rolling bearing, sorted by mean loss power: loads, life, static safety, loss parts."""
    if not rows:
        return []
    out = ["## Bearing diagnostics", "",
           f"All {len(rows)} rolling bearings, by mean loss power. Loads from the stored `Fr`, `Fa` inputs: mean, "
           "peak and cubic mean (∫|F|³ dt / T)^(1/3); P the equivalent dynamic load (ISO 281 X/Y factors, "
           "averaged over revolutions), L10h the ISO 281 basic rating life at the mean speed, s0 = C0 / peak P0. "
           "Thresholds: L10h ≥ " + num(limits.min_life_h) + " h, s0 ≥ " + num(limits.min_s0)
           + " (`simulate { bearing_life_min = …, bearing_s0_min = … }`). The loss parts are the SKF model's "
           "rolling, sliding, seal and drag moments on the stored loads and speed (`bearing.skf` only); their "
           "sum differs from the exact loss by the output grid's quadrature."
           + (f" All columns: [`{csv_name}`]({csv_name})." if csv_name else ""), ""]
    table = []
    for r in rows:
        parts = r.parts_W
        split = " / ".join(num(parts[p], 3) for p in PARTS) if parts else "—"
        life = num(r.L10h, 3) if r.L10h is not None else "—"
        s0 = num(r.s0, 3) if r.s0 is not None else "—"
        codes = {c for c, _m in r.warnings}
        radial = f"{num(r.radial.mean)} / {num(r.radial.peak)} / {num(r.radial.cubic_mean)}"
        axial = f"{num(r.axial.mean)} / {num(r.axial.peak)}"
        table.append([f"`{r.name}`", r.designation, num(r.mean_speed_rpm), radial, axial,
                      num(r.P), (WARN + " " if "WX052" in codes else "") + life,
                      (WARN + " " if "WX053" in codes else "") + s0, num(r.loss_W), split])
    out += md_table(["bearing", "designation", "n [rpm]", "Fr mean / peak / cubic [N]", "Fa mean / peak [N]",
                     "P [N]", "L10h [h]", "s0", "loss [W]", "rolling / sliding / seal / drag [W]"], table,
                    "llrrrrrrrr")
    warned = [m for r in rows for _c, m in r.warnings]
    if warned:
        out += ["", f"{WARN} {len(warned)} bearing check{'s' if len(warned) != 1 else ''} below the thresholds:", ""]
        out += [f"- {m}" for m in warned]
    no_rating = [r.name for r in rows if r.C is None]
    if no_rating:
        out += ["", "No load rating in the catalogue (no L10h, s0): " + ", ".join(f"`{n}`" for n in no_rating) + "."]
    return [*out, ""]
