"""Energy reports of a run, made from stored results only (the ledger and the time series).

Contract: `write_variant_reports(compiled, run, ledger, directory)` writes, atomically, into the
variant's directory:
  energy.csv        one row per element (columns `ENERGY_COLUMNS`)
  summary.json      totals, balance, ledger method, solver statistics, provenance (`SUMMARY_KEYS`)
  report.md         the readable report, linking the figures and the drawing
  energy_share.png  relative dissipation per category (the seed paper's fig. 11)
  power.png         power per category over time
  sankey.png        energy flow from sources through categories to losses and storage
  cycles.csv        with a declared cycle: every whole cycle's energies (summary.json `cycles`)
  bearings.csv      every rolling bearing: loads, rating life, static safety, loss parts (when any)
  graph.svg         the bond graph (graph.dot too; only graph.dot when no Graphviz renderer exists)
and returns the summary dict. `write_comparison(model_dir, summaries)` writes comparison.csv and
comparison.md across variants. Nothing here re-simulates. docs/outputs.md documents every file.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from bgdsl.atomic import write_csv, write_text
from bgdsl.constants import DRAW_MAX_ELEMENTS
from bgdsl.report.compare import comparison_frame, write_comparison
from bgdsl.report.data import ENERGY_COLUMNS, SUMMARY_KEYS, energy_frame, json_safe, summary

FIGURES = {"energy_share": "energy_share.png", "power": "power.png", "sankey": "sankey.png"}


def write_variant_reports(compiled, run, ledger, directory: str | Path, uses: Sequence[tuple[str, str]] = (),
                          draw_graph: bool = True) -> dict:
    from bgdsl.report import figures as fig
    from bgdsl.report.markdown import report_md

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files: dict[str, str] = {"energy": "energy.csv", "summary": "summary.json", "report": "report.md"}
    if getattr(run, "timeseries", None) is not None:
        files["timeseries"] = Path(run.timeseries).name
    write_csv(energy_frame(ledger), directory / files["energy"])
    doc = summary(run, ledger, uses)
    extra = _analysis(compiled, run, ledger, doc, directory, files)
    label = f"{compiled.graph.model} / {compiled.graph.variant}"
    cats, totals = doc["by_category"], doc["totals"]
    failure = doc["failure"]
    note = None if failure is None else (f"run failed at t = {failure['t_reached']:.6g} s ({failure['reason']}): "
                                         "partial results")
    fig.energy_share_png(directory / FIGURES["energy_share"], cats, totals, label, note)
    fig.power_png(directory / FIGURES["power"], ledger, run.table, cats, label, note)
    fig.sankey_png(directory / FIGURES["sankey"], ledger, cats, label, note)
    files.update(FIGURES)
    drawing_note = None
    if draw_graph:
        from bgdsl.report.draw import draw

        # a large graph is written as DOT source only (rendering it takes longer than the run):
        # `bgdsl draw MODEL.bg -o graph.svg` renders it on request
        target = "graph.svg" if len(compiled.graph.elements) <= DRAW_MAX_ELEMENTS else "graph.dot"
        result = draw(compiled.graph, compiled.causal.recv, directory / target, keep_dot=True, title=label)
        if result.image is not None:
            files["graph"] = result.image.name
        if result.dot is not None:
            files["graph_dot"] = result.dot.name
        if result.image is None:
            drawing_note = result.message if target == "graph.svg" else (
                f"graph.svg not drawn for {len(compiled.graph.elements)} elements (over {DRAW_MAX_ELEMENTS}): "
                "`bgdsl draw MODEL.bg -o graph.svg` draws it")
    doc["files"] = files
    if drawing_note:
        doc["drawing"] = drawing_note
    text = json.dumps(json_safe(doc), indent=2, ensure_ascii=False, allow_nan=False)
    write_text(text + "\n", directory / files["summary"])
    write_text(report_md(doc, ledger, files, extra), directory / files["report"])
    return doc


def _analysis(compiled, run, ledger, doc: dict, directory: Path, files: dict[str, str]) -> list[str]:
    """Throughput and bearing diagnostics: bearings.csv, summary.json's `bearings`, and the
    report.md sections (bgdsl.report.sections)."""
    from bgdsl.report.bearings import bearing_frame, bearing_rows, bearings_summary, limits_of
    from bgdsl.report.sections import bearings_md, throughput_md

    lines = _cycles(run, ledger, doc, directory, files)
    limits = limits_of(compiled.graph.settings)
    rows = bearing_rows(run.table, doc["fidelity"], ledger, limits)
    if rows:
        files["bearings"] = "bearings.csv"
        write_csv(bearing_frame(rows), directory / files["bearings"])
    doc["bearings"] = bearings_summary(rows, limits)
    return lines + throughput_md(doc["throughput"], ledger.duration) + bearings_md(rows, limits, files.get("bearings"))


def _cycles(run, ledger, doc: dict, directory: Path, files: dict[str, str]) -> list[str]:
    """With a declared cycle: cycles.csv, summary.json's `cycles` and the report's "Per cycle"."""
    from bgdsl.energy.cycles import analyse, column_of, cycle_spec
    from bgdsl.energy.window import StoredRun
    from bgdsl.report.cycles import cycles_frame, cycles_md, cycles_section

    spec = cycle_spec(run.compiled.graph.settings)
    if spec is None:
        return []
    stored = StoredRun(directory, run.table, energy_frame(ledger), doc)
    c = analyse(stored, spec)
    files["cycles"] = "cycles.csv"
    write_csv(cycles_frame(c), directory / files["cycles"])
    units = {col.name: col.unit for col in run.columns}
    doc["cycles"] = cycles_section(c, units.get(column_of(stored, spec.of), "") if spec.of else "")
    return cycles_md(doc["cycles"], files["cycles"])


def write_stopped_reports(doc: dict, directory: str | Path) -> dict:
    """summary.json and report.md of a variant stopped before its results were written
    (`bgdsl.report.data.stopped_summary`); returns `doc`."""
    from bgdsl.report.markdown import stopped_md

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    text = json.dumps(json_safe(doc), indent=2, ensure_ascii=False, allow_nan=False)
    write_text(text + "\n", directory / "summary.json")
    write_text(stopped_md(doc), directory / "report.md")
    return doc


__all__ = ["ENERGY_COLUMNS", "SUMMARY_KEYS", "comparison_frame", "energy_frame", "summary", "write_comparison",
           "write_stopped_reports", "write_variant_reports"]
