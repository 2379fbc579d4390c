"""Dependent storage elements: inertias and compliances rigidly coupled to others, resolved exactly.

Contract: `resolve_dependent(cg, assigns, states)` completes the equations of the storage elements
that causality left in derivative causality (`CausalGraph.dependent`), or raises the `EC002`
diagnostic causality prepared for the first one it cannot resolve. It adds one assignment per
element and returns one note (`NC001`) per group of coupled elements; it adds no state.

An inertia I_d in derivative causality receives its flow f_d from the rest of the graph and must
impose its effort e_d = m_d·df_d/dt; a compliance C_d receives its effort e_d and imposes its flow
f_d = c_d·de_d/dt. Resolution needs the given variable to be an affine function of the states with
constant coefficients (the coupling is rigid: 1- and 0-junctions, TFs and GYs of constant ratio),
f_d = Σ_i k_di·x_i, so that its derivative is Σ_i k_di·ẋ_i, and each state derivative ẋ_i to be
affine in the unknown efforts (flows) with constant coefficients, ẋ_i = Σ_d' a_id'·t_d' + r_i —
which it is when those enter only through junction sums and constant ratios. With M_dd' = m_d·Σ_i
k_di·a_id' and r_d = m_d·Σ_i k_di·r_i the unknowns solve (1 − M)·t = r exactly, at compile time:
each t_d becomes an explicit expression of variables that do not depend on any unknown, so no
algebraic loop is left. For one motor inertia J_m driving a load J_L through a gear of ratio i
(ω_L = ω_m/i) this is the textbook merge: the motor shaft sees J_m + J_L/i², and the load's
torque is J_L·dω_L/dt, both without anyone writing them.

Each element keeps its own bond variables, so the ledger keeps its own stored energy (∫e·f dt, the
change of ½·m·f²) and the losses on its shaft stay where they occur. Not resolved (EC002 kept):
a storage element with a nonlinear law, one whose given variable is a source's value alone (a
capacitor across an ideal voltage source), or a coupling through a modulated ratio or a law.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from bgdsl.compiler.causality import CausalGraph
from bgdsl.compiler.fold import fold_constant
from bgdsl.diagnostics import CompileError, Diagnostic, Note, note
from bgdsl.ir import bondgraph as bg

#: Largest condition number of (1 − M) accepted: beyond it the merged inertia is numerically zero.
MAX_CONDITION = 1e12


class _NotRigid(Exception):
    pass


def _is_constant(e: bg.FExpr) -> bool:
    return not bg.fexpr_refs(e)


def _value(e: bg.FExpr) -> float:
    return float(fold_constant(e))


def _add(a: bg.FExpr | None, b: bg.FExpr | None) -> bg.FExpr | None:
    if a is None:
        return b
    if b is None:
        return a
    return bg.FBin("+", a, b)


def _scale(e: bg.FExpr | None, s: float) -> bg.FExpr | None:
    if e is None or s == 0.0:
        return None
    if s == 1.0:
        return e
    if s == -1.0:
        return bg.FNeg(e)
    return bg.FBin("*", bg.FConst(s), e)


class _Forms:
    """Affine forms of system variables: in the states (`states`), and in the unknowns (`tears`)."""

    def __init__(self, exprs: Mapping[str, bg.FExpr], state_vars: set[str], tears: set[str]):
        self.exprs = exprs
        self.state_vars = state_vars
        self.tears = tears
        self._in_states: dict[str, dict[str, float]] = {}
        self._in_tears: dict[str, tuple[dict[str, float], bg.FExpr | None]] = {}
        self._depends: dict[str, bool] = {}

    # ---- in the states: f = Σ k_i·x_i (+ a constant, whose derivative is 0)
    def in_states(self, e: bg.FExpr) -> tuple[dict[str, float], bool]:
        """(coefficients per state, whether a constant part was present)."""
        if _is_constant(e):
            return {}, True
        if isinstance(e, bg.FSig):
            if e.name in self.state_vars:
                return {e.name: 1.0}, False
            if e.name in self.tears or e.name not in self.exprs:
                raise _NotRigid
            if e.name not in self._in_states:
                self._in_states[e.name] = self.in_states(self.exprs[e.name])[0]
            return dict(self._in_states[e.name]), False
        if isinstance(e, bg.FNeg):
            k, c = self.in_states(e.operand)
            return {v: -x for v, x in k.items()}, c
        if isinstance(e, bg.FBin) and e.op in "+-":
            (ka, ca), (kb, cb) = self.in_states(e.left), self.in_states(e.right)
            s = 1.0 if e.op == "+" else -1.0
            out = dict(ka)
            for v, x in kb.items():
                out[v] = out.get(v, 0.0) + s * x
            return out, ca or cb
        if isinstance(e, bg.FBin) and e.op in "*/":
            if e.op == "*" and _is_constant(e.left):
                k, c = self.in_states(e.right)
                s = _value(e.left)
                return {v: s * x for v, x in k.items()}, c
            if _is_constant(e.right):
                k, c = self.in_states(e.left)
                s = _value(e.right)
                s = s if e.op == "*" else (1.0 / s if s != 0.0 else float("nan"))
                return {v: s * x for v, x in k.items()}, c
        raise _NotRigid

    # ---- in the unknowns: v = Σ a_d·t_d + rest, rest free of unknowns
    def depends(self, var: str) -> bool:
        if var in self.tears:
            return True
        if var not in self._depends:
            self._depends[var] = False  # cycles through states end here
            expr = self.exprs.get(var)
            self._depends[var] = expr is not None and any(
                isinstance(r, bg.FSig) and self.depends(r.name) for r in bg.fexpr_refs(expr))
        return self._depends[var]

    def in_tears(self, e: bg.FExpr) -> tuple[dict[str, float], bg.FExpr | None]:
        if isinstance(e, bg.FSig):
            if e.name in self.tears:
                return {e.name: 1.0}, None
            if not self.depends(e.name):
                return {}, e
            if e.name not in self._in_tears:
                self._in_tears[e.name] = self.in_tears(self.exprs[e.name])
            a, r = self._in_tears[e.name]
            return dict(a), r
        if not any(isinstance(r, bg.FSig) and self.depends(r.name) for r in bg.fexpr_refs(e)):
            return {}, e
        if isinstance(e, bg.FNeg):
            a, r = self.in_tears(e.operand)
            return {v: -x for v, x in a.items()}, _scale(r, -1.0)
        if isinstance(e, bg.FBin) and e.op in "+-":
            (aa, ra), (ab, rb) = self.in_tears(e.left), self.in_tears(e.right)
            s = 1.0 if e.op == "+" else -1.0
            out = dict(aa)
            for v, x in ab.items():
                out[v] = out.get(v, 0.0) + s * x
            return out, _add(ra, _scale(rb, s))
        if isinstance(e, bg.FBin) and e.op in "*/":
            if e.op == "*" and _is_constant(e.left):
                s, (a, r) = _value(e.left), self.in_tears(e.right)
            elif _is_constant(e.right):
                s, (a, r) = _value(e.right), self.in_tears(e.left)
                if e.op == "/":
                    if s == 0.0:
                        raise _NotRigid
                    s = 1.0 / s
            else:
                raise _NotRigid
            return {v: s * x for v, x in a.items()}, _scale(r, s)
        raise _NotRigid


def resolve_dependent(cg: CausalGraph, assigns: dict, states: list,
                      put: Callable[[str, bg.FExpr, str], None]) -> list[Diagnostic]:
    """Add the equation of every dependent storage element (see the module docstring) through `put`
    (target, expression, element); return the notes. Raises CompileError with causality's EC002
    for an element that cannot be resolved."""
    if not cg.dependent:
        return []
    g = cg.graph
    ends = g.bonds_of()
    names = list(cg.dependent)
    unknown, given, gain = {}, {}, {}
    for name in names:
        el, b = g.elements[name], ends[name][0]
        e, f = f"e{b.index}", f"f{b.index}"
        unknown[name], given[name] = (e, f) if el.kind == "I" else (f, e)
        gain[name] = _value(el.value) if el.value is not None and _is_constant(el.value) else None
    forms = _Forms({t: a.expr for t, a in assigns.items()}, {s.var for s in states}, set(unknown.values()))
    state_of = {s.var: s for s in states}
    k_rows: dict[str, dict[str, float]] = {}
    for name in names:
        try:
            if gain[name] is None:
                raise _NotRigid
            k_rows[name], _const = forms.in_states(bg.FSig(given[name]))
            if not k_rows[name]:  # set by a source alone: its derivative is no coupling to resolve
                raise _NotRigid
        except (_NotRigid, ValueError, ZeroDivisionError, OverflowError):
            raise CompileError([cg.dependent[name]]) from None
    index = {name: i for i, name in enumerate(names)}
    n = len(names)
    m = np.zeros((n, n))
    rest: list[bg.FExpr | None] = [None] * n
    derivs: dict[str, tuple[dict[str, float], bg.FExpr | None]] = {}
    for name in names:
        i = index[name]
        gain_i = gain[name]
        assert gain_i is not None  # the loop above refused every name without a constant gain
        try:
            for x, k in k_rows[name].items():
                if x not in derivs:
                    derivs[x] = forms.in_tears(state_of[x].derivative)
                a, r = derivs[x]
                for tear, coef in a.items():
                    d = next(nm for nm in names if unknown[nm] == tear)
                    m[i, index[d]] += gain_i * k * coef
                rest[i] = _add(rest[i], _scale(r, gain_i * k))
        except (_NotRigid, ValueError, ZeroDivisionError, OverflowError):
            raise CompileError([cg.dependent[name]]) from None
    lhs = np.eye(n) - m
    if not np.all(np.isfinite(lhs)) or np.linalg.cond(lhs) > MAX_CONDITION:
        raise CompileError([cg.dependent[names[0]]])
    w = np.linalg.inv(lhs)
    for name in names:
        i = index[name]
        expr: bg.FExpr | None = None
        for j in range(n):
            expr = _add(expr, _scale(rest[j], float(w[i, j])))
        put(unknown[name], expr if expr is not None else bg.FConst(0.0), name)
    return _notes(cg, names, k_rows, gain, state_of)


def _notes(cg: CausalGraph, names: list[str], k_rows, gain, state_of) -> list[Diagnostic]:
    """One note per dependent element: what it is coupled to, and the equivalent storage seen there."""
    g = cg.graph
    out = []
    for name in names:
        el = g.elements[name]
        masters = sorted(state_of[x].element for x in k_rows[name])
        kind = "inertia" if el.kind == "I" else "compliance"
        msg = (f"dependent {kind} `{name}` is rigidly coupled to {', '.join(f'`{m}`' for m in masters)}: "
               "merged into their state exactly (its own energy and power stay in the ledger)")
        notes = [Note(f"`{m}` is declared here", g.elements[m].span) for m in masters if m in g.elements]
        help = None
        if len(masters) == 1:
            ((_x, k),) = k_rows[name].items()
            master = g.elements[masters[0]]
            if master.value is not None and _is_constant(master.value):
                m0 = _value(master.value)
                ratio = k * m0  # given variable of `name` per co-energy of the master
                help = (f"{'inertia' if el.kind == 'I' else 'compliance'} seen at `{masters[0]}`: "
                        f"{m0:.6g} + ({ratio:.6g})² × {gain[name]:.6g} = {m0 + ratio ** 2 * gain[name]:.6g} (SI)")
        if el.initial:
            notes.append(Note(f"its initial {'momentum' if el.kind == 'I' else 'displacement'} is ignored: "
                              f"the state of {masters[0] if masters else 'its neighbour'} sets it", el.span))
        out.append(note("NC001", msg, el.span, notes=notes, help=help))
    return out
