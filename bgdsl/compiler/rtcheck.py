"""Checking of run-time expressions: sources, moduli, laws and signals, before any code exists.

Contract: `check_runtime(body, scope, env, efforts)` returns diagnostics (EU002, EU003, EU005) for
the run-time expressions of one resolved body (the model, or one inline fidelity) and nothing else.
Each expression is walked by the one evaluator of the language (`bgdsl.compiler.expr.evaluate`),
so function names, argument counts and dimension rules are exactly those of constants. The run-time
names carry the dimension their declaration gives them, with value NaN:

  t                              s
  law variable (`f` in R(e = …)) the variable of the element's bond (e, f, q = ∫f dt, p = ∫e dt)
  X.e, X.f, X.p, X.q             the effort / flow of X's bond, its momentum or displacement
  inst.port.e, inst.port.f       the domain of the port
  inst.signal, input NAME        the declared unit of the component's signal
  signal NAME                    the dimension of its own expression (its value when constant)

Where nothing declares a dimension (a bond no observation reaches, a signal without a unit) the
name is `UNKNOWN`, which satisfies every rule. `efforts` None (a body with other errors) makes every
bond unknown. Names that resolve to nothing are left to the resolver (ER001/ER005): here they are
`UNKNOWN` too, so one mistake gives one diagnostic.

The result of an element's expression is checked against its bond as a constant value is: a
dimensionless result is taken to be in the SI unit the bond needs, any other must match
(`Se(e = 1 V)` on a shaft is EU002). A signal defining a component output with a unit must match
that unit, and so must a signal connected to a component input with a unit (a dimensionless signal
is taken to be in that unit, as a bare number is).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from bgdsl.compiler.expr import UNKNOWN, ExprError, Unknown, Value, evaluate, references
from bgdsl.compiler.primitives import PRIMITIVES
from bgdsl.compiler.scope import ParamScope, annotation_dim
from bgdsl.diagnostics import Diagnostic, error
from bgdsl.syntax import ast
from bgdsl.units import DOMAINS, POWER, TIME, Dim, Quantity

Operand = Quantity | Unknown


def _var_dim(var: str, effort: Dim | None) -> Dim | None:
    """The dimension of a bond variable (`e`, `f`, `q`, `p`) given the bond's effort."""
    if effort is None:
        return None
    flow = POWER / effort
    return {"e": effort, "f": flow, "q": flow * TIME, "p": effort * TIME}.get(var)


_ROLE = {"e": "effort", "f": "flow", "q": "displacement", "p": "momentum"}


class _Walker:
    def __init__(self, body, scope: ParamScope, env, efforts: list[Dim | None] | None,
                 at: Mapping[str, list[tuple[int, str]]]):
        self.body = body
        self.scope = scope
        self.env = env
        self.efforts = efforts
        self.at = at
        self.signals: dict[str, Operand] = {}
        self.active: set[str] = set()
        self.diags: list[Diagnostic] = []

    # ---------------------------------------------------------------- names
    def effort(self, element: str, port: int | None = None) -> Dim | None:
        """The effort dimension of an element's bond (`port` 0/1: the bond in / out of a two-port)."""
        if self.efforts is None:
            return None
        ends = self.at.get(element, [])
        if port is not None:
            ends = [e for e in ends if e[1] == ("in", "out")[port]]
        known = [self.efforts[i] for i, _ in ends if self.efforts[i] is not None]
        return known[0] if known else None

    def lookup(self, law: tuple[str, Dim | None] | None) -> Callable[[ast.Ref], Value | Unknown]:
        def run(ref: ast.Ref) -> Value | Unknown:
            head = ref.parts[0]
            if len(ref.parts) == 1:
                if law is not None and head == law[0]:
                    return _nan(law[1])
                if head == "t":
                    return Quantity(math.nan, TIME)
                if head in self.body.signals:
                    return self.signal(head)
                if head in self.env.inputs:
                    return _nan(_declared(self.env.inputs[head]))
                if self.scope.has(head):
                    try:
                        return self.scope.lookup(ref)
                    except ExprError:  # reported at the parameter
                        return UNKNOWN
                return UNKNOWN  # reported by the resolver
            return self.dotted(ref)
        return run

    def dotted(self, ref: ast.Ref) -> Operand:
        head, rest = ref.parts[0], ref.parts[1:]
        el = self.body.elements.get(head)
        if el is None:
            return UNKNOWN
        if el.kind in PRIMITIVES:
            return _nan(_var_dim(rest[0], self.effort(head))) if len(rest) == 1 else UNKNOWN
        ctype = self.env.components.get(el.kind)
        if ctype is None:
            return UNKNOWN
        member = ".".join(rest)
        decl = ctype.outputs.get(member) or ctype.inputs.get(member)
        if decl is not None:
            return _nan(_declared(decl))
        if len(rest) == 2 and rest[0] in ctype.ports and ctype.ports[rest[0]].domain in DOMAINS:
            return _nan(_var_dim(rest[1], DOMAINS[ctype.ports[rest[0]].domain][0]))
        return UNKNOWN

    def signal(self, name: str) -> Operand:
        if name in self.signals:
            return self.signals[name]
        if name in self.active:  # a signal defined through itself: the causality check reports it
            return UNKNOWN
        self.active.add(name)
        try:
            value = self.walk(self.body.signals[name].value, None)
        finally:
            self.active.discard(name)
        self.signals[name] = value
        return value

    # ---------------------------------------------------------------- walking
    def walk(self, expr: ast.Expr, law: tuple[str, Dim | None] | None) -> Operand:
        """The expression's value (NaN at run time) or UNKNOWN; a problem is recorded once."""
        try:
            value = evaluate(expr, self.lookup(law))
        except ExprError as exc:
            self.diags.append(error(exc.code, exc.message, exc.span, help=exc.help))
            return UNKNOWN
        if isinstance(value, str):
            self.diags.append(error("EU005", "a string cannot be used in a run-time expression", expr.span,
                                    help="strings are only for settings such as file names and series codes"))
            return UNKNOWN
        return value

    def expect(self, value: Operand, want: Dim | None, what: str, span) -> None:
        if want is None or isinstance(value, Unknown) or value.dim.is_dimensionless or value.dim == want:
            return
        self.diags.append(error("EU002", f"dimension mismatch: {what} should be {want.in_words()}, but "
                                f"this expression is {value.dim.in_words()}", span,
                                label=f"this is {value.dim.in_words()}",
                                help=f"write it so that it comes out {want.in_words()}"))

    def element(self, name: str, el: ast.Element) -> None:
        spec = PRIMITIVES.get(el.kind)
        if spec is None or spec.n_ports == 0:
            return
        laws = dict(spec.laws)
        effort = self.effort(name)
        for arg in el.args or ():
            if arg.name in laws:
                var = laws[arg.name]
                value = self.walk(arg.value, (var, _var_dim(var, effort)))
                self.expect(value, _var_dim(arg.name, effort),
                            f"the law of `{name}` gives its {_ROLE[arg.name]}, which", arg.value.span)
                continue
            runtime = spec.modulated or (spec.time_varying and arg.name != spec.initial)
            if not runtime or not (arg.name is None or arg.name == spec.linear):
                continue
            value = self.walk(arg.value, None)
            if self.constant_dims_see(arg.value):
                continue  # made of parameters and `t`: bgdsl.compiler.dims checked it against the bond
            self.expect(value, self.modulus_dim(name, el.kind, effort),
                        f"the {'value' if el.kind in ('Se', 'Sf', 'MSe', 'MSf') else 'modulus'} of `{name}`",
                        arg.value.span)

    def constant_dims_see(self, expr: ast.Expr) -> bool:
        """Whether `bgdsl.compiler.dims` takes this value as an observation of its bond (it does for
        expressions of parameters and `t` alone)."""
        for ref in references(expr):
            head = ref.parts[0]
            if ref.parts == ("t",):
                continue
            if len(ref.parts) > 1 or head in self.body.signals or head in self.env.inputs \
                    or not self.scope.has(head):
                return False
        return True

    def modulus_dim(self, name: str, kind: str, effort: Dim | None) -> Dim | None:
        base = kind.removeprefix("M")
        if base == "Se":
            return effort
        if base == "Sf":
            return _var_dim("f", effort)
        if base == "R":
            return None if effort is None else effort * effort / POWER
        e1, e2 = self.effort(name, 0), self.effort(name, 1)
        if e1 is None or e2 is None:
            return None
        return e1 / e2 if base == "TF" else e1 * e2 / POWER  # TF: e1 = n·e2; GY: e1 = r·f2


    def end_dim(self, ref: ast.PortRef, source: bool) -> tuple[Dim | None, bool]:
        """The dimension at one end of a signal connection, and whether that end is a signal at
        all (a bond's ends are not): a source end is a named signal, a component input or an
        instance output; a destination an instance input or a fragment's output."""
        head = ref.parts[0]
        if len(ref.parts) == 1:
            if source and head in self.body.signals:
                value = self.signal(head)
                return (None if isinstance(value, Unknown) else value.dim), True
            decl = (self.env.inputs if source else self.env.outputs).get(head)
            return (_declared(decl) if decl is not None else None), decl is not None
        el = self.body.elements.get(head)
        ctype = self.env.components.get(el.kind) if el is not None else None
        if ctype is None:
            return None, False
        decl = (ctype.outputs if source else ctype.inputs).get(".".join(ref.parts[1:]))
        return (_declared(decl) if decl is not None else None), decl is not None

    def connection(self, conn: ast.Connection) -> None:
        src, src_is_signal = self.end_dim(conn.src, True)
        dst, dst_is_signal = self.end_dim(conn.dst, False)
        if src_is_signal and dst_is_signal and src is not None and dst is not None and src != dst \
                and not src.is_dimensionless:
            self.diags.append(error("EU002", f"dimension mismatch: `{conn.src.dotted}` is in {src}, but "
                                    f"`{conn.dst.dotted}` takes {dst}", conn.span,
                                    help=f"connect a signal in {dst}, or convert it in a `signal` expression"))


def _nan(dim: Dim | None) -> Operand:
    return UNKNOWN if dim is None else Quantity(math.nan, dim)


def _declared(decl: ast.SignalDecl) -> Dim | None:
    if decl.unit is None:
        return None
    try:
        return annotation_dim(decl.unit)
    except ExprError:  # reported with the declaration
        return None


def check_runtime(body, scope: ParamScope, env, efforts: list[Dim | None] | None,
                  at: Mapping[str, list[tuple[int, str]]]) -> list[Diagnostic]:
    """See the module docstring. `at`: per element its bonds (`bgdsl.compiler.dims.body_efforts`)."""
    walker = _Walker(body, scope, env, efforts, at)
    for name, el in body.elements.items():
        walker.element(name, el)
    for name in body.signals:
        value = walker.signal(name)
        decl = env.outputs.get(name)
        if decl is not None:
            walker.expect(value, _declared(decl), f"output `{name}`", body.signals[name].value.span)
    for conn in body.connections:
        walker.connection(conn)
    return walker.diags
