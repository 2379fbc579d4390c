"""The study report of a batch, from the job records only (`job.json` of every job).

Contract: writes `<out>/<model>/study.csv` (one row per job: variant, sweep parameters, status,
error, supplied/stored/dissipated energy, mean input power, relative balance residual, dissipated
energy and share per category, mean loss power; `basis` says whether these are over the whole run or, with a
declared cycle, per cycle over the job's last whole cycles — bgdsl.runner.worker), `study.md`
(the same as a table, failures listed with their error) and, when the batch swept parameters,
`sweep.png`: the mean loss power and the category shares against the first swept parameter, one
line per variant (and per value of further parameters).
All files are written atomically.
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
        row = {"variant": job.variant, "point": job.point, **{f"param:{k}": v for k, v in job.params},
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
        png = _sweep_plot(df, params, root / "sweep.png")
        if png:
            lines += ["", f"![sweep]({png.name})"]
    with atomic_path(root / "study.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return root


def _fmt(v) -> str:
    if isinstance(v, float):
        return "" if v != v else f"{v:.4g}"
    return "" if v is None else str(v)


def _sweep_plot(df: pd.DataFrame, params: list[str], path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[df.status == "ok"]
    x = params[0]
    shares = [c for c in df.columns if c.startswith("share:")]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    group_keys = ["variant", *params[1:]]
    for key, g in ok.groupby(group_keys):
        key = key if isinstance(key, tuple) else (key,)
        label = ", ".join(str(k) for k in key)
        g = g.sort_values(x)
        ax1.plot(g[x], g["mean_loss_power_W"], marker="o", label=label)
        for c in shares:
            ax2.plot(g[x], 100 * g[c], marker=".", label=f"{c[6:]} ({label})")
    ax1.set_xlabel(f"{x[6:]} (SI)")
    cyclic = ok["basis"].astype(str).str.startswith("per cycle").all()
    ax1.set_ylabel("mean loss power [W]")  # comparable across points of different duration or period
    ax1.set_title("total losses" + (" (over whole cycles)" if cyclic else ""))
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.set_xlabel(f"{x[6:]} (SI)")
    ax2.set_ylabel("share of losses [%]")
    ax2.set_title("loss share by category")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path
