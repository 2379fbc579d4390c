"""The tables behind the reports: energy.csv rows and the summary.json document.

Contract: pure functions of stored results (a `Ledger`, the run's settings and solver statistics,
the compiled model's metadata) — nothing here simulates. `energy_frame(ledger)` has exactly the
columns `ENERGY_COLUMNS`; `summary(...)` returns a JSON-ready dict whose keys are documented in
docs/outputs.md (`SUMMARY_KEYS` are its top-level keys).
"""

from __future__ import annotations

import hashlib
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

import bgdsl
from bgdsl.constants import (
    BALANCE_TOL_COSIM,
    BALANCE_TOL_EXACT,
    BALANCE_TOL_EXACT_PER_RTOL,
    BALANCE_TOL_POSTPROCESS,
    COMPONENT_SELF_TOL,
)
from bgdsl.energy.ledger import THROUGHPUT_ROLES, Balance, Ledger
from bgdsl.energy.throughput import component_flows, gross_input_J, source_flows

#: energy.csv, one row per element that carries power (junctions carry none):
ENERGY_COLUMNS = (
    "element",        # qualified element name (`gear.d`); a component port is `gear.a`
    "component",      # innermost owning component instance ("" at model level)
    "category",       # the instance's category; model-level elements: sources/storage/losses/transmission
    "kind",           # Se, Sf, MSe, MSf, R, MR, C, I, TF, GY, MTF, MGY, port
    "role",           # supply, dissipate, store, lossless, transfer
    "supplied_J",     # sources: energy delivered to the system, −∫P dt
    "stored_J",       # storage: change of stored energy over the run
    "dissipated_J",   # resistors: ∫P dt
    "transferred_J",  # component ports: energy carried into the component through the port
    "activity_J",     # ∫|P| dt (two-ports: both ports summed)
    "mean_power_W",   # the element's main energy (per its role) divided by the duration
)

SUMMARY_KEYS = ("bgdsl_version", "model", "variant", "fidelity", "status", "failure", "t_start", "t_end", "ledger",
                "solver", "totals", "by_category", "balance", "throughput", "bearings", "cycles", "files", "cosim",
                "loop_breakers", "postprocessed_losses")


def energy_frame(ledger: Ledger) -> pd.DataFrame:
    rows = [{c: getattr(e, c) for c in ENERGY_COLUMNS} for e in ledger.elements]
    return pd.DataFrame(rows, columns=list(ENERGY_COLUMNS))


def ledger_kind(run, ledger: Ledger) -> str:
    """The ledger kind a run's balance is judged by: `cosim` when components ran in their own
    solvers (the coupling's energy error is part of the residual), else the ledger method."""
    return "cosim" if getattr(run, "cosim", None) is not None or ledger.cosim else ledger.method


def balance_tolerance(kind: str, settings, rtol: float | None = None) -> float:
    """The model's `simulate { balance_tol = … }`, else the default of the ledger kind (`exact`,
    `postprocess`, `cosim`) the variant actually ran: a single-ODE variant of a model with a
    `cosim` section is judged as exact or postprocessed, not at the co-simulation's tolerance.
    The exact ledger's default follows the integrator's `rtol`: max(1e-6, 50·rtol)."""
    tol = settings.get("balance_tol") if settings else None
    if tol is not None:
        return float(tol)
    if kind == "cosim":
        # the coupling itself creates or loses energy, O(H^(k+1)) per step
        return BALANCE_TOL_COSIM
    if kind == "exact":
        return max(BALANCE_TOL_EXACT, BALANCE_TOL_EXACT_PER_RTOL * float(rtol or 0.0))
    return BALANCE_TOL_POSTPROCESS


def judged_relative(b: Balance, gross_supplied: float, throughput: float) -> float:
    """The relative residual a balance is judged by: |residual| over the energy that went through
    the system net — max(gross supplied, |Δstored| + |dissipated|) —, and over ½·throughput only
    when those are themselves at round-off level against it (a lossless free oscillator)."""
    scale = max(gross_supplied, abs(b.stored_J) + abs(b.dissipated_J))
    if scale <= BALANCE_TOL_EXACT * 0.5 * throughput:
        scale = 0.5 * throughput
    return abs(b.residual_J) / max(scale, 1e-300)


def large_against_own(b: Balance, throughput: float) -> bool:
    """A component's residual is large against its own energy when it exceeds COMPONENT_SELF_TOL
    of its net energy max(|supplied|, |Δstored| + |dissipated|) — its loss figure is then wrong by
    that much — and is above what solver error can reach there (the exact ledger's tolerance × the
    energy it handled, its throughput)."""
    own = max(abs(b.supplied_J), abs(b.stored_J) + abs(b.dissipated_J))
    residual = abs(b.residual_J)
    return residual > COMPONENT_SELF_TOL * own and residual > BALANCE_TOL_EXACT * throughput


def _balance_dict(b: Balance, tol: float, abs_tol: float = 0.0, gross: float | None = None,
                  judged: float | None = None, flagged: bool | None = None) -> dict:
    """`judged` (global): the relative residual that decides `ok`; else `relative` or the
    absolute `abs_tol` decide, and `flagged` (components: `large_against_own`) fails a residual
    large against the component's own energy whatever the machine's scale."""
    if judged is not None:
        ok = judged <= tol
    else:
        ok = (b.relative <= tol or abs(b.residual_J) <= abs_tol) and not flagged
    out = {"supplied_J": b.supplied_J, "stored_J": b.stored_J, "dissipated_J": b.dissipated_J,
           "residual_J": b.residual_J, "relative": b.relative,
           "relative_to_supplied": abs(b.residual_J) / gross if gross else None, "tolerance": tol, "ok": bool(ok)}
    if flagged is not None:
        out["large_against_own"] = bool(flagged)
    return out


def global_scale(b: Balance) -> float:
    return max(abs(b.supplied_J), abs(b.stored_J) + abs(b.dissipated_J))


def balance_section(ledger: Ledger, tol: float) -> dict:
    """summary.json's `balance`: global (with the residual relative to the gross supplied energy
    and the judged figure) and per component (its residual against its own throughput too)."""
    b = ledger.balance
    gross = gross_input_J(ledger)
    throughput = sum(e.activity_J for e in ledger.elements if e.role in THROUGHPUT_ROLES)
    judged = judged_relative(b, gross, throughput)
    glob = {**_balance_dict(b, tol, gross=gross, judged=judged), "judged_relative": judged}
    scale = global_scale(b)
    entered = {f.name: f.in_J for f in component_flows(ledger, min_ends=1)}
    comps = {c.name: _balance_dict(c.balance, tol, tol * scale, entered.get(c.name),
                                   flagged=large_against_own(c.balance, c.throughput_J)) for c in ledger.components}
    return {"global": glob, "components": comps}


def throughput_section(ledger: Ledger) -> dict:
    """summary.json's `throughput`: gross input, sources delivered/absorbed, two-port components."""
    duration = ledger.duration
    gross = gross_input_J(ledger)
    return {"gross_supplied_J": gross, "gross_input_power_W": gross / duration if duration > 0 else 0.0,
            "sources": {s.element: {"delivered_J": s.delivered_J, "absorbed_J": s.absorbed_J, "net_J": s.net_J}
                        for s in source_flows(ledger)},
            "components": {f.name: {"type": f.type_name, "fidelity": f.fidelity, "in_J": f.in_J, "out_J": f.out_J,
                                    "lost_J": f.lost_J, "stored_J": f.stored_J, "efficiency": f.efficiency}
                           for f in component_flows(ledger)}}


def by_category(ledger: Ledger) -> dict[str, dict[str, float | None]]:
    """Per category: supplied, Δstored, dissipated, share of the total dissipation, activity —
    ordered by dissipated energy, largest first. Port rows (energy passing through a component
    boundary) count in no total: what they carry is accounted for inside."""
    acc: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for e in ledger.elements:
        a = acc[e.category]
        if e.role == "transfer":
            continue
        a["supplied_J"] += e.supplied_J
        a["stored_J"] += e.stored_J
        a["dissipated_J"] += e.dissipated_J
        a["activity_J"] += e.activity_J
    total = ledger.balance.dissipated_J
    out = {}
    for cat in sorted(acc, key=lambda c: (-acc[c]["dissipated_J"], c)):
        a = acc[cat]
        out[cat] = {"supplied_J": a["supplied_J"], "stored_J": a["stored_J"], "dissipated_J": a["dissipated_J"],
                    "dissipated_share": a["dissipated_J"] / total if total > 0 else None,
                    "activity_J": a["activity_J"]}
    return out


def file_hashes(program) -> tuple[str, list[dict[str, str]]]:
    """sha256 of the model file's text and of every imported file's; and one hash over them all
    (sha256 of the per-file hashes, one a line, root first, imports in path order)."""
    root = program.root
    others = sorted((m for m in program.modules.values() if m is not root), key=lambda m: m.source.path)
    files = [{"path": m.source.path, "sha256": hashlib.sha256(m.source.text.encode("utf-8")).hexdigest()}
             for m in (root, *others)]
    combined = hashlib.sha256("\n".join(f["sha256"] for f in files).encode()).hexdigest()
    return combined, files


def variant_definition(program, name: str, uses: Sequence[tuple[str, str]] = ()) -> dict:
    """The variant's name, doc, extends chain (nearest ancestor first) and its `use`/`set` lines as
    written, ancestors' first (the order they apply in); `cli_use` lists `--use` overrides and
    `cli_set` the `--set` ones (`NAME = VALUE`, applied after all of them)."""
    from bgdsl.compiler.overrides import set_text

    out: dict = {"name": name, "doc": None, "extends": [], "definition": [],
                 "cli_use": [f"{p}={f}" for p, f in uses],
                 "cli_set": [set_text(i) for v in getattr(program, "cli_variants", ()) for i in v.items]}
    if name in program.variants:
        chain = program.variant_chain(name)
        out["doc"] = chain[-1].doc
        out["extends"] = [v.name for v in reversed(chain[:-1])]
        out["definition"] = [{"variant": v.name, "text": " ".join(item.span.text.split())}
                             for v in chain for item in v.items]
    return out


def instance_dict(inst) -> dict:
    """summary.json's entry of one instance: type, category, fidelity, owner, its evaluated
    parameters and the built-in its fidelity expanded (`ref`, `args`; null for a fragment) — what
    the analysis of stored results (bearing diagnostics) reads."""
    builtin = None if inst.builtin is None else {"ref": inst.builtin[0], "args": dict(inst.builtin[1])}
    return {"type": inst.type_name, "category": inst.category, "fidelity": inst.fidelity, "owner": inst.owner,
            "params": dict(inst.params), "builtin": builtin}


def _finite(x):
    """JSON has no inf/nan: None stands for them."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def json_safe(obj):
    """A copy of `obj` with inf/nan (which JSON lacks) replaced by None."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return _finite(obj)


def solver_dict(settings, ode) -> dict:
    s, f = ode.stats, ode.failure
    method = settings.method if isinstance(settings.method, str) else settings.method.__name__
    atol = settings.atol if isinstance(settings.atol, int | float) else list(settings.atol)
    return {"method": method, "rtol": settings.rtol, "atol": atol, "output_step": settings.output_step,
            "max_step": _finite(float(settings.max_step)), "first_step": settings.first_step,
            "nfev": s.nfev, "njev": s.njev, "nlu": s.nlu, "n_steps": s.n_steps, "wall_time_s": s.wall_time_s,
            "status": s.status, "message": s.message,
            "failure": None if f is None else {"t_reached": f.t_reached, "reason": f.reason, "message": f.message,
                                               "bad_states": list(f.bad_states)}}


def summary(run, ledger: Ledger, uses: Sequence[tuple[str, str]] = (), files: dict[str, str] | None = None) -> dict:
    """The summary.json document of one variant run (see docs/outputs.md)."""
    cm = run.compiled
    graph, program = cm.graph, cm.program
    tol = balance_tolerance(ledger_kind(run, ledger), graph.settings, run.settings.rtol)
    combined, hashes = file_hashes(program)
    b = ledger.balance
    activity = sum(e.activity_J for e in ledger.elements if e.role != "transfer")
    return {
        "bgdsl_version": bgdsl.__version__,
        "model": {"name": graph.model, "doc": program.root.doc, "path": program.root.source.path,
                  "sha256": combined, "files": hashes},
        "variant": variant_definition(program, graph.variant, uses),
        "fidelity": {name: instance_dict(inst) for name, inst in graph.instances.items()},
        "status": "ok" if run.ok else "failed",
        "failure": failure_dict(run.ode, partial=[Path(run.timeseries).name] if run.timeseries else []),
        "t_start": ledger.t_start,
        "t_end": ledger.t_end,
        "ledger": {"method": ledger.method, "kind": ledger_kind(run, ledger), "balance_tol": tol},
        "solver": {"t_start": run.settings.t_start, "t_end": run.settings.t_end, **solver_dict(run.settings, run.ode),
                   "backend": run.backend},
        "totals": {"supplied_J": b.supplied_J, "stored_J": b.stored_J, "dissipated_J": b.dissipated_J,
                   "activity_J": activity, "duration_s": ledger.duration,
                   "mean_input_power_W": ledger.mean_input_power_W},
        "by_category": by_category(ledger),
        "balance": balance_section(ledger, tol),
        "throughput": throughput_section(ledger),
        "bearings": None,  # filled by write_variant_reports (bgdsl.report.bearings)
        "cycles": None,  # with a declared cycle, filled by write_variant_reports (bgdsl.report.cycles)
        "files": dict(files or {}),
        "cosim": _cosim_dict(run, ledger),
        "loop_breakers": list(graph.loop_breakers),
        "postprocessed_losses": _postprocessed(ledger),
    }


def failure_dict(ode, partial: Sequence[str] = ()) -> dict | None:
    """Why a run stopped short (None when it reached t_end): the failure class, the readable
    message, the simulated time reached, the wall time, and the files that hold a partial result."""
    f = ode.failure
    if f is None:
        return None
    return {"reason": f.reason, "message": f.message, "t_reached": f.t_reached,
            "wall_time_s": ode.stats.wall_time_s, "partial_files": list(partial)}


def stopped_summary(cm, settings, reason: str, message: str, t_reached: float, wall_time_s: float,
                    uses: Sequence[tuple[str, str]] = (), backend: str = "") -> dict:
    """The summary.json of a variant whose run was stopped before any result was written (an
    interrupt): status "interrupted", what stopped it and when; the keys without data are null."""
    graph, program = cm.graph, cm.program
    combined, hashes = file_hashes(program)
    doc = dict.fromkeys(SUMMARY_KEYS)
    doc.update({
        "bgdsl_version": bgdsl.__version__,
        "model": {"name": graph.model, "doc": program.root.doc, "path": program.root.source.path,
                  "sha256": combined, "files": hashes},
        "variant": variant_definition(program, graph.variant, uses),
        "status": "interrupted",
        "failure": {"reason": reason, "message": message, "t_reached": t_reached, "wall_time_s": wall_time_s,
                    "partial_files": []},
        "t_start": settings.t_start, "t_end": t_reached,
        "solver": {"t_start": settings.t_start, "t_end": settings.t_end, "method": str(settings.method),
                   "backend": backend},
        "files": {"summary": "summary.json", "report": "report.md"},
        "loop_breakers": list(graph.loop_breakers),
    })
    return doc


def _postprocessed(ledger: Ledger) -> dict | None:
    """Losses computed after the run (`via postprocess`) and how small they were against what the
    run carried: valid only when they are orders of magnitude below it."""
    if not ledger.postprocessed:
        return None
    total = sum(ledger.postprocessed.values())
    scale = max(abs(ledger.balance.supplied_J), 1e-300)
    return {"elements_J": dict(ledger.postprocessed), "total_J": total, "share_of_supplied": total / scale}


def _sweeps(iterations) -> dict:
    """Mean and largest number of sweeps per macro step (1 without iteration)."""
    n = [int(i) for i in iterations]
    return {"mean": sum(n) / len(n) if n else 0.0, "max": max(n, default=0)}


def _cosim_dict(run, ledger: Ledger) -> dict | None:
    """Co-simulation: settings, master statistics, per-bond energies seen from each side and the
    coupling residual, each unit's own balance (None without co-simulation)."""
    crun = getattr(run, "cosim", None)
    if crun is None:
        return None
    stats = crun.master.stats
    units = {}
    for name, e in ledger.cosim.get("units", {}).items():
        supplied = e.get("supplied", 0.0)
        units[name] = {**e, "relative_residual": abs(e.get("residual", 0.0)) / max(abs(supplied), 1e-300)}
    return {"settings": {k: v for k, v in crun.settings.items()}, "scheme": crun.master.scheme,
            "extrapolation": crun.master.extrapolation, "macro_steps": stats.macro_steps,
            "rejected_steps": stats.rejected_steps, "unit_steps": dict(stats.unit_steps),
            "iterate": crun.master.iteration, "sweeps_per_step": _sweeps(crun.master.iterations),
            "unit_wall_s": dict(stats.unit_wall_s), "master_us_per_step": stats.master_us_per_step,
            "bonds": ledger.cosim.get("bonds", {}),
            # energy the exchange created on its way into the units (a joint bond's energy
            # leaves the unit: direction −1)
            "coupling_residual_J": sum(b.get("direction", 1.0) * b["residual_J"]
                                       for b in ledger.cosim.get("bonds", {}).values()),
            "units": units}
