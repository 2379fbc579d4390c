"""Comparing the variants of one model: comparison.csv and comparison.md, from their summaries.

Contract: `comparison_frame(summaries)` is one row per variant (in run order) with its totals, the
dissipated energy and share of every category, and the deltas against two references: the
baseline (`delta.*`) — the variant named `baseline` if it ran, else the first one — and the
variant's parent (`parent`, `delta_parent.*`), the variant it `extends`, when that ran too.
Failed runs keep their row (status "failed") but get no deltas; a missing number is empty in the
CSV and "—" in the Markdown, never `nan`. `write_comparison(model_dir, summaries)` writes both
files and comparison.png (dissipation by category across variants) atomically and returns the
paths of the CSV and the Markdown. Columns are documented in docs/outputs.md.
"""

from __future__ import annotations

import math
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
    rows[bi]["baseline"] = True
    names = [r["variant"] for r in rows]
    for row, s in zip(rows, summaries):
        parent = (s["variant"].get("extends") or [None])[0]
        row["parent"] = parent or ""
        _deltas(row, rows[bi], cats, "delta")
        _deltas(row, rows[names.index(parent)] if parent in names else None, cats, "delta_parent")
    return pd.DataFrame(rows)


def _deltas(row: dict, ref: dict | None, cats: list[str], prefix: str) -> None:
    """`prefix.*` columns of `row`: its totals and categories minus those of `ref` (None when
    either run failed or there is no reference)."""
    if ref is None or row["status"] != "ok" or ref["status"] != "ok":
        for k in TOTALS:
            row[f"{prefix}.{k}"] = None
        for c in cats:
            row[f"{prefix}.{c}.dissipated_J"] = row[f"{prefix}.{c}.share"] = None
        return
    for k in TOTALS:
        row[f"{prefix}.{k}"] = row[k] - ref[k]
    for c in cats:
        row[f"{prefix}.{c}.dissipated_J"] = row[f"{c}.dissipated_J"] - ref[f"{c}.dissipated_J"]
        a, b = row[f"{c}.share"], ref[f"{c}.share"]
        row[f"{prefix}.{c}.share"] = a - b if a is not None and b is not None else None


def _value(x) -> float | None:
    """A cell of the frame as a number, or None for a missing one (pandas keeps None as NaN)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return None
    return float(x)


#: Significant digits of the comparison: energies to 4, their differences to 3 (the ledger's own
#: accuracy is about 1e-6 relative, and a designer reads a change to 0.1 %).
DIGITS, DELTA_DIGITS = 4, 3


def _signed(x, unit: str = "") -> str:
    x = _value(x)
    if x is None:
        return "—"
    if x == 0:
        return "±0" + unit
    return ("+" if x > 0 else "") + num(x, DELTA_DIGITS) + unit


def _pp(x) -> str:
    """A change of share in percentage points, to 0.1 pp (a finer change is not a design result)."""
    x = _value(x)
    if x is None:
        return "—"
    pp = 100 * x
    return "±0.0 pp" if abs(pp) < 0.05 else f"{pp:+.1f} pp"


def _share(x) -> str:
    x = _value(x)
    return "—" if x is None else fmt_pct(x)


def comparison_md(summaries: list[dict], df: pd.DataFrame, chart: str | None = None) -> str:
    cats = categories(summaries)
    bi = baseline_index(summaries)
    model = summaries[0]["model"]["name"]
    base = df.iloc[bi]["variant"]
    out = [f"# Variant comparison: {model}", "",
           f"{len(summaries)} variants; baseline `{base}`. Δ base is variant − baseline, Δ parent is variant − "
           "the variant it extends (— when that did not run). Each variant's own report is in its directory.", ""]
    rows = []
    for (_, r), s in zip(df.iterrows(), summaries):
        name = f"[`{r['variant']}`]({r['variant']}/report.md)" + (" (baseline)" if r["baseline"] else "")
        status = "ok" if r["status"] == "ok" else f"{WARN} failed"
        rows.append([name, status, num(_value(r["supplied_J"]), DIGITS), _signed(r["delta_parent.supplied_J"]),
                     _signed(r["delta.supplied_J"]), num(_value(r["dissipated_J"]), DIGITS),
                     _signed(r["delta_parent.dissipated_J"]), _signed(r["delta.dissipated_J"]),
                     num(_value(r["stored_J"]), DIGITS), num(_value(r["mean_input_power_W"]), DIGITS),
                     num(_value(r["balance_relative"]), 2), _defn(s)])
    out += ["## Totals", ""]
    out += _table(["variant", "status", "supplied [J]", "Δ parent", "Δ base", "dissipated [J]", "Δ parent",
                   "Δ base", "Δ stored [J]", "mean input power [W]", "balance (rel.)", "definition"], rows,
                  "llrrrrrrrrrl")
    out += ["", "## Dissipation by category", "",
            "Dissipated energy [J] and its share of the variant's total dissipation; below it, the change "
            "against the parent and against the baseline (J, percentage points of share).", ""]
    if chart:
        out += [f"![dissipated energy by category across variants]({chart})", ""]
    rows = []
    for c in (c for c in cats if any(_value(r[f"{c}.dissipated_J"]) for _, r in df.iterrows())):
        row = [f"`{c}`"]
        for _, r in df.iterrows():
            cell = f"{num(_value(r[f'{c}.dissipated_J']), DIGITS)} ({_share(r[f'{c}.share'])})"
            for prefix, what in (("delta_parent", "parent"), ("delta", "base")):
                if r["baseline"] or (prefix == "delta_parent" and not r["parent"]):
                    continue
                if prefix == "delta" and r["parent"] == base:
                    continue  # the parent is the baseline: one line says it
                cell += (f"<br>Δ {what} {_signed(r[f'{prefix}.{c}.dissipated_J'])}, "
                         f"{_pp(r[f'{prefix}.{c}.share'])}")
            row.append(cell)
        rows.append(row)
    out += _table(["category", *[f"`{v}`" for v in df["variant"]]], rows, "l" + "r" * len(df))
    out += ["", "Data: [`comparison.csv`](comparison.csv) (see docs/outputs.md).", ""]
    return "\n".join(out)


def _defn(s: dict) -> str:
    """The variant's own lines (what it changes over its parent), after "extends …"."""
    v = s["variant"]
    own = [d["text"] for d in v["definition"] if d.get("variant", v["name"]) == v["name"]]
    parts = [f"`{p}`" for p in own] + [f"`--use {u}`" for u in v["cli_use"]]
    parts += [f"`--set {x}`" for x in v.get("cli_set", [])]
    head = f"extends `{v['extends'][0]}`" if v.get("extends") else ""
    if not parts and not head:
        return "the model as written"
    return "; ".join(filter(None, [head, *parts]))


def write_comparison(model_dir: str | Path, summaries: list[dict]) -> tuple[Path, Path]:
    from bgdsl.report.figures import comparison_png

    model_dir = Path(model_dir)
    df = comparison_frame(summaries)
    csv, md, png = model_dir / "comparison.csv", model_dir / "comparison.md", model_dir / "comparison.png"
    write_csv(df, csv)
    comparison_png(png, summaries, categories(summaries))
    write_text(comparison_md(summaries, df, png.name), md)
    return csv, md
