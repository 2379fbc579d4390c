"""The study report of a batch, from the job records only (`job.json` of every job).

Contract: writes `<out>/<model>/study.csv` (one row per job: variant, sweep parameters, status,
error, supplied/stored/dissipated energy, mean input power, relative balance residual, dissipated
energy and share per category, mean loss power; `basis` says whether these are over the whole run or, with a
declared cycle, per cycle over the job's last whole cycles — bgdsl.runner.worker), `study.md`
(the same as a table, failures listed with their error) and, when the batch swept parameters,
`sweep.png`: the mean loss power and the category shares against the first swept parameter — in
the unit the sweep was typed in (`n_op [rpm]`), or as categories for text values — one colour per
variant (a line style per value of further parameters), the legends beside the axes where they
hide no data. All files are written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from bgdsl.atomic import atomic_path
from bgdsl.runner.jobs import Job


def study_table(jobs: Sequence[Job], records: Sequence[dict]) -> pd.DataFrame:
    rows = []
    for job, rec in zip(jobs, records):
        row = {"variant": job.variant, "point": job.point,
               **{f"param:{k}": v.strip('"') if isinstance(v, str) else v for k, v in job.params},
               "status": rec.get("status", "failed"), "error": (rec.get("error") or "").splitlines()[0][:200]
               if rec.get("error") else "", "skipped": bool(rec.get("skipped")),
               "wall_s": rec.get("wall_s"), "supplied_J": rec.get("supplied_J"), "stored_J": rec.get("stored_J"),
               "dissipated_J": rec.get("dissipated_J"), "mean_input_power_W": rec.get("mean_input_power_W"),
               "relative_residual": rec.get("relative_residual"), "basis": rec.get("basis", "run"),
               "mean_loss_power_W": _per_time(rec.get("dissipated_J"), rec.get("duration_s"))}
        cats = rec.get("dissipated_by_category_J") or {}
        total = sum(cats.values()) or None
        for cat, value in sorted(cats.items()):
            row[f"dissipated_J:{cat}"] = value
            row[f"share:{cat}"] = value / total if total else None
        rows.append(row)
    return pd.DataFrame(rows)


def _per_time(energy: float | None, duration: float | None) -> float | None:
    return energy / duration if energy is not None and duration else None


def write_study_report(jobs: Sequence[Job], records: Sequence[dict]) -> Path:
    root = Path(jobs[0].out_root) / (jobs[0].model_name or Path(jobs[0].model).stem)
    root.mkdir(parents=True, exist_ok=True)
    df = study_table(jobs, records)
    with atomic_path(root / "study.csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.9g")
    lines = [f"# Study of `{jobs[0].model_name}`", "",
             f"{len(jobs)} jobs: {int((df.status == 'ok').sum())} ok, {int((df.status != 'ok').sum())} failed, "
             f"{int(df.skipped.sum())} reused from an earlier run.", ""]
    cols = [c for c in df.columns if c not in ("error", "skipped", "point")]
    lines.append("| " + " | ".join(cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    failed = df[df.status != "ok"]
    if len(failed):
        lines += ["", "## Failed jobs", ""]
        lines += [f"- `{r.variant}` {r.point}: {r.error}" for r in failed.itertuples()]
    params = [c for c in df.columns if c.startswith("param:")]
    if params and (df.status == "ok").any():
        png = _sweep_plot(df, params, root / "sweep.png", dict(jobs[0].units))
        if png:
            lines += ["", f"![sweep]({png.name})"]
    with atomic_path(root / "study.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return root


def _fmt(v) -> str:
    if isinstance(v, float):
        return "" if v != v else f"{v:.4g}"
    return "" if v is None else str(v)


def display_values(values: pd.Series, unit: str | None) -> tuple[pd.Series, str]:
    """SI values in the unit the sweep was typed in, and the axis label's unit ("SI" without one)."""
    if unit:
        from bgdsl.units import UnitError, parse_unit

        try:
            factor, _dim, offset = parse_unit(unit)
            return (pd.to_numeric(values) - offset) / factor, unit
        except (UnitError, ValueError, TypeError):
            pass
    return values, "SI"


def _index(df: pd.DataFrame, params: list[str], values: tuple) -> int:
    """The position of `values` among the combinations of the further parameters (a stable style)."""
    combos = list(dict.fromkeys(zip(*(df[p] for p in params))))
    return combos.index(tuple(values)) if tuple(values) in combos else 0


#: One colour per variant (matplotlib's tab10), a line style per value of further parameters.
VARIANT_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                  "#bcbd22", "#17becf")
LINESTYLES = ("-", "--", ":", "-.")


def _sweep_plot(df: pd.DataFrame, params: list[str], path: Path, units: dict[str, str] | None = None) -> Path | None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ok = df[df.status == "ok"].copy()
    x = params[0]
    name = x[len("param:"):]
    text = not pd.api.types.is_numeric_dtype(ok[x])
    if text:  # text values (bearing designations): categories in the order of the sweep
        order = list(dict.fromkeys(df[x]))
        ok["_x"] = [order.index(v) for v in ok[x]]
        xlabel = name
    else:
        ok["_x"], unit = display_values(ok[x], (units or {}).get(name))
        xlabel = f"{name} [{unit}]"
    shares = [c for c in df.columns if c.startswith("share:")]
    variants = list(dict.fromkeys(df["variant"]))
    fig = Figure(figsize=(12, 4.8))
    FigureCanvasAgg(fig)
    ax1 = fig.add_axes((0.06, 0.13, 0.27, 0.75))
    ax2 = fig.add_axes((0.5, 0.13, 0.27, 0.75))
    markers = ("o", "s", "^", "D", "v", "P", "X", "*")
    for key, g in ok.groupby(["variant", *params[1:]], sort=False):
        key = key if isinstance(key, tuple) else (key,)
        color = VARIANT_COLORS[variants.index(key[0]) % len(VARIANT_COLORS)]
        rest = ", ".join(f"{p[6:]}={k}" for p, k in zip(params[1:], key[1:]))
        style = LINESTYLES[_index(ok, params[1:], key[1:]) % len(LINESTYLES)] if key[1:] else "-"
        if text:
            style = "none"  # categories: a line between designations would suggest values in between
        label = str(key[0]) + (f" ({rest})" if rest else "")
        g = g.sort_values("_x")
        ax1.plot(g["_x"], g["mean_loss_power_W"], marker="o", color=color, linestyle=style, label=label)
        for i, c in enumerate(shares):
            ax2.plot(g["_x"], 100 * g[c], marker=markers[i % len(markers)], color=color, linestyle=style,
                     linewidth=1.0, markersize=4)
    for ax in (ax1, ax2):
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        if text:
            ax.set_xticks(range(len(order)), [str(v) for v in order], rotation=20, fontsize=8)
    cyclic = ok["basis"].astype(str).str.startswith("per cycle").all()
    ax1.set_ylabel("mean loss power [W]")  # comparable across points of different duration or period
    ax1.set_title("total losses" + (" (over whole cycles)" if cyclic else ""))
    ax2.set_ylabel("share of losses [%]")
    ax2.set_title("loss share by category (marker: category)")
    ax1.legend(fontsize=8, title="variant", loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="#444444", marker=markers[i % len(markers)], linestyle="none", label=c[6:])
               for i, c in enumerate(shares)]
    if handles:
        ax2.legend(handles=handles, fontsize=8, title="category", loc="upper left", bbox_to_anchor=(1.01, 1.0),
                   frameon=False)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path
