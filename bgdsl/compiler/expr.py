"""Safe evaluation and dimension checking of .bg expressions (no Python `eval`, ever).

Contract: `evaluate(expr, lookup)` walks the AST of an expression and returns a `Quantity` (SI value
and dimension) or a `str`. Names are resolved only through `lookup`, which the caller provides
for the scope at hand (parameters; plus `t`, signals and element variables where those are
allowed). Quantities whose value is only known at run time (time, states, signals) are passed in
with value NaN: the same walk then checks dimensions without inventing values. Every problem is an
`ExprError` carrying a diagnostic code and the span of the offending sub-expression.

Function rules (x, y quantities; "same" = all arguments must share one dimension):
  sin cos tan asin acos atan sinh cosh tanh exp log log10 : dimensionless → dimensionless
  sqrt(x) : dim^(1/2);  abs(x), sign(x)·, floor, ceil : same dim (sign → dimensionless)
  min, max (≥ 1 args), hypot : same → same;  atan2(y, x) : same → dimensionless
  x ^ y : y dimensionless; a dimensioned x needs a constant y.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

from bgdsl.compiler.units import DIMENSIONLESS, Dim, DimensionError, Quantity, UnitError, parse_unit
from bgdsl.source import Span
from bgdsl.syntax import ast

Value = Quantity | str


class ExprError(Exception):
    """An expression problem: `code` (EU…/ER…), message, where, and a help line."""

    def __init__(self, code: str, message: str, span: Span | None, help: str | None = None,
                 cycle: frozenset[str] = frozenset()):
        super().__init__(message)
        self.code = code
        self.message = message
        self.span = span
        self.help = help
        #: For EU004: the parameters on the cycle (whose message depends on where it was entered).
        self.cycle = cycle


@dataclass(frozen=True)
class FunctionSpec:
    """A math function of the language: arity bounds, dimension rule and the scalar implementation
    (also the name the code generator emits)."""

    min_args: int
    max_args: int
    rule: str  # "dimensionless" | "sqrt" | "same" | "sign" | "atan2"
    impl: Callable[..., float]
    py: str


def _sign(x: float) -> float:
    return (x > 0) - (x < 0) if not math.isnan(x) else math.nan


FUNCTIONS: dict[str, FunctionSpec] = {
    **{name: FunctionSpec(1, 1, "dimensionless", getattr(math, name), f"math.{name}")
       for name in ("sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "log",
                    "log10")},
    "sqrt": FunctionSpec(1, 1, "sqrt", math.sqrt, "math.sqrt"),
    "abs": FunctionSpec(1, 1, "same", abs, "abs"),
    "floor": FunctionSpec(1, 1, "same", lambda x: float(math.floor(x)) if math.isfinite(x) else x,
                          "math.floor"),
    "ceil": FunctionSpec(1, 1, "same", lambda x: float(math.ceil(x)) if math.isfinite(x) else x,
                         "math.ceil"),
    "sign": FunctionSpec(1, 1, "sign", _sign, "_sign"),
    # Called with the arguments spread (`impl(*values)`); Python's min/max of a single number would
    # try to iterate it, so they take the arguments as one tuple.
    "min": FunctionSpec(1, 16, "same", lambda *xs: min(xs), "min"),
    "max": FunctionSpec(1, 16, "same", lambda *xs: max(xs), "max"),
    "hypot": FunctionSpec(2, 2, "same", math.hypot, "math.hypot"),
    "atan2": FunctionSpec(2, 2, "atan2", math.atan2, "math.atan2"),
}

#: Named constants of the language (dimensionless).
CONSTANTS: dict[str, float] = {"pi": math.pi}


def literal(node: ast.Number) -> Quantity:
    """A number with its unit converted to SI (offset units such as degC included)."""
    if node.unit is None:
        return Quantity(node.value, DIMENSIONLESS)
    try:
        factor, dim, offset = parse_unit(node.unit)
    except UnitError as exc:
        raise ExprError("EU001", exc.message, _unit_span(node), exc.hint) from None
    return Quantity(node.value * factor + offset, dim)


def _unit_span(node: ast.Number) -> Span:
    """The unit part of a literal (`kgg` in `2 kgg`): a unit error points there, not at the number.
    The unit is the tail of the literal's token (see `AstBuilder._number`)."""
    span = node.span
    if node.unit and span.text.endswith(node.unit):
        return Span(span.source, span.end - len(node.unit), span.end)
    return span


def _number(v: Value, span: Span, what: str) -> Quantity:
    if isinstance(v, str):
        raise ExprError("EU005", f"a string cannot be used in {what}", span,
                        help="strings are only for settings such as file names and series codes")
    return v


def evaluate(expr: ast.Expr, lookup: Callable[[ast.Ref], Value]) -> Value:
    """Evaluate `expr`; names go through `lookup` (which raises ExprError for unknown names)."""
    if isinstance(expr, ast.Number):
        return literal(expr)
    if isinstance(expr, ast.String):
        return expr.value
    if isinstance(expr, ast.Ref):
        if len(expr.parts) == 1 and expr.parts[0] in CONSTANTS:
            return Quantity(CONSTANTS[expr.parts[0]], DIMENSIONLESS)
        return lookup(expr)
    if isinstance(expr, ast.Neg):
        return -_number(evaluate(expr.operand, lookup), expr.span, "arithmetic")
    if isinstance(expr, ast.BinOp):
        return _binop(expr, lookup)
    if isinstance(expr, ast.Call):
        return _call(expr, lookup)
    raise ExprError("EU003", f"cannot evaluate {type(expr).__name__}", getattr(expr, "span", None))


def _binop(expr: ast.BinOp, lookup: Callable[[ast.Ref], Value]) -> Quantity:
    left = _number(evaluate(expr.left, lookup), expr.left.span, "arithmetic")
    right = _number(evaluate(expr.right, lookup), expr.right.span, "arithmetic")
    op = expr.op
    try:
        if op == "+":
            return left + right
        if op == "-":
            return left - right
        # `*` and `/` as Quantity.__mul__/__truediv__ compute them, with the dimension cached
        if op == "*":
            return Quantity(left.value * right.value, _dim_product(left.dim, right.dim, 1))
        if op == "/":
            if right.value == 0.0:
                raise ExprError("EU003", "division by zero", expr.right.span,
                                help="check the value of the divisor")
            return Quantity(left.value / right.value, _dim_product(left.dim, right.dim, -1))
        if not right.dim.is_dimensionless:
            raise ExprError("EU002", f"an exponent must be dimensionless, this one is {right.dim}",
                            expr.right.span)
        if not left.dim.is_dimensionless and math.isnan(right.value):
            raise ExprError("EU005", "a quantity with a unit can only be raised to a constant power",
                            expr.right.span)
        return left ** right.value
    except DimensionError as exc:
        raise ExprError("EU002", f"dimension mismatch: {exc}", expr.span,
                        help="both sides of + and - need the same dimension") from None
    except (OverflowError, ZeroDivisionError, ValueError) as exc:
        raise ExprError("EU003", f"invalid arithmetic: {exc}", expr.span) from None


@functools.lru_cache(maxsize=1024)
def _dim_product(a: Dim, b: Dim, sign: int) -> Dim:
    """a·b (sign 1) or a/b (sign -1). Cached: Dim arithmetic on Fraction exponents is slow,
    and a model evaluates the same few products (`1/k`, `b_c*2`) once or twice per element."""
    return a * b if sign == 1 else a / b


def _call(expr: ast.Call, lookup: Callable[[ast.Ref], Value]) -> Quantity:
    spec = FUNCTIONS.get(expr.func)
    if spec is None:
        from bgdsl.compiler.names import did_you_mean

        raise ExprError("EU003", f"unknown function `{expr.func}`", expr.func_span,
                        help=did_you_mean(expr.func, FUNCTIONS) or
                        f"the functions are {', '.join(sorted(FUNCTIONS))}")
    for arg in expr.args:
        if arg.name is not None:
            raise ExprError("EU003", f"`{expr.func}` takes no named arguments", arg.span)
    n = len(expr.args)
    if not spec.min_args <= n <= spec.max_args:
        want = (str(spec.min_args) if spec.min_args == spec.max_args
                else f"{spec.min_args} to {spec.max_args}")
        raise ExprError("EU003", f"`{expr.func}` takes {want} argument{'s' if want != '1' else ''}, "
                        f"got {n}", expr.span)
    args = [_number(evaluate(a.value, lookup), a.span, f"`{expr.func}`") for a in expr.args]
    dims = {a.dim for a in args}
    if spec.rule in ("dimensionless",) and not args[0].dim.is_dimensionless:
        raise ExprError("EU002", f"`{expr.func}` needs a dimensionless argument, this one is {args[0].dim}",
                        expr.args[0].span, help="divide by a reference value, e.g. `sin(omega*t)`")
    if spec.rule in ("same", "atan2") and len(dims) > 1:
        raise ExprError("EU002", f"the arguments of `{expr.func}` must have one dimension, got "
                        + ", ".join(sorted(str(d) for d in dims)), expr.span)
    values = [a.value for a in args]
    try:
        value = spec.impl(*values) if not any(math.isnan(v) for v in values) else math.nan
    except (ValueError, OverflowError, ZeroDivisionError) as exc:
        raise ExprError("EU003", f"`{expr.func}` is not defined here ({exc})", expr.span) from None
    if isinstance(value, float) and math.isinf(value):
        raise ExprError("EU003", f"`{expr.func}` overflows", expr.span)
    if spec.rule == "sqrt":
        return Quantity(value, args[0].dim ** 0.5)
    if spec.rule in ("same",):
        return Quantity(float(value), args[0].dim)
    return Quantity(float(value), DIMENSIONLESS)


def references(expr: ast.Expr) -> list[ast.Ref]:
    """Every name an expression refers to, in source order (constants excluded)."""
    out: list[ast.Ref] = []
    stack: list[ast.Expr] = [expr]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Ref):
            if not (len(node.parts) == 1 and node.parts[0] in CONSTANTS):
                out.append(node)
        elif isinstance(node, ast.BinOp):
            stack.extend((node.right, node.left))
        elif isinstance(node, ast.Neg):
            stack.append(node.operand)
        elif isinstance(node, ast.Call):
            stack.extend(a.value for a in reversed(node.args))
    return out
