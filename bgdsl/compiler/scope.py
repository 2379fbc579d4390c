"""Parameter scopes and their evaluation.

Contract: a `ParamScope` maps parameter names to their declarations (in any order: a parameter
may use one declared below it) and evaluates them on demand, once each, detecting cycles (EU004).
A scope may have a parent (component parameters → the parameters of the library that defines the
component); lookups fall back to it. `overrides` replace a parameter's expression (a variant's
`set`, or an instance's argument) while `base` keeps access to the declared value, so that
`set wheel_J = 0.8 * wheel_J` means 0.8 times the declared value. Parameters are constants: they
cannot use `t`, signals or element variables (EU005).
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from dataclasses import dataclass, field

from bgdsl.compiler.expr import ExprError, Value, annotation_dim, evaluate, references
from bgdsl.names import did_you_mean
from bgdsl.syntax import ast
from bgdsl.units import Quantity


@dataclass(frozen=True)
class Override:
    """A replacement expression for a parameter, evaluated in `scope` (None: the overridden scope
    itself, with the parameter's own name meaning its base value)."""

    expr: ast.Expr
    scope: ParamScope | None = None
    values: Mapping[str, Value] | None = None  # precomputed value, when already known


@dataclass
class ParamScope:
    params: Mapping[str, ast.Param]
    parent: ParamScope | None = None
    overrides: Mapping[str, Override] = field(default_factory=dict)
    what: str = "parameter"
    _values: dict[str, Value] = field(default_factory=dict, repr=False)
    _base: dict[str, Value] = field(default_factory=dict, repr=False)
    _active: list[str] = field(default_factory=list, repr=False)
    _errors: dict[str, ExprError] = field(default_factory=dict, repr=False)
    _warming: bool = field(default=False, repr=False)
    _deps: dict[str, list[str]] = field(default_factory=dict, repr=False)

    def names(self) -> list[str]:
        out = list(self.params)
        if self.parent is not None:
            out += [n for n in self.parent.names() if n not in self.params]
        return out

    def has(self, name: str) -> bool:
        return name in self.params or (self.parent is not None and self.parent.has(name))

    def lookup(self, ref: ast.Ref) -> Value:
        """Resolve a reference for a constant expression (parameters only)."""
        name = ref.parts[0]
        if len(ref.parts) > 1:
            raise ExprError("EU005", f"`{ref.dotted}` is not a parameter; parameters are constants",
                            ref.span, help="element variables and signals can be used in `signal` "
                                           "declarations and modulated elements")
        if name == "t":
            raise ExprError("EU005", "time `t` cannot be used in a parameter", ref.span,
                            help="use `t` in a source (Se/Sf), a modulated element or a `signal`")
        return self.value(name, ref)

    def value(self, name: str, ref: ast.Ref | None = None) -> Value:
        if name in self._values:
            return self._values[name]
        if name in self._errors:
            raise self._errors[name].with_traceback(None)  # a fresh traceback, not one grown per raise
        if name not in self.params:
            if self.parent is not None and self.parent.has(name):
                return self.parent.value(name, ref)
            span = ref.span if ref is not None else None
            raise ExprError("ER001", f"undefined name `{name}`", span,
                            help=did_you_mean(name, self.names()) or f"declare it: `param {name} = …`")
        if name in self._active:
            members = self._active[self._active.index(name):]
            # Evaluated afresh, any member would walk the same cycle and stop at itself (everything
            # evaluated on the way before it succeeded, and is cached), with the cycle read from
            # it: remember each member's error now instead of walking the cycle once per member.
            for k, member in enumerate(members):
                chain = " → ".join([*members[k:], *members[:k], member])
                self._errors[member] = ExprError(
                    "EU004", f"parameter `{member}` is defined in terms of itself ({chain})",
                    self.params[member].name_span,
                    help="give one of them a value that does not depend on the others", cycle=frozenset(members))
            raise self._errors[name]
        if not self._active and not self._warming:
            self._dependencies_first(name)
        self._active.append(name)
        try:
            override = self.overrides.get(name)
            result = self._evaluate_override(name, override) if override is not None else self.base_value(name)
        except ExprError as exc:
            # A failure is remembered like a value, so that a long chain of parameters depending on
            # a broken one does not evaluate it again and again (the members of a cycle have their
            # own EU004 already).
            if name not in exc.cycle:
                self._errors[name] = exc
            raise
        except RecursionError:
            if len(self._active) > 1:  # let it unwind to the outermost parameter, then report it once
                raise
            too_deep = _TooDeep("EU003", f"parameter `{name}` depends on a chain of parameters too deep to "
                                "evaluate", self.params[name].name_span,
                                help="shorten the chain of parameters defined in terms of each other")
            self._errors[name] = too_deep
            raise too_deep from None
        finally:
            self._active.pop()
        self._values[name] = result
        return result

    def _dependencies(self, name: str) -> list[str]:
        """The parameters of this scope that evaluating `name` refers to (memoised: fixed per scope)."""
        if name in self._deps:
            return self._deps[name]
        override = self.overrides.get(name)
        exprs = [] if override is not None and override.values is not None else [self.params[name].value]
        if override is not None and override.values is None and (override.scope is None or override.scope is self):
            exprs.insert(0, override.expr)  # evaluated first; the declared value is checked against it
        deps = [r.parts[0] for e in exprs if e is not None for r in references(e)
                if len(r.parts) == 1 and r.parts[0] in self.params and r.parts[0] != name]
        self._deps[name] = deps
        return deps

    def _dependencies_first(self, name: str) -> None:
        """Evaluate what `name` depends on in this scope, deepest first (an iterative walk), so that
        `value(name)` finds it computed: its recursion then stays shallow however long a chain of
        parameters is (`p0 = p1`, `p1 = p2`, …; generated models have hundreds). Parameters that
        reach a cycle are left out (the evaluation of `name` finds the cycle and names it from where
        it is entered), and errors are not reported here: the evaluation of `name` reports them
        where they belong."""
        order: list[str] = []
        on_path, done, cyclic = {name}, set(), set()
        stack = [(name, iter(self._dependencies(name)))]
        while stack:
            node, deps = stack[-1]
            dep = next(deps, None)
            if dep is None:
                stack.pop()
                on_path.discard(node)
                done.add(node)
                order.append(node)
                if node in cyclic and stack:
                    cyclic.add(stack[-1][0])  # whoever depends on a cycle reaches it too
            elif dep in self._values or dep in self._errors:
                continue
            elif dep in on_path or (dep in done and dep in cyclic):
                cyclic.add(node)
            elif dep not in done:
                on_path.add(dep)
                stack.append((dep, iter(self._dependencies(dep))))
        self._warming = True
        try:
            for dep in order[:-1]:
                if dep in cyclic:
                    continue
                with contextlib.suppress(ExprError):
                    self.value(dep)
        finally:
            self._warming = False

    def base_value(self, name: str) -> Value:
        """The declared value of a parameter of this scope, ignoring overrides."""
        if name in self._base:
            return self._base[name]
        decl = self.params[name]
        if decl.value is None:
            raise ExprError("ER011", f"parameter `{name}` has no value", decl.name_span,
                            help=f"give it one: `param {name} = …`")
        value = evaluate(decl.value, self._base_lookup(name))
        check_annotation(decl, value)
        self._base[name] = value
        return value

    def _base_lookup(self, own: str):
        def lookup(ref: ast.Ref) -> Value:
            return self.lookup(ref)
        return lookup

    def _evaluate_override(self, name: str, override: Override) -> Value:
        if override.values is not None:
            return override.values[name]
        if override.scope is not None and override.scope is not self:
            value = evaluate(override.expr, override.scope.lookup)
        else:
            def lookup(ref: ast.Ref) -> Value:
                if ref.parts == (name,):
                    return self.base_value(name) if name in self.params else self.lookup(ref)
                return self.lookup(ref)
            value = evaluate(override.expr, lookup)
        decl = self.params.get(name)
        if decl is not None:
            check_annotation(decl, value, override.expr)
            if decl.value is not None:
                base = self.base_value(name)
                _same_kind(name, base, value, override.expr)
        return value

    def evaluate(self, expr: ast.Expr) -> Value:
        return evaluate(expr, self.lookup)


class _TooDeep(ExprError):
    """A chain of parameters (or a cycle around many of them) deeper than Python's recursion."""


def _same_kind(name: str, base: Value, value: Value, expr: ast.Expr) -> None:
    if isinstance(base, str) != isinstance(value, str):
        raise ExprError("EU005", f"`{name}` is a {'string' if isinstance(base, str) else 'number'}; "
                        f"the new value is not", getattr(expr, "span", None))
    if isinstance(base, Quantity) and isinstance(value, Quantity) and base.dim != value.dim:
        raise ExprError("EU002", f"dimension mismatch: `{name}` is declared {base.dim.in_words()}, the "
                        f"new value is {value.dim.in_words()}", getattr(expr, "span", None),
                        help="a new value keeps the dimension of the declared one")


def check_annotation(decl: ast.Param | ast.SignalDecl, value: Value, expr: ast.Expr | None = None) -> None:
    """A value against its declared unit (`param eta : 1 = 0.99`)."""
    if decl.unit is None:
        return
    want = annotation_dim(decl.unit)
    span = getattr(expr if expr is not None else (decl.value if isinstance(decl, ast.Param) else
                                                  decl.default), "span", None)
    if isinstance(value, str):
        raise ExprError("EU005", f"`{decl.name}` is declared in {decl.unit.text}; a string is not a quantity",
                        span)
    if value.dim != want:
        unit = decl.unit.text
        declared = (f"dimensionless (`{unit}`)" if want.is_dimensionless else
                    f"in `{unit}`" + ("" if unit == str(want) else f" ({want})"))
        raise ExprError("EU002", f"dimension mismatch: `{decl.name}` is declared {declared}, the value is "
                        f"{value.dim.in_words()}", span,
                        help="write a plain number" if want.is_dimensionless
                        else f"write the value with a unit of {want}")


__all__ = ["Override", "ParamScope", "annotation_dim", "check_annotation"]
