"""Causality assignment (SCAP, as in 20-sim) on a flat bond graph.

Contract: input — a `BondGraph`; output — a `CausalGraph` telling, for every bond, which end
receives the effort (the end that carries the causal stroke), or `CompileError` with diagnostics
that name the elements involved, point at their lines and say how to fix the model.

Local rules, per element (b = its bond; "receives" = it takes effort in on that bond):
  Se, MSe impose effort; Sf, MSf receive it.  C in integral causality imposes effort (e from q),
  I receives it (f from p).  R: either (a law `e = g(f)` wants to impose effort, `f = g(e)` to
  receive it).  TF: receives effort on exactly one of its two bonds.  GY: on both or on none.
  0-junction: receives effort on exactly one bond.  1-junction (and a component port node):
  imposes effort on exactly one bond (the one that sets the common flow).
Order (Sequential Causality Assignment Procedure):
  1. user strokes, sources and fixed-causality component ports, each followed by propagation;
  2. storage elements, one at a time in declaration order, in integral causality where still free,
     each followed by propagation; a storage already forced the other way is in derivative
     causality: a dependent storage, which equation generation merges into the state it is
     rigidly coupled to (bgdsl.compiler.dependent) or refuses with EC002 (prepared here, with
     the element that forced it);
  3. resistors with a nonlinear law, in the law's causality (forced the other way: EC005);
  4. what is left: each free resistor in resistance causality (e = r·f), then any free bond —
     arbitrary choices, which close algebraic loops that equation generation then solves.
A junction or two-port whose rule cannot be met is a causal conflict (EC003 when two sources of
the same kind fight over one junction, EC006 when a component's fixed port causality is broken,
EC001 otherwise).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import cast

from bgdsl.compiler.userline import at_owner
from bgdsl.diagnostics import CompileError, Diagnostic, Note, error, warning
from bgdsl.ir.bondgraph import BondGraph, FlatBond, FlatElement

STORAGE = ("C", "I")
EFFORT_SOURCES = ("Se", "MSe")
FLOW_SOURCES = ("Sf", "MSf")


@dataclass(frozen=True)
class CausalGraph:
    graph: BondGraph
    recv: tuple[str, ...]  # per bond: the name of the element that receives effort
    derivative: tuple[str, ...] = ()  # storage elements in derivative causality
    arbitrary: tuple[int, ...] = ()  # bonds whose causality was an arbitrary choice
    warnings: tuple[Diagnostic, ...] = ()
    #: the linear storage elements in derivative causality, each with the EC002 to raise if
    #: equation generation cannot merge it
    dependent: Mapping[str, Diagnostic] = field(default_factory=dict)


@dataclass
class _State:
    g: BondGraph
    ends: dict[str, list[FlatBond]]
    recv: list[str | None]
    origin: list[str | None]
    diags: list[Diagnostic] = field(default_factory=list)
    failed: set[str] = field(default_factory=set)
    # origins (sources, strokes, ports …) already reported in a conflict: what they propagated is
    # unreliable, so a storage or law forced the other way by them is a cascade, not a new problem
    tainted: set[str] = field(default_factory=set)

    def other(self, b: FlatBond, name: str) -> str:
        return b.dst if b.src == name else b.src


def _span(state: _State, name: str):
    return state.g.elements[name].span


def assign_causality(graph: BondGraph) -> CausalGraph:
    ends = graph.bonds_of()
    state = _State(graph, ends, [None] * len(graph.bonds), [None] * len(graph.bonds))
    _check_arity(state)
    if state.diags:
        raise CompileError(state.diags)
    _fixed_causalities(state)  # 1.
    derivative, dependent = _storage(state)  # 2.
    _nonlinear_laws(state)  # 3.
    arbitrary = _arbitrary(state)  # 4.
    _final_check(state)
    if state.diags:
        raise CompileError(_dedupe(state.diags))
    warns = []
    if arbitrary:
        names = sorted({state.g.bonds[i].src for i in arbitrary} | {state.g.bonds[i].dst for i in arbitrary})
        first = state.g.bonds[arbitrary[0]]
        warns.append(at_owner(warning(
            "WC002", f"causality of {len(arbitrary)} bond(s) was an arbitrary choice "
            f"(around {', '.join(f'`{n}`' for n in names[:6])})", first.span,
            help="resistors between junctions without storage close algebraic loops; "
                 "a small compliance or inertia makes the model explicit"), graph.instances, _bond_owner(graph, first)))
    recv = cast("list[str]", state.recv)  # _arbitrary has given every bond a receiver
    return CausalGraph(graph, tuple(recv), tuple(derivative), tuple(arbitrary), tuple(warns), dependent)


def _fixed_causalities(state: _State) -> None:
    """Step 1: user strokes, sources and fixed-causality component ports, each propagated."""
    graph, ends = state.g, state.ends
    for b in graph.bonds:
        if b.stroke != "none":
            _set(state, b, b.dst if b.stroke == "head" else b.src, f"the causal stroke on line {b.span.line}")
    for name, el in graph.elements.items():
        if el.kind in EFFORT_SOURCES + FLOW_SOURCES:
            b = ends[name][0]
            _set(state, b, state.other(b, name) if el.kind in EFFORT_SOURCES else name, name)
    for inst in graph.instances.values():
        for port, (_domain, causality) in inst.ports.items():
            if causality is None:
                continue
            pn = f"{inst.name}.{port}"
            outer = next((b for b in ends.get(pn, ()) if not _inside(graph, b, pn, inst.name)), None)
            if outer is not None:
                # effort_in: the component receives effort, so the port node receives it on the outside bond
                _set(state, outer, pn if causality == "effort_in" else state.other(outer, pn), pn)


def _storage(state: _State) -> tuple[list[str], dict[str, Diagnostic]]:
    """Step 2: storage elements in integral causality where still free; those forced the other
    way are in derivative causality — (all of them, the linear ones with the EC002 to raise if
    equation generation cannot merge them)."""
    derivative: list[str] = []
    dependent: dict[str, Diagnostic] = {}
    for name, el in state.g.elements.items():
        if el.kind not in STORAGE:
            continue
        b = state.ends[name][0]
        want = state.other(b, name) if el.kind == "C" else name
        if state.recv[b.index] is None:
            _set(state, b, want, name)
        elif state.recv[b.index] != want and state.origin[b.index] not in state.tainted:
            derivative.append(name)
            diag = _derivative(state, name, b)
            if diag.code == "EC002" and el.law is None:
                dependent[name] = diag  # equation generation merges it, or raises this
            else:
                state.diags.append(diag)
    return derivative, dependent


def _nonlinear_laws(state: _State) -> None:
    """Step 3: resistors with a nonlinear law in the law's causality (forced the other way: EC005)."""
    for name, el in state.g.elements.items():
        if el.kind != "R" or el.law is None:
            continue
        b = state.ends[name][0]
        want = state.other(b, name) if el.law[0] == "e" else name
        if state.recv[b.index] is None:
            _set(state, b, want, name)
        elif state.recv[b.index] != want and state.origin[b.index] not in state.tainted:
            state.diags.append(_inverted(state, name, b))


def _arbitrary(state: _State) -> list[int]:
    """Step 4: free resistors in resistance causality, then any free bond; the bonds chosen."""
    arbitrary: list[int] = []
    for name, el in state.g.elements.items():
        if el.kind in ("R", "MR"):
            b = state.ends[name][0]
            if state.recv[b.index] is None:
                arbitrary.append(b.index)
                _set(state, b, state.other(b, name), name)
    for b in state.g.bonds:
        if state.recv[b.index] is None:
            arbitrary.append(b.index)
            _set(state, b, b.dst, f"an arbitrary choice on the bond on line {b.span.line}")
    return arbitrary


def _bond_owner(graph: BondGraph, b: FlatBond) -> str | None:
    """The instance whose body holds bond `b`: that of its first end that is not a port node
    (a bond between two ports is written in the body around both instances: left as it is)."""
    for end in (b.src, b.dst):
        el = graph.elements.get(end)
        if el is not None and el.kind != "port":
            return el.owner
    return None


def _inside(graph: BondGraph, b: FlatBond, port_node: str, inst: str) -> bool:
    other = b.dst if b.src == port_node else b.src
    return other.startswith(inst + ".")


def _check_arity(state: _State) -> None:
    for name, el in state.g.elements.items():
        n = len(state.ends[name])
        want = {"TF": 2, "GY": 2, "MTF": 2, "MGY": 2}.get(el.kind, 1)
        if el.kind in ("0", "1"):
            if n == 0:
                state.diags.append(error("EC007", f"junction `{name}` has no bonds", el.span,
                                         help="bond elements to it, or remove it"))
            continue
        if el.kind == "port":
            continue
        if n != want:
            what = "is not bonded" if n == 0 else f"has {n} bonds"
            help = ("a one-port element takes exactly one bond; join several through a junction"
                    if want == 1 else "a two-port takes one bond pointing in (port 1) and one pointing out")
            state.diags.append(error("EC007", f"`{name}` ({el.kind}) {what}", el.span, help=help))
        elif want == 2:
            ins = [b for b in state.ends[name] if b.dst == name]
            if len(ins) != 1:
                state.diags.append(error(
                    "EC007", f"two-port `{name}` ({el.kind}) needs one bond pointing in and one pointing out",
                    el.span, help=f"port 1 is the bond `… -> {name}`, port 2 the bond `{name} -> …`"))


def _set(state: _State, b: FlatBond, receiver: str, origin: str) -> None:
    """Assign bond b (receiver takes effort in) and propagate through junctions and two-ports."""
    cur = state.recv[b.index]
    if cur is not None:
        if cur != receiver:
            state.diags.append(_conflict_on_bond(state, b, receiver, origin))
        return
    state.recv[b.index] = receiver
    state.origin[b.index] = origin
    queue = deque([b.src, b.dst])
    while queue:
        name = queue.popleft()
        if name in state.failed:
            continue
        for nb in _apply_rule(state, name, origin):
            queue.extend((nb.src, nb.dst))


def _apply_rule(state: _State, name: str, origin: str | None) -> list[FlatBond]:
    """Apply the local rule of `name`; returns the bonds newly assigned."""
    el = state.g.elements[name]
    bonds = state.ends[name]
    recv = state.recv
    new: list[FlatBond] = []

    def assign(b: FlatBond, receiver: str) -> None:
        if recv[b.index] is None:
            recv[b.index] = receiver
            state.origin[b.index] = origin
            new.append(b)

    if el.kind == "0":
        receiving = [b for b in bonds if recv[b.index] == name]
        free = [b for b in bonds if recv[b.index] is None]
        if len(receiving) > 1:
            _junction_conflict(state, name, receiving, "effort")
        elif len(receiving) == 1:
            for b in free:
                assign(b, state.other(b, name))
        elif len(free) == 1:
            assign(free[0], name)
        elif not free:
            _junction_conflict(state, name, [], "effort")
    elif el.kind in ("1", "port"):
        imposing = [b for b in bonds if recv[b.index] is not None and recv[b.index] != name]
        free = [b for b in bonds if recv[b.index] is None]
        if len(imposing) > 1:
            _junction_conflict(state, name, imposing, "flow")
        elif len(imposing) == 1:
            for b in free:
                assign(b, name)
        elif len(free) == 1:
            assign(free[0], state.other(free[0], name))
        elif not free:
            _junction_conflict(state, name, [], "flow")
    elif el.kind in ("TF", "MTF", "GY", "MGY") and len(bonds) == 2:
        b1, b2 = bonds
        a1, a2 = recv[b1.index], recv[b2.index]
        same = el.kind in ("GY", "MGY")
        for _x, ax, y, ay in ((b1, a1, b2, a2), (b2, a2, b1, a1)):
            if ax is None:
                continue
            x_recv = ax == name
            y_should = x_recv if same else not x_recv
            receiver_y = name if y_should else state.other(y, name)
            if ay is None:
                assign(y, receiver_y)
            elif ay != receiver_y:
                state.failed.add(name)
                state.tainted.update(o for o in (state.origin[b1.index], state.origin[b2.index]) if o)
                state.diags.append(error(
                    "EC001", f"causal conflict at {el.kind} `{name}`: "
                    + ("a gyrator takes effort in on both bonds or on neither" if same else
                       "a transformer takes effort in on exactly one of its bonds"),
                    el.span, notes=_origin_notes(state, [b1, b2]),
                    help="check the sources and fixed strokes on both sides"))
            break
    return new


def _origin_notes(state: _State, bonds: list[FlatBond]) -> list[Note]:
    notes = []
    for b in bonds:
        o = state.origin[b.index]
        if o is not None and o in state.g.elements:
            notes.append(Note(f"the bond {b.src} → {b.dst} was fixed by `{o}`", state.g.elements[o].span))
    return notes


def _junction_conflict(state: _State, name: str, culprits: list[FlatBond], what: str) -> None:
    state.failed.add(name)
    el = state.g.elements[name]
    origins = [state.origin[b.index] for b in culprits]
    state.tainted.update(o for o in origins if o)
    kinds = [state.g.elements[o].kind if o is not None and o in state.g.elements else None for o in origins]
    j = "0-junction" if el.kind == "0" else ("port" if el.kind == "port" else "1-junction")
    if not culprits:
        state.diags.append(error(
            "EC001", f"causal conflict at {j} `{name}`: no bond sets its common {what}", el.span,
            help="every bond around it is driven from the junction; a source or storage on one of its "
                 "bonds must set the " + what))
        return
    src_kind = EFFORT_SOURCES if what == "effort" else FLOW_SOURCES
    names = [o for o in origins if o]
    notes = [Note(f"`{o}` sets the {what} here", state.g.elements[o].span) for o in names
             if o in state.g.elements]
    if all(k in src_kind for k in kinds) and len(names) >= 2:
        state.diags.append(error(
            "EC003", f"causal conflict: two {what} sources drive {j} `{name}`: "
            + ", ".join(f"`{o}`" for o in names), state.g.elements[names[1]].span,
            label=f"second {what} source", notes=notes,
            help="connect one source through a resistance, or make one of them "
                 + ("a flow" if what == "effort" else "an effort") + " source"))
        return
    port_fix = [o for o in names if state.g.elements.get(o) is not None and state.g.elements[o].kind == "port"]
    code = "EC006" if port_fix else "EC001"
    state.diags.append(error(
        code, f"causal conflict at {j} `{name}`: its {what} is set by "
        + " and ".join(f"`{o}`" for o in names) + " at once", el.span, notes=notes,
        help=("a component port with fixed causality cannot meet its neighbours here; choose a "
              "fidelity whose ports match, or change the neighbours" if port_fix else
              "only one element may set the " + what + " of a junction; remove a source or fixed stroke, "
              "or put a storage element between them")))


def _port_causality(state: _State, port: str) -> str | None:
    el = state.g.elements[port]
    inst = state.g.instances.get(el.owner or "")
    return inst.ports.get(port[len(inst.name) + 1:], (None, None))[1] if inst is not None else None


def _conflict_on_bond(state: _State, b: FlatBond, receiver: str, origin: str) -> Diagnostic:
    prev = state.origin[b.index]
    state.tainted.update(o for o in (prev, origin) if o)
    els = cast("Mapping[str | None, FlatElement]", state.g.elements)  # prev may be None: `in` tests guard it
    kind_of = {o: els[o].kind for o in (prev, origin) if o in els}
    notes = [Note(f"`{prev}` already fixed it the other way", els[prev].span)] if prev in els else []
    # two sources of the same kind meeting through a junction of the kind that shares their variable
    for sources, junction, what in ((EFFORT_SOURCES, "0", "effort"), (FLOW_SOURCES, "1", "flow")):
        if kind_of.get(prev) in sources and kind_of.get(origin) in sources:
            j = state.other(b, origin)
            if els[j].kind == junction:
                return error(
                    "EC003", f"causal conflict: two {what} sources drive {junction}-junction `{j}`: "
                    f"`{prev}` and `{origin}`", els[origin].span, label=f"second {what} source",
                    notes=[Note(f"`{prev}` sets the {what} of `{j}` here", els[prev].span)],
                    help="connect one source through a resistance, or make one of them "
                         + ("a flow" if what == "effort" else "an effort") + " source")
    port = next((o for o in (origin, prev) if kind_of.get(o) == "port"), None)
    if port is not None:
        other = prev if port == origin else origin
        fixed = _port_causality(state, port) or "fixed"
        by = f"`{other}` ({kind_of[other]})" if other in kind_of else (other or "its neighbour")
        wants = "receive" if fixed == "effort_in" else "impose"
        return error("EC006", f"port `{port}` is declared `{fixed}`, but {by} makes it "
                     f"{'impose' if wants == 'receive' else 'receive'} effort on the bond {b.src} → {b.dst}",
                     b.span, notes=[Note(f"`{port}` is declared `{fixed}` here", els[port].span)]
                     + ([Note(f"`{other}` is declared here", els[other].span)] if other in els else []),
                     help="a component port with fixed causality must " + wants + " effort; change what "
                          "drives it (e.g. " + ("an effort source or a compliance" if fixed == "effort_in"
                                               else "a flow source or an inertia") + "), or leave the port's "
                          "causality free in the component")
    return error("EC001", f"causal conflict on the bond {b.src} → {b.dst}: `{origin}` wants effort into "
                 f"`{receiver}`", b.span, notes=notes,
                 help="two fixed causalities meet on one bond; remove a stroke or change a source")


def _derivative(state: _State, name: str, b: FlatBond) -> Diagnostic:
    el = state.g.elements[name]
    origin = state.origin[b.index]
    other = state.g.elements.get(origin) if origin else None
    kind = "inertia" if el.kind == "I" else "compliance"
    if other is not None and other.kind == "port":
        # not a dependent storage of the model: the component's declared port causality forces it
        assert origin is not None  # `other` was looked up by it
        fixed = _port_causality(state, origin) or "fixed"
        sets = "effort" if el.kind == "C" else "flow"
        between = "a resistance or inertia" if el.kind == "C" else "a resistance or compliance"
        return error(
            "EC006", f"port `{origin}` is declared `{fixed}`, but {kind} `{name}` behind it sets its {sets}",
            el.span, notes=[Note(f"`{origin}` is declared `{fixed}` here", other.span)],
            help=f"declare the port `{'flow_in' if fixed == 'effort_in' else 'effort_in'}` (or leave its "
                 f"causality free), or put {between} between the port and `{name}` in this fidelity")
    notes = []
    if other is not None:
        notes.append(Note(f"`{origin}` ({other.kind}) already determines its "
                          + ("flow" if el.kind == "I" else "effort"), other.span))
    if other is not None and other.kind == el.kind:
        help = (f"`{name}` and `{origin}` are rigidly coupled: merge them into one {kind} (add the "
                + ("inertias" if el.kind == "I" else "compliances")
                + ", each referred through the ratio of any transformer between them), or insert a "
                + ("compliance (a shaft stiffness) between them" if el.kind == "I" else
                   "an inertia or a resistance between them"))
    else:
        by = f"`{origin}`" if other is not None else ("the flow source" if el.kind == "I" else "the effort source")
        help = ("its state is not independent: " + ("insert a compliance (e.g. shaft stiffness) between it "
                f"and {by}" if el.kind == "I" else f"insert an inertia or resistance between it and {by}")
                + ", or merge it with its neighbour")
    return error("EC002", f"derivative causality: {kind} `{name}` is a dependent storage element", el.span,
                 notes=notes, help=help)


def _inverted(state: _State, name: str, b: FlatBond) -> Diagnostic:
    el = state.g.elements[name]
    assert el.law is not None  # only an element with a law can need it inverted
    kw, var, _ = el.law
    need = "f" if kw == "e" else "e"
    return error("EC005", f"the law of `{name}` gives {kw} from {var}, but its causality needs {need} from "
                 f"{kw}: the law would have to be inverted", el.span,
                 notes=_origin_notes(state, [b]),
                 help=f"write the law the other way round (`{need} = …` as a function of `{kw}`), or change "
                      "what drives this bond")


def _final_check(state: _State) -> None:
    for name in state.g.elements:
        if name not in state.failed:
            _apply_rule(state, name, None)


def _dedupe(diags: list[Diagnostic]) -> list[Diagnostic]:
    seen, out = set(), []
    for d in diags:
        key = (d.code, d.message)
        if key not in seen:
            seen.add(key)
            out.append(d)
    return out
