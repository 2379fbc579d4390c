"""report.md of one variant run, from its summary and ledger (stored results only).

Contract: `report_md(summary, ledger, figures)` returns the Markdown text: title, run settings,
mean input power, the energy share table by category, the top components by dissipation, the
per-instance ranking within each component type, the activity ranking, the energy balance (global
and per component, ⚠ where a relative residual exceeds the tolerance) and links to the figures and
the bond-graph drawing (`figures`: role → file name, only the files that exist).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

from bgdsl.constants import COMPONENT_SELF_TOL
from bgdsl.energy.ledger import Ledger
from bgdsl.report.fmt import fmt_pct, num
from bgdsl.report.table import md_cell as _md
from bgdsl.report.table import md_table as _table

#: Rows shown in the rankings (the rest are counted in a last line; energy.csv has all).
TOP_COMPONENTS = 10
TOP_ACTIVITY = 15
TOP_INSTANCES = 64  # the loom's 32 bearings all in one table

WARN = "⚠"


def _variant_line(v: dict) -> str:
    if not v["definition"] and not v["extends"]:
        line = f"`{v['name']}`" + (" (the model as written)" if v["name"] == "default" else "")
    else:
        line = f"`{v['name']}`" + (f" extends {', '.join(f'`{e}`' for e in v['extends'])}" if v["extends"] else "")
        if v["doc"]:
            line += f" — {_md(v['doc'])}"
        if v["definition"]:
            line += ": " + "; ".join(f"`{d['text']}`" for d in v["definition"])
    cli = [f"`--use {u}`" for u in v["cli_use"]] + [f"`--set {x}`" for x in v.get("cli_set", [])]
    if cli:
        line += "; on the command line: " + ", ".join(cli)
    return line


def _steps_text(s: dict, cosim: dict | None) -> str:
    """What the integration cost: steps and right-hand-side calls of the one ODE, or — co-simulated,
    where the master counts no rhs calls of its own — macro steps and each unit's steps."""
    if not cosim:
        return f"{s['n_steps']} steps, {s['nfev']} rhs calls"
    units = ", ".join(f"{_md(u)} {n}" for u, n in (cosim.get("unit_steps") or {}).items())
    rejected = cosim.get("rejected_steps") or 0
    return (f"co-simulated: {cosim.get('macro_steps')} macro steps"
            + (f" ({rejected} rejected)" if rejected else "") + (f"; unit steps: {units}" if units else ""))


def header_quote(model: dict, variant: dict) -> list[str]:
    """The quote under the title. The model's doc string describes the model as written; a variant
    (or a `--set`) may change what it says (the loom's "600 rpm"), so a variant's report quotes
    the variant's own doc, its parent and the lines it changes itself (the whole chain is in the
    table below it)."""
    name = variant["name"]
    own = [d["text"] for d in variant.get("definition", []) if d.get("variant", name) == name]
    own += [f"--set {x}" for x in variant.get("cli_set", [])] + [f"--use {u}" for u in variant.get("cli_use", [])]
    extends = variant.get("extends") or []
    if not own and not extends:
        return [f"> {_md(model['doc'])}", ""] if model.get("doc") else []
    head = f"variant `{name}`" + (f": {_md(variant['doc'])}" if variant.get("doc") else "")
    parts = [f"extends `{extends[0]}`"] if extends else []
    if own:
        parts.append("changes " + "; ".join(f"`{c.replace(chr(96), chr(39))}`" for c in own))
    return [f"> **{head}** — " + ", ".join(parts), ""]


def _solver_line(s: dict, cosim: dict | None = None) -> str:
    atol = num(s["atol"]) if isinstance(s["atol"], int | float) else "per state"
    where = f" in {_md(s['backend'])}" if s.get("backend") else ""
    text = (f"{s['method']}{where}, rtol {num(s['rtol'])}, atol {atol}, output step {num(s['output_step'])} s; "
            f"{_steps_text(s, cosim)}, {s['wall_time_s']:.3g} s wall time; ")
    if s["failure"]:
        f = s["failure"]
        return text + f"**failed** at t = {num(f['t_reached'])} s ({_md(f['reason'])})"
    return text + _md(s["message"])


def stopped_md(summary: dict) -> str:
    """report.md of a run stopped before its results were written (see `stopped_summary`)."""
    s, f = summary, summary["failure"]
    label = f"{s['model']['name']} / {s['variant']['name']}"
    return "\n".join([
        f"# Energy report: {label}", "",
        f"{WARN} **The run was {_md(s['status'])}** at t = {num(f['t_reached'])} s of "
        f"{num(s['solver']['t_end'])} s, after {f['wall_time_s']:.3g} s wall time ({_md(f['reason'])}: "
        f"{_md(f['message'])}). No results were written for this variant; run it again to get them.", ""])


def report_md(summary: dict, ledger: Ledger, figures: dict[str, str], extra: Sequence[str] = ()) -> str:
    """report.md of one run: one function per section, in the order a designer reads them; `extra`
    are the analysis sections (throughput, bearings: bgdsl.report.sections) after the activity."""
    s = summary
    out = [*_header_md(s), *_categories_md(s, figures), *_components_md(s, ledger), *_instances_md(s, ledger),
           *_activity_md(ledger), *extra, *_balance_md(s), *_cosim_md(s), *_loops_md(s), *_figures_md(s, figures)]
    return "\n".join(out)


def _header_md(s: dict) -> list[str]:
    """Title, the variant's header, a failure line, the run table and the headline power."""
    label = f"{s['model']['name']} / {s['variant']['name']}"
    tot = s["totals"]
    out: list[str] = [f"# Energy report: {label}", ""]
    out += header_quote(s["model"], s["variant"])
    if s["status"] != "ok":
        f = s.get("failure") or s["solver"]["failure"] or {}
        wall = f" after {f['wall_time_s']:.3g} s wall time" if f.get("wall_time_s") is not None else ""
        out += [f"{WARN} **The simulation failed** at t = {num(f.get('t_reached'))} s{wall} "
                f"({_md(str(f.get('reason', '')))}): every number below covers the partial run "
                f"{num(s['t_start'])} … {num(s['t_end'])} s only.", ""]
    method_text = {"exact": "exact (energies integrated with the model as extra states)",
                   "postprocess": "postprocess (Σ P·Δt over the output grid: the balance drifts with the "
                                  "output step)"}.get(s["ledger"]["method"], s["ledger"]["method"])
    files = ", ".join(f"`{f['path']}`" for f in s["model"]["files"])
    out += _table(["", ""], [
        ["model", f"`{s['model']['name']}` — {files} (sha256 `{s['model']['sha256'][:12]}…`)"],
        ["variant", _variant_line(s["variant"])],
        ["time", f"{num(s['t_start'])} … {num(s['t_end'])} s"],
        ["ledger", method_text],
        ["solver", _solver_line(s["solver"], s.get("cosim"))],
        ["bgdsl", s["bgdsl_version"]],
    ], "ll")
    cyc = s.get("cycles") or {}
    if cyc.get("per_cycle"):  # a declared cycle: the headline is over whole cycles, start-up left out
        out += ["", f"**Mean input power over the last {cyc['last']} whole cycle(s): "
                f"{num(cyc['mean_input_power_W'])} W** net, {num(cyc['per_cycle']['supplied_J'])} J per cycle "
                "(section Per cycle); over the whole run, start-up included:"]
    out += ["", f"**Mean input power: {num(tot['mean_input_power_W'])} W** net"
            + (f", **{num(s['throughput']['gross_input_power_W'])} W** gross (what the sources delivered, "
               f"{num(s['throughput']['gross_supplied_J'])} J)" if s.get("throughput") else "")
            + f" ({num(tot['supplied_J'])} J supplied net over {num(tot['duration_s'])} s).", ""]
    return out


def _categories_md(s: dict, figures: dict[str, str]) -> list[str]:
    """Where the energy goes, by category (and the share figure)."""
    tot = s["totals"]
    out: list[str] = []
    cats = s["by_category"]
    out += ["## Where the energy goes, by category", "",
            "Dissipated energy and its share of the total dissipation; the change of stored energy and "
            "the energy supplied by sources in the category (model-level elements are grouped as "
            "`sources`, `storage`, `losses` and `transmission`; a component's elements take its category).", ""]
    rows = [[f"`{c}`", num(v["dissipated_J"]), fmt_pct(v["dissipated_share"]) if v["dissipated_share"] is not None
             else "—", num(v["stored_J"]), num(v["supplied_J"])] for c, v in cats.items()]
    rows.append(["**total**", f"**{num(tot['dissipated_J'])}**", "**100 %**" if tot["dissipated_J"] > 0 else "—",
                 f"**{num(tot['stored_J'])}**", f"**{num(tot['supplied_J'])}**"])
    out += _table(["category", "dissipated [J]", "share of dissipation", "Δ stored [J]", "supplied [J]"], rows)
    out += [""]
    if "energy_share" in figures:
        out += [f"![relative energy dissipation per category]({figures['energy_share']})", ""]
    return out


def _components_md(s: dict, ledger: Ledger) -> list[str]:
    """The top components by dissipation."""
    tot = s["totals"]
    out: list[str] = []
    out += ["## Top components by dissipation", "",
            "Component instances (everything inside them, nested instances included) and model-level "
            "dissipating elements.", ""]
    total_d = tot["dissipated_J"]
    duration = tot["duration_s"] or 1.0
    ranked = [(c.name, f"{c.type_name} · {c.fidelity}", c.category, c.dissipated_J) for c in ledger.components]
    ranked += [(e.element, f"{e.kind} (element)", e.category, e.dissipated_J) for e in ledger.elements
               if e.role == "dissipate" and not e.component]
    ranked = sorted((r for r in ranked if r[3] > 0), key=lambda r: -r[3])
    if ranked:
        rows = [[str(i), f"`{n}`", _md(t), f"`{c}`", num(d), fmt_pct(d / total_d) if total_d > 0 else "—",
                 num(d / duration)] for i, (n, t, c, d) in enumerate(ranked[:TOP_COMPONENTS], 1)]
        out += _table(["#", "component", "type · fidelity", "category", "dissipated [J]", "share",
                       "mean loss power [W]"], rows, "rlllrrr")
        if len(ranked) > TOP_COMPONENTS:
            out += ["", f"… and {len(ranked) - TOP_COMPONENTS} more (see `energy.csv`)."]
    else:
        out += ["Nothing dissipated energy in this run."]
    out += [""]
    return out


def _instances_md(s: dict, ledger: Ledger) -> list[str]:
    """The instances of each component type."""
    total_d = s["totals"]["dissipated_J"]
    out: list[str] = []
    out += ["## Instances of each component type", ""]
    by_type: dict[str, list] = defaultdict(list)
    for c in ledger.components:
        by_type[c.type_name].append(c)
    if not by_type:
        out += ["The model has no component instances.", ""]
    for type_name in sorted(by_type, key=lambda t: -sum(c.dissipated_J for c in by_type[t])):
        insts = sorted(by_type[type_name], key=lambda c: (-c.dissipated_J, c.name))
        type_total = sum(c.dissipated_J for c in insts)
        out += [f"### `{type_name}` ({len(insts)} instance{'s' if len(insts) != 1 else ''}, "
                f"{num(type_total)} J dissipated)", ""]
        rows = [[str(i), f"`{c.name}`", c.fidelity, num(c.dissipated_J),
                 fmt_pct(c.dissipated_J / type_total) if type_total > 0 else "—",
                 fmt_pct(c.dissipated_J / total_d) if total_d > 0 else "—", num(c.activity_J)]
                for i, c in enumerate(insts[:TOP_INSTANCES], 1)]
        out += _table(["#", "instance", "fidelity", "dissipated [J]", "share of the type", "share of all",
                       "activity [J]"], rows, "rllrrrr")
        if len(insts) > TOP_INSTANCES:
            out += ["", f"… and {len(insts) - TOP_INSTANCES} more (see `energy.csv`)."]
        out += [""]
    return out


def _activity_md(ledger: Ledger) -> list[str]:
    """The activity index of the elements."""
    out: list[str] = []
    out += ["## Activity index", "",
            "Activity = ∫|P| dt, the energy an element exchanges whichever way it flows (20-sim's "
            "activity, the metric of activity-based model reduction). Elements with a large share are "
            "the ones whose models matter most — candidates for a higher fidelity; elements with a tiny "
            "share can often be simplified. Two-ports count both of their ports.", ""]
    acts = sorted((e for e in ledger.elements if e.role != "transfer"), key=lambda e: -e.activity_J)
    total_a = sum(e.activity_J for e in acts)
    rows = [[str(i), f"`{e.element}`", e.kind, f"`{e.component}`" if e.component else "—", num(e.activity_J),
             fmt_pct(e.activity_J / total_a) if total_a > 0 else "—"]
            for i, e in enumerate(acts[:TOP_ACTIVITY], 1)]
    out += _table(["#", "element", "kind", "component", "activity [J]", "relative activity"], rows, "rlllrr")
    if len(acts) > TOP_ACTIVITY:
        out += ["", f"… and {len(acts) - TOP_ACTIVITY} more (see `energy.csv`)."]
    out += [""]
    return out


def _balance_md(s: dict) -> list[str]:
    """The energy balance, globally and per component."""
    out: list[str] = []
    g = s["balance"]["global"]
    tol = s["ledger"]["balance_tol"]
    judged = g.get("judged_relative", g["relative"])
    kind = s["ledger"].get("kind", s["ledger"]["method"])
    out += ["## Energy balance", "", "supplied = Δ stored + dissipated + residual. The balance is judged by "
            "|residual| / max(gross supplied, |Δ stored| + |dissipated|) — by ½·throughput only when those are at "
            f"round-off level against it (a lossless oscillator) —, at the tolerance of the `{kind}` ledger "
            "this run used; the throughput-normalised figure is shown beside it.", ""]
    rel_sup = g.get("relative_to_supplied")
    out += _table(["", "energy [J]"], [["supplied", num(g["supplied_J"], 10)], ["Δ stored", num(g["stored_J"], 10)],
                                       ["dissipated", num(g["dissipated_J"], 10)], ["residual", num(g["residual_J"])],
                                       ["residual / gross supplied", num(rel_sup, 3) if rel_sup is not None else "—"],
                                       ["relative residual (judged)", f"{num(judged, 3)} (tolerance {num(tol)})"],
                                       ["relative residual (½·throughput normaliser)", num(g["relative"], 3)]])
    out += [""]
    if not g["ok"]:
        out += [f"{WARN} **The energy balance does not close**: relative residual {num(judged, 3)} > "
                f"tolerance {num(tol)}" + (" — a finer `output_step` shrinks it (postprocessed ledger)."
                                           if s["ledger"]["method"] == "postprocess" else
                                           " — tighten `rtol`/`atol` in `simulate { … }`."), ""]
    else:
        out += [f"The balance closes within the tolerance ({num(judged, 3)} ≤ {num(tol)}).", ""]
    comps = s["balance"]["components"]
    if comps:
        out += ["Per component (supplied includes the energy that entered through its ports; a component "
                "passes when its relative residual is within the tolerance or its residual is below "
                "tolerance × the global energy scale):", ""]
        rows = [[f"`{n}`", num(b["supplied_J"]), num(b["stored_J"]), num(b["dissipated_J"]), num(b["residual_J"], 3),
                 num(b["relative"], 3), "ok" if b["ok"] else WARN] for n, b in comps.items()]
        out += _table(["component", "supplied [J]", "Δ stored [J]", "dissipated [J]", "residual [J]", "relative",
                       ""], rows, "lrrrrrc")
        bad = [n for n, b in comps.items() if not b["ok"]]
        if bad:
            out += ["", f"{WARN} the balance of {', '.join(f'`{n}`' for n in bad)} exceeds the tolerance."]
        own = [n for n, b in comps.items() if b.get("large_against_own")]
        if own:
            out += ["", f"{WARN} residual above {num(100 * COMPONENT_SELF_TOL)} % of the component's own energy "
                    f"(max of supplied and Δ stored + dissipated: its loss figure is that uncertain): "
                    f"{', '.join(f'`{n}`' for n in own)}."]
        out += [""]
    return out


def _cosim_md(s: dict) -> list[str]:
    """The co-simulation: bonds and units."""
    out: list[str] = []
    co = s.get("cosim")
    if co:
        out += ["## Co-simulation", "",
                f"Scheme {co['scheme']}, extrapolation order {co['extrapolation']}, {co['macro_steps']} macro steps "
                f"({co['rejected_steps']} rejected)" + (
                    f", each iterated ({co['iterate']}: {co['sweeps_per_step']['mean']:.2f} sweeps on average, "
                    f"at most {co['sweeps_per_step']['max']})" if co.get("iterate", "none") != "none" else "")
                + f"; master overhead {num(co['master_us_per_step'], 3)} µs per step.",
                "", "Energy across each co-simulated bond as seen by the 1D model (E_model) and by the unit "
                "(E_unit); their difference is energy the coupling itself created (> 0) or lost:", ""]
        rows = [[f"`{n}`", num(b["E_model_J"]), num(b["E_unit_J"]), num(b["residual_J"], 3)]
                for n, b in co["bonds"].items()]
        out += _table(["bond", "E_model [J]", "E_unit [J]", "δE [J]"], rows, "lrrr")
        out += ["", "Each unit's own balance (supplied = drive work; dissipated = joint friction and damping work; "
                "residual = numerical dissipation of its integrator):", ""]
        rows = [[f"`{n}`", num(u.get("supplied", 0.0)), num(u.get("stored", 0.0)), num(u.get("dissipated", 0.0)),
                 num(u.get("residual", 0.0), 3), num(u["relative_residual"], 3)] for n, u in co["units"].items()]
        out += _table(["unit", "supplied [J]", "Δ stored [J]", "dissipated [J]", "residual [J]", "relative"], rows,
                      "lrrrrr")
        out += [""]
    return out


def _loops_md(s: dict) -> list[str]:
    """Implicit loops and the losses computed after the run."""
    out: list[str] = []
    if s.get("loop_breakers"):
        out += ["## Implicit loops", "", "How each `via` loop-breaker was applied in this run:", ""]
        out += _table(["connection", "via", "applied", "line"],
                      [[f"`{b['connection']}`", f"`{b['via']}`", b["applied"], str(b["line"])]
                       for b in s["loop_breakers"]], "lllr")
        out += [""]
    pp = s.get("postprocessed_losses")
    if pp:
        share = pp["share_of_supplied"]
        verdict = ("valid: orders of magnitude below the energy the run carried" if share < 1e-2 else
                   f"{WARN} not negligible — these losses would change the dynamics; run them in the loop")
        out += ["## Losses computed after the run (`via postprocess`)", "",
                f"Total {num(pp['total_J'])} J = {num(100 * share, 3)} % of the supplied energy ({verdict}).", ""]
        out += _table(["element", "dissipated afterwards [J]"], [[f"`{k}`", num(v)] for k, v in
                                                                pp["elements_J"].items()], "lr")
        out += [""]
    return out


def _figures_md(s: dict, figures: dict[str, str]) -> list[str]:
    """The figures and the data files."""
    out: list[str] = []
    out += ["## Figures", ""]
    captions = {"power": "Power over time: dissipated per category, supplied, into storage",
                "sankey": "Energy flow from the sources through the categories to losses and storage",
                "graph": "The bond graph (power half-arrows, causal strokes)"}
    for key, caption in captions.items():
        if key in figures:
            name = figures[key]
            out += [f"![{caption}]({name})" if name.endswith((".png", ".svg")) else f"- {caption}: [{name}]({name})",
                    ""]
    if "graph" not in figures and "graph_dot" in figures:
        why = _md(s.get("drawing") or "no renderer was found")
        out += [f"- The bond graph as Graphviz source ({why}): [{figures['graph_dot']}]({figures['graph_dot']})", ""]
    data = [f"[`{n}`]({n})" for n in (figures.get("energy"), figures.get("summary"), figures.get("timeseries")) if n]
    if data:
        out += ["Data: " + ", ".join(data) + " (see docs/outputs.md).", ""]
    return out
