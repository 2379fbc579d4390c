"""Drawing a flat bond graph with Graphviz: power half-arrows, causal strokes, component clusters.

Contract: `dot_source(graph, recv)` returns Graphviz DOT text for a flattened model variant;
`draw(graph, recv, target)` writes it and renders it (format from the target's suffix: .svg,
.png, .pdf; .dot writes the source only). Conventions, repeated in the drawing's legend:
  * every bond is drawn from `src` to `dst`, with a half-arrow (`lvee`) at `dst`: positive power
    flows from src to dst;
  * the causal stroke (`tee`) sits at the end of the element that *receives effort* (from the
    causality assignment, `CausalGraph.recv`) — that element returns the flow; a bond without an
    assigned causality (a drawing of a model whose causality failed) has no stroke;
  * elements are labelled `KIND:name` (inside a component its local name), junctions `0:name` /
    `1:name`, component ports `port:name` (dashed boxes on the cluster's edge);
  * each component instance is a cluster titled `name : Type` with its category and fidelity;
  * the small grey number on a bond is its index (`e3`, `f3` in `bgdsl equations`).
Renderer: `BGDSL_DOT` (a dot-compatible executable, or `none`), else `dot` on PATH, else
`graphviz-pure` (PyPI, a dependency of bgdsl) on PATH or next to the running Python. Without one,
`draw` writes the .dot file next to the target and says so in its result (no exception).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from bgdsl.atomic import atomic_path, write_text
from bgdsl.ir.bondgraph import BondGraph

RENDER_TIMEOUT_S = 60
KIND_COLOR = {"Se": "#2e7d32", "Sf": "#2e7d32", "MSe": "#2e7d32", "MSf": "#2e7d32", "R": "#c62828", "MR": "#c62828",
              "C": "#1565c0", "I": "#1565c0", "TF": "#6a1b9a", "GY": "#6a1b9a", "MTF": "#6a1b9a", "MGY": "#6a1b9a"}


@dataclass(frozen=True)
class DrawResult:
    dot: Path | None  # the .dot file written (None when the rendered file is all that was asked for)
    image: Path | None  # the rendered file, None when no renderer was found or it failed
    renderer: str | None
    message: str  # what happened, for the user


def _q(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _local(name: str, owner: str | None) -> str:
    return name[len(owner) + 1:] if owner and name.startswith(owner + ".") else name


def dot_source(graph: BondGraph, recv: tuple[str | None, ...] | None, title: str | None = None) -> str:
    lines = ["digraph bondgraph {",
             "  rankdir=LR; nodesep=0.35; ranksep=0.55; fontname=\"Helvetica\";",
             f"  label={_q(title or f'{graph.model} / {graph.variant}')}; labelloc=t; fontsize=16;",
             '  node [shape=plaintext, fontname="Helvetica", fontsize=12, margin="0.04,0.02"];',
             '  edge [dir=both, arrowtail=none, arrowhead=lvee, arrowsize=1.1, fontname="Helvetica", fontsize=8,'
             ' fontcolor="#888888"];']
    members: dict[str | None, list[str]] = defaultdict(list)
    for name, el in graph.elements.items():
        owner = el.owner if el.owner in graph.instances else None
        local = _local(name, owner)
        if el.kind == "port":
            attrs = f'label={_q("port:" + local)}, shape=box, style="dashed,rounded", fontsize=10, color="#777777"'
        elif el.kind in ("0", "1"):
            attrs = f'label={_q(el.kind + ":" + local)}, fontname="Helvetica-Bold"'
        else:
            attrs = f"label={_q(el.kind + ':' + local)}, fontcolor={_q(KIND_COLOR.get(el.kind, 'black'))}"
        members[owner].append(f"{_q(name)} [{attrs}];")
    children: dict[str | None, list[str]] = defaultdict(list)
    for name, inst in graph.instances.items():
        parent = inst.owner if inst.owner in graph.instances else None
        children[parent].append(name)

    def emit(owner: str | None, indent: str) -> None:
        for node in members.get(owner, []):
            lines.append(indent + node)
        for child in children.get(owner, []):
            inst = graph.instances[child]
            label = f"{_local(child, owner)} : {inst.type_name}\\n{inst.category} · fidelity {inst.fidelity}"
            lines.append(f"{indent}subgraph {_q('cluster_' + child)} {{")
            lines.append(f'{indent}  label="{label}"; style="rounded"; color="#999999"; fontsize=11; '
                         'labeljust=l;')
            emit(child, indent + "  ")
            lines.append(indent + "}")

    emit(None, "  ")
    for b in graph.bonds:
        r = recv[b.index] if recv is not None and b.index < len(recv) else None
        bond_attrs = [f"label={_q(str(b.index))}"]
        if r == b.dst:
            bond_attrs.append("arrowhead=teelvee")
        elif r == b.src:
            bond_attrs.append("arrowtail=tee")
        lines.append(f"  {_q(b.src)} -> {_q(b.dst)} [{', '.join(bond_attrs)}];")
    lines += _legend()
    lines.append("}")
    return "\n".join(lines) + "\n"


def _legend() -> list[str]:
    """A small cluster of three sample bonds; the explanation is the cluster's label (a label on the
    sample nodes would widen the layout's columns for the whole drawing)."""
    text = ("legend\\l"
            "(1) A → B, half-arrow at B: positive power flows from A to B\\l"
            "(2) causal stroke at B: B receives the effort, A receives the flow\\l"
            "(3) causal stroke at A: A receives the effort, B receives the flow\\l"
            "KIND:name element · 0:/1: junction · dashed box: component port\\l"
            "frame: component instance (category · fidelity) · grey number: bond index\\l")
    rows = ((3, "arrowtail=tee"), (2, "arrowhead=teelvee"), (1, 'label=""'))  # dot stacks them bottom-up
    return ["  subgraph cluster_legend {",
            f'    label="{text}"; style="dashed"; color="#bbbbbb"; fontsize=10; labeljust=l;',
            '    node [fontsize=10, fontcolor="#333333"];',
            *[f'    lg_a{i} [label="({i}) A"]; lg_b{i} [label="B"]; lg_a{i} -> lg_b{i} [{edge}];' for i, edge in rows],
            "  }"]


def find_renderer() -> str | None:
    """The dot-compatible executable to use, or None (see the module docstring)."""
    forced = os.environ.get("BGDSL_DOT")
    if forced is not None:
        return None if forced.strip().lower() in ("", "none") else forced
    for name in ("dot", "graphviz-pure"):
        found = shutil.which(name)
        if found:
            return found
    beside = Path(sys.executable).with_name("graphviz-pure")  # a venv's bin when it is not on PATH
    return str(beside) if beside.is_file() else None


def render(dot_text: str, target: Path, renderer: str) -> None:
    """Render DOT text into `target` (format from its suffix); raises _RenderError."""
    fmt = target.suffix.lstrip(".").lower() or "svg"
    with atomic_path(target) as tmp:
        try:
            proc = subprocess.run([renderer, f"-T{fmt}", "-o", str(tmp)], input=dot_text, capture_output=True,
                                  text=True, timeout=RENDER_TIMEOUT_S)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise _RenderError(f"{renderer}: {exc}") from None
        if proc.returncode != 0 or not tmp.stat().st_size:
            raise _RenderError(f"{renderer} exited with {proc.returncode}: {proc.stderr.strip()[:500]}")


class _RenderError(Exception):
    pass


def draw(graph: BondGraph, recv, target: str | Path, keep_dot: bool = False, title: str | None = None) -> DrawResult:
    """Write the drawing of `graph` to `target`. A `.dot` target writes the source only; any other
    suffix renders it, and writes `<target>.dot` beside it too with `keep_dot` or when rendering is
    not possible."""
    target = Path(target)
    text = dot_source(graph, recv, title)
    if target.suffix.lower() in (".dot", ".gv"):
        write_text(text, target)
        return DrawResult(target, None, None, f"wrote {target}")
    dot_path = target.with_suffix(".dot")
    renderer = find_renderer()
    if renderer is None:
        write_text(text, dot_path)
        return DrawResult(dot_path, None, None, f"no Graphviz renderer found (neither `dot` nor `graphviz-pure`, "
                          f"`pip install graphviz-pure`); wrote the source {dot_path} instead of {target}")
    try:
        render(text, target, renderer)
    except _RenderError as exc:
        write_text(text, dot_path)
        return DrawResult(dot_path, None, renderer, f"rendering failed ({exc}); wrote the source {dot_path}")
    if keep_dot:
        write_text(text, dot_path)
    return DrawResult(dot_path if keep_dot else None, target, renderer, f"wrote {target}")
