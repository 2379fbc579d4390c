"""One variant, from compiled model to a published directory: the one sequence `run` and batch
jobs share.

Contract: `run_and_report(cm, directory, run_id, …)` claims the variant directory
(bgdsl.runner.outdir: lock, the earlier run's files removed), simulates (bgdsl.runner.simulate),
to cyclic steady state when the model asks for it (bgdsl.runner.periodic),
builds the ledger, writes the reports (bgdsl.report) and, last, the manifest (status "ok" or
"failed"; a failed run's time series is listed as partial) and returns (run, ledger, summary).
When a stop signal ends the variant (`VariantInterrupted`, or `RunStopped` while the results are
written) what was written of it is removed, the directory gets summary.json, report.md and a
manifest with status "interrupted", and `VariantInterrupted` is raised. `OutputLocked` is raised,
with nothing changed, when another run holds the directory. `on_previous(claim)` is told when an
earlier, incomplete result is replaced.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from bgdsl.runner.interrupt import RunStopped
from bgdsl.runner.outdir import Claim, claim
from bgdsl.runner.simulate import VariantInterrupted, solver_settings


def run_and_report(cm, directory: str | Path, run_id: str, *, fmt: str = "csv",
                   uses: Sequence[tuple[str, str]] = (), timeout: float | None = None,
                   on_previous: Callable[[Claim], None] | None = None):
    """(VariantRun, Ledger, summary dict) of one published variant (see the module contract)."""
    from bgdsl.report import write_variant_reports
    from bgdsl.runner.periodic import run_cycles

    with claim(directory, run_id) as owned:
        if owned.previous and on_previous is not None:
            on_previous(owned)
        run = None
        try:
            run, ledger = run_cycles(cm, owned.directory, fmt=fmt, timeout=timeout)  # to steady state if asked
            doc = write_variant_reports(cm, run, ledger, owned.directory, uses)
        except (VariantInterrupted, RunStopped) as exc:
            if isinstance(exc, RunStopped):  # after the integration: while the results were written
                t = float(run.ode.t[-1]) if run is not None else float(cm.graph.settings.get("t_start", 0.0))
                exc = VariantInterrupted(exc.stop, t, run.ode.stats.wall_time_s if run is not None else 0.0)
            mark_stopped(cm, owned, exc, uses)
            raise exc from None
        files = {**doc["files"], "columns": "columns.csv"}
        owned.finish(files, "ok" if run.ok else "failed", [] if run.ok else [files.get("timeseries", "")])
    return run, ledger, doc


def mark_stopped(cm, owned: Claim, exc: VariantInterrupted, uses: Sequence[tuple[str, str]] = ()) -> dict:
    """summary.json, report.md and the manifest of a variant stopped by a signal (status interrupted)."""
    from bgdsl.report import write_stopped_reports
    from bgdsl.report.data import stopped_summary

    owned.discard_results()
    settings = solver_settings(dict(cm.graph.settings))
    from bgdsl.native.model import backend

    doc = stopped_summary(cm, settings, "interrupted", f"stopped by {exc.stop.name}", exc.t_reached,
                          exc.wall_time_s, uses, backend(cm, settings.method))
    write_stopped_reports(doc, owned.directory)
    owned.finish(doc["files"], "interrupted")
    return doc
