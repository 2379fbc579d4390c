"""Comparing the variants of one model: comparison.csv and comparison.md, from their summaries.

Contract: `comparison_frame(summaries)` is one row per variant (in run order) with its totals, the
dissipated energy and share of every category, and the deltas against the baseline — the variant
named `baseline` if it ran, else the first one. Failed runs keep their row (status "failed") but
get no deltas. `write_comparison(model_dir, summaries)` writes both files atomically and returns
their paths. Columns are documented in docs/outputs.md.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from bgdsl.atomic import write_csv, write_text
from bgdsl.report.fmt import fmt_pct, num
from bgdsl.report.markdown import WARN, _table

TOTALS = ("supplied_J", "stored_J", "dissipated_J", "mean_input_power_W")


def baseline_index(summaries: list[dict]) -> int:
    names = [s["variant"]["name"] for s in summaries]
    return names.index("baseline") if "baseline" in names else 0


def categories(summaries: list[dict]) -> list[str]:
    """Every category of every variant, largest total dissipation first."""
    total: dict[str, float] = {}
    for s in summaries:
        for c, v in s["by_category"].items():
            total[c] = total.get(c, 0.0) + v["dissipated_J"]
    return sorted(total, key=lambda c: (-total[c], c))


def comparison_frame(summaries: list[dict]) -> pd.DataFrame:
    cats = categories(summaries)
    bi = baseline_index(summaries)
    rows = []
    for s in summaries:
        t = s["totals"]
        row = {"variant": s["variant"]["name"], "baseline": False, "status": s["status"],
               "ledger_method": s["ledger"]["method"], **{k: t[k] for k in TOTALS},
               "balance_relative": s["balance"]["global"].get("judged_relative", s["balance"]["global"]["relative"])}
        for c in cats:
            v = s["by_category"].get(c, {})
            row[f"{c}.dissipated_J"] = v.get("dissipated_J", 0.0)
            row[f"{c}.share"] = v.get("dissipated_share") if v else (0.0 if t["dissipated_J"] > 0 else None)
        rows.append(row)
    base = rows[bi]
    base["baseline"] = True
    for row in rows:
        ok = row["status"] == "ok" and base["status"] == "ok"
        for k in TOTALS:
            row[f"delta.{k}"] = row[k] - base[k] if ok else None
        for c in cats:
            row[f"delta.{c}.dissipated_J"] = row[f"{c}.dissipated_J"] - base[f"{c}.dissipated_J"] if ok else None
            a, b = row[f"{c}.share"], base[f"{c}.share"]
            row[f"delta.{c}.share"] = a - b if ok and a is not None and b is not None else None
    return pd.DataFrame(rows)


def _signed(x: float | None, unit: str = "") -> str:
    if x is None:
        return "—"
    return ("+" if x > 0 else "") + num(x) + unit


def comparison_md(summaries: list[dict], df: pd.DataFrame) -> str:
    cats = categories(summaries)
    bi = baseline_index(summaries)
    model = summaries[0]["model"]["name"]
    base = df.iloc[bi]["variant"]
    out = [f"# Variant comparison: {model}", "",
           f"{len(summaries)} variants; baseline `{base}` (deltas are variant − baseline). "
           "Each variant's own report is in its directory.", ""]
    rows = []
    for (_, r), s in zip(df.iterrows(), summaries):
        name = f"[`{r['variant']}`]({r['variant']}/report.md)" + (" (baseline)" if r["baseline"] else "")
        status = "ok" if r["status"] == "ok" else f"{WARN} failed"
        rows.append([name, status, num(r["supplied_J"]), _signed(r["delta.supplied_J"]), num(r["dissipated_J"]),
                     _signed(r["delta.dissipated_J"]), num(r["stored_J"]), num(r["mean_input_power_W"]),
                     num(r["balance_relative"], 2), _defn(s)])
    out += ["## Totals", ""]
    out += _table(["variant", "status", "supplied [J]", "Δ supplied", "dissipated [J]", "Δ dissipated",
                   "Δ stored [J]", "mean input power [W]", "balance (rel.)", "definition"], rows, "llrrrrrrrl")
    out += ["", "## Dissipation by category", "",
            "Dissipated energy [J] and its share of the variant's total dissipation; below each, the change "
            "against the baseline (J, percentage points).", ""]
    rows = []
    for c in (c for c in cats if any(r[f"{c}.dissipated_J"] for _, r in df.iterrows())):
        row = [f"`{c}`"]
        for _, r in df.iterrows():
            share = r[f"{c}.share"]
            cell = f"{num(r[f'{c}.dissipated_J'])} ({fmt_pct(share) if share is not None else '—'})"
            if not r["baseline"]:
                d, ds = r[f"delta.{c}.dissipated_J"], r[f"delta.{c}.share"]
                cell += f"<br>Δ {_signed(d)}" + (f", {_signed(100 * ds)} pp" if ds is not None else "")
            row.append(cell)
        rows.append(row)
    out += _table(["category", *[f"`{v}`" for v in df["variant"]]], rows, "l" + "r" * len(df))
    out += ["", "Data: [`comparison.csv`](comparison.csv) (see docs/outputs.md).", ""]
    return "\n".join(out)


def _defn(s: dict) -> str:
    v = s["variant"]
    parts = [d["text"] for d in v["definition"]] + [f"--use {u}" for u in v["cli_use"]]
    return "; ".join(f"`{p}`" for p in parts) if parts else "the model as written"


def write_comparison(model_dir: str | Path, summaries: list[dict]) -> tuple[Path, Path]:
    model_dir = Path(model_dir)
    df = comparison_frame(summaries)
    csv, md = model_dir / "comparison.csv", model_dir / "comparison.md"
    write_csv(df, csv)
    write_text(comparison_md(summaries, df), md)
    return csv, md
