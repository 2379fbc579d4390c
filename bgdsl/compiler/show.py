"""Readable dumps of the compiler's stages: the causality table and the equations in math form.

Contract: text only, for `bgdsl equations`; nothing here changes a stage's result. Variables are
shown by the element they belong to (`K.e`, `g.f2`, `gear.a.e`), bonds between two junctions as
`e[a→b]`, states as `K.q`, `M.p`.
"""

from __future__ import annotations

from bgdsl.compiler.codegen import emit_expr
from bgdsl.compiler.equations import Assignment, Loop


def readable_names(cm) -> dict[str, str]:
    g = cm.graph
    ends = g.bonds_of()
    names: dict[str, str] = {}
    for b in g.bonds:
        label = None
        for end in (b.dst, b.src):
            el = g.elements[end]
            if el.kind in ("TF", "GY", "MTF", "MGY"):
                label = f"{end}.{{v}}{1 if b.dst == end else 2}"
                break
            if el.kind not in ("0", "1", "port"):
                label = f"{end}.{{v}}"
                break
        if label is None:
            for end in (b.src, b.dst):
                if g.elements[end].kind == "port":
                    label = f"{end}.{{v}}"
                    break
        if label is None:
            label = f"{{v}}[{b.src}→{b.dst}]"
        names[f"e{b.index}"] = label.format(v="e")
        names[f"f{b.index}"] = label.format(v="f")
    for s in cm.system.states:
        names[s.var] = f"{s.element}.{s.kind}"
    for sig, var in cm.system.signal_vars.items():
        names[var] = sig
    del ends
    return names


def expression_text(expr, names: dict[str, str]) -> str:
    """An expression in math notation with readable variable names (`K.e`, `M.p`)."""
    text = emit_expr(expr, lambda v: names.get(v, v))
    return text.replace("math.", "").replace("rt._sign", "sign").replace("rt._pow", "pow").replace("**", "^")


def causality_table(cm) -> str:
    g, cg = cm.graph, cm.causal
    rows = [("bond", "power", "effort into", "line")]
    for b in g.bonds:
        recv = cg.recv[b.index]
        fixed = " (fixed)" if b.stroke != "none" else (" (arbitrary)" if b.index in cg.arbitrary else "")
        rows.append((str(b.index), f"{b.src} → {b.dst}", recv + fixed, str(b.span.line)))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def equations_text(cm) -> str:
    names = readable_names(cm)
    out = [f"# model {cm.graph.model}, variant {cm.graph.variant}: {cm.system.n_states} states, "
           f"{len(cm.system.assignments())} assignments", "", "## states"]
    for s in cm.system.states:
        x = names[s.var]
        out.append(f"  d({x})/dt = {expression_text(s.derivative, names)}    ({x}(0) = {s.initial:g})")
    out += ["", "## assignments (in evaluation order)"]
    for block in cm.system.blocks:
        if isinstance(block, Assignment):
            target, value = names.get(block.target, block.target), expression_text(block.expr, names)
            if value != target:  # a bond variable that only names a port's (`gear.a.e = gear.a.e`)
                out.append(f"  {target} = {value}")
        else:
            assert isinstance(block, Loop)
            kind = "linear, solved exactly" if block.linear else "nonlinear, Newton iteration"
            out.append(f"  algebraic loop ({kind}) through {', '.join(block.elements)}; "
                       f"tear {', '.join(names.get(t, t) for t in block.tears)}:")
            for a in block.body:
                out.append(f"    {names.get(a.target, a.target)} = {expression_text(a.expr, names)}")
    return "\n".join(out)
