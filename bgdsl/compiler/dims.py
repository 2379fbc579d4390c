"""Dimension inference over bonds: does each element's parameter fit the bond it sits on?

Contract: `check_body_dims(body, scope, env)` returns diagnostics (EU002) and nothing else;
`infer_body_dims(body, scope)` also the inferred effort dimension of every bond (for run-time expressions,
`bgdsl.compiler.rtcheck`).

Every bond b carries an unknown effort dimension E_b (its flow dimension is W/E_b, since effort ×
flow is power). Junctions give all their bonds one E; TF(n) gives E_1 = [n]·E_2; GY(r) gives
E_1 = [r]·W/E_2. So within a connected group every E_b = c_b·R^(s_b), s_b = ±1, for one unknown R.
Observations fix E on a bond: a component port of known domain (rotational: N·m, …), and the
linear parameter of an element when it has a unit:
    Se: E = [e]    Sf: E = W/[f]    R: E = ([r]·W)^½    C: E = (W·T/[c])^½    I: E = ([m]·W/T)^½
The first observation of a group (domain ports first) fixes R; every other observation must agree,
else a dimension mismatch names the element, what its bond wants and what it was given. A number
written without a unit is taken to be in the SI unit the bond needs (no information either way).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections import defaultdict, deque
from dataclasses import dataclass
from fractions import Fraction

from bgdsl.compiler.expr import ExprError, evaluate
from bgdsl.compiler.primitives import PRIMITIVES
from bgdsl.diagnostics import Diagnostic, Note, error
from bgdsl.source import Span
from bgdsl.syntax import ast
from bgdsl.units import DOMAINS, POWER, TIME, Dim, Quantity, element_param_dims

_HALF = Fraction(1, 2)
#: The dimensionless Dim that junctions relate their bonds with. `_scaled` compares it by
#: identity: Dim arithmetic on Fraction exponents is slow (docs/performance.md), and a model of 10,000
#: elements would otherwise spend most of its checking time multiplying by one.
_ONE = Dim()


class _Skip(Exception):
    """An expression whose dimension cannot be known before run time (signals)."""


@dataclass(frozen=True)
class _Obs:
    bond: int
    effort: Dim
    what: str  # "port `gear.a` (rotational)" / "`K`"
    span: Span
    element: ast.Element | None = None
    given: Dim | None = None
    arg: str | None = None  # which argument gave it ("param", "q0", "p0")


def const_dim(expr: ast.Expr, scope, dimensionless_too: bool = False) -> Dim | None:
    """The dimension of an expression known before run time (parameters, `t`), else None.
    Dimensionless results count as "no information" unless `dimensionless_too`."""
    def lookup(ref: ast.Ref):
        if ref.parts == ("t",):
            return Quantity(math.nan, TIME)
        if len(ref.parts) == 1 and scope.has(ref.parts[0]):
            return scope.lookup(ref)
        raise _Skip
    try:
        value = evaluate(expr, lookup)
    except (_Skip, ExprError):
        return None
    if isinstance(value, str) or (value.dim.is_dimensionless and not dimensionless_too):
        return None
    return value.dim


@functools.lru_cache(maxsize=1024)
def _effort_from(kind: str, arg: str, d: Dim) -> Dim | None:
    # Cached: a model has few distinct (kind, dimension) pairs but one call per element.
    w = POWER
    if arg == "param":
        return {"Se": lambda: d, "MSe": lambda: d, "Sf": lambda: w / d, "MSf": lambda: w / d,
                "R": lambda: (d * w) ** _HALF, "MR": lambda: (d * w) ** _HALF,
                "C": lambda: (w * TIME / d) ** _HALF, "I": lambda: (d * w / TIME) ** _HALF
                }.get(kind, lambda: None)()
    if arg == "q0":
        return w * TIME / d
    if arg == "p0":
        return d / TIME
    return None


def check_body_dims(body, scope, env) -> list[Diagnostic]:
    """The mismatches between the bonds' inferred dimensions and the elements' values."""
    return infer_body_dims(body, scope)[0]


def infer_body_dims(body, scope) -> tuple[list[Diagnostic], dict[str, list[tuple[int, str]]],
                                          list[Dim | None]]:
    """The mismatches; per element, its bonds `(index, "in"|"out")` (seen from the element); per
    bond, its effort dimension where an observation fixes it (the first of a group wins)."""
    at, adj, obs = body_relations(body, scope)
    diags, efforts = solve(len(body.bonds), adj, obs)
    return diags, at, efforts


def body_relations(body, scope):
    """The bonds at each element, the relations between bonds' efforts and the observations."""
    bonds = body.bonds
    at: dict[str, list[tuple[int, str]]] = defaultdict(list)  # element → [(bond, "in"|"out")]
    obs: list[_Obs] = []
    for i, (_conn, a, b) in enumerate(bonds):
        for end, direction in ((a, "out"), (b, "in")):
            if end.kind == "element":
                at[end.name].append((i, direction))
            elif end.domain in DOMAINS:
                label = end.name if end.member is None else f"{end.name}.{end.member}"
                obs.append(_Obs(i, DOMAINS[end.domain][0], f"port `{label}` ({end.domain})", end.span))
    # relations: adjacency bond → [(other, c, s)] meaning E_other = c · E_this^s
    adj: dict[int, list[tuple[int, Dim, int]]] = defaultdict(list)
    one = _ONE

    def relate(x: int, y: int, c: Dim, s: int) -> None:
        # E_y = c·E_x^s  ⇔  E_x = (c^-s ... ) : for s=+1, E_x = E_y / c; for s=-1, E_x = c / E_y
        adj[x].append((y, c, s))
        adj[y].append((x, (c if c is _ONE else c ** -1) if s == 1 else c, s))

    for name, el in body.elements.items():
        spec = PRIMITIVES.get(el.kind)
        ends = at.get(name, [])
        if spec is None or not ends:
            continue
        if spec.n_ports == 0:
            for (x, _), (y, _) in itertools.pairwise(ends):
                relate(x, y, one, 1)
            continue
        args = el.args or ()
        if spec.n_ports == 2:
            ins = [i for i, d in ends if d == "in"]
            outs = [i for i, d in ends if d == "out"]
            positional = [a for a in args if a.name is None] or [a for a in args if a.name == spec.linear]
            if len(ins) != 1 or len(outs) != 1 or len(positional) != 1:
                continue
            d = const_dim(positional[0].value, scope) or one
            if const_dim(positional[0].value, scope) is None and _has_signals(positional[0].value):
                continue
            if el.kind in ("TF", "MTF"):
                relate(outs[0], ins[0], d, 1)  # E_1 = n·E_2
            else:
                relate(outs[0], ins[0], d * POWER, -1)  # E_1 = r·W/E_2
            continue
        if len(ends) != 1:
            continue
        bond = ends[0][0]
        for a in args:
            key = "param" if a.name is None or a.name == spec.linear else a.name
            if key not in ("param", "q0", "p0"):
                continue
            d = const_dim(a.value, scope)
            if d is None:
                continue
            effort = _effort_from(el.kind, key, d)
            if effort is not None:
                obs.append(_Obs(bond, effort, f"`{name}`", a.span, el, d, key))
    return at, adj, obs


def _has_signals(expr: ast.Expr) -> bool:
    from bgdsl.compiler.expr import references

    return any(len(r.parts) > 1 for r in references(expr))


def solve(n: int, adj, obs: list[_Obs]) -> tuple[list[Diagnostic], list[Dim | None]]:
    """Propagate the observations over the groups of related bonds. Returns the mismatches and,
    per bond, its effort dimension (None where no observation reaches it)."""
    by_bond: dict[int, list[_Obs]] = defaultdict(list)
    for o in obs:
        by_bond[o.bond].append(o)
    group_of = [-1] * n
    rel: list[tuple[Dim, int]] = [(_ONE, 1)] * n  # E_b = c·R^s
    out: list[Diagnostic] = []
    efforts: list[Dim | None] = [None] * n
    for start in range(n):
        if group_of[start] != -1:
            continue
        members = [start]
        group_of[start] = start
        rel[start] = (_ONE, 1)
        queue = deque([start])
        while queue:
            x = queue.popleft()
            cx, sx = rel[x]
            for y, c, s in adj[x]:
                # E_y = c·E_x^s = c·(cx·R^sx)^s
                cy, sy = _scaled(c, cx, s), sx * s
                if group_of[y] == -1:
                    group_of[y] = start
                    rel[y] = (cy, sy)
                    members.append(y)
                    queue.append(y)
        group_obs = sorted((o for m in members for o in by_bond.get(m, ())),
                           key=lambda o: (o.element is not None, o.span.start))
        if not group_obs:
            continue
        first = group_obs[0]
        c0, s0 = rel[first.bond]
        root = (first.effort / c0) ** s0  # R^s0 = E/c0 → R = (E/c0)^s0 since s0 = ±1
        for m in members:
            c, s = rel[m]
            efforts[m] = _scaled(c, root, s)
        for o in group_obs[1:]:
            c, s = rel[o.bond]
            expected = _scaled(c, root, s)
            if expected != o.effort:
                out.append(_mismatch(o, expected, first))
    return out, efforts


def _scaled(c: Dim, base: Dim, s: int) -> Dim:
    """c·base^s. Junction bonds (c = `_ONE`, s = 1) need no arithmetic; the rest is cached, since
    a body has few distinct dimensions but many bonds."""
    if s == 1 and c is _ONE:
        return base
    return _scaled_cached(c, base, s)


@functools.lru_cache(maxsize=4096)
def _scaled_cached(c: Dim, base: Dim, s: int) -> Dim:
    return c * base ** s


def _mismatch(o: _Obs, effort: Dim, first: _Obs) -> Diagnostic:
    flow = POWER / effort
    note = Note(f"the bond's effort is {effort} and its flow {flow}, set by {first.what}", first.span)
    if o.element is None:
        return error("EU002", f"dimension mismatch: {o.what} has effort {o.effort}, but the bonds it "
                     f"is joined to carry effort {effort}", o.span, notes=[note],
                     help="join different domains through a TF or GY")
    wanted = element_param_dims(o.element.kind.lstrip("M") if o.element.kind in ("MSe", "MSf", "MR")
                                else o.element.kind, effort, flow)
    want = wanted.get(o.arg or "param")
    role = {"param": {"C": "compliance", "I": "inertance", "R": "resistance", "Se": "effort",
                      "Sf": "flow"}.get(o.element.kind.lstrip("M"), "parameter"),
            "q0": "initial displacement q0", "p0": "initial momentum p0"}[o.arg or "param"]
    return error("EU002", f"dimension mismatch: the {role} of {o.what} should be {_words(want)}, "
                 f"but is {_words(o.given)}", o.span, label=f"this is {_words(o.given)}", notes=[note],
                 help=f"write it in {want}" + (" (a compliance is 1/stiffness)" if role == "compliance" else ""))


def _words(dim: Dim | None) -> str:
    """"in N*m", or "dimensionless" (Dim.in_words), for a dimension that may be unknown."""
    return dim.in_words() if dim is not None else "of an unknown dimension"
