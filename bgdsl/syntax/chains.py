"""Long chains of `+ -` or `* /` as balanced trees, so that a flat sum of thousands of terms is
not a tree thousands of levels deep.

Contract: `Chains.binop(left, op, right, span)` is called by the AST builder for every reduction of
`sum ADDOP product` and `product MULOP unary` (left-associative, as the parser reduces them) and
returns the node for it, together with the node's depth. A chain of fewer than `BALANCE_FROM`
operands is returned exactly as written (`((a + b) + c) + …`), so ordinary expressions evaluate
in the order written, bit for bit. A longer chain is returned as a tree of depth about log2 of its
length, with the same value in exact arithmetic:

  X + (a + b) = (X + a) + b        X - (a - b) = (X - a) + b        X - (a + b) = (X - a) - b
  X * (a * b) = (X * a) * b        X * (a / b) = (X * a) / b        X / (a * b) = (X / a) / b

`X / (a / b)` for `(X / a) * b` is not used (b = 0 would divide by zero where the chain as written
does not), so a chain alternating `/` and `*` stays deeper; so does `a ^ b ^ c` (rarely long).
In floating point a regrouped sum may differ from the chain as written in the last bits.

Depths are those of the syntax tree (a leaf is 1): the builder refuses an expression deeper than
the later, recursive stages can walk.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from bgdsl.source import Span
from bgdsl.syntax import ast

#: Chains with fewer operands than this keep the shape they were written in.
BALANCE_FROM = 16

_FAMILY = {"+": "add", "-": "add", "*": "mul", "/": "mul"}
_FLIP: dict[str, ast.ArithOp] = {"+": "-", "-": "+", "*": "/", "/": "*"}


@dataclass
class _Part:
    """A group of consecutive operands, joined to what precedes it by `join` (None: the first)."""

    join: ast.ArithOp | None
    node: ast.Expr
    count: int
    depth: int


@dataclass
class _Chain:
    family: str
    parts: list[_Part] = field(default_factory=list)
    length: int = 0
    node: ast.Expr | None = None  # the tree returned last (the chain continues only from it)
    depth: int = 0


def _merged_join(first: ast.ArithOp | None, second: ast.ArithOp, family: str) -> ast.ArithOp | None:
    """The operator inside the group `(A second B)` joined by `first`; None if no group is exact."""
    if first in (None, "+", "*"):
        return second
    if family == "add":
        return _FLIP[second]  # X - (A ∓ B) = X - A ± B
    return "*" if second == "/" else None  # X / (A * B) = X / A / B; never X / (A / B)


class Chains:
    """The chains of one parse (keyed by the node last returned for each)."""

    def __init__(self) -> None:
        self._by_node: dict[int, _Chain] = {}

    def depth(self, expr: ast.Expr) -> int:
        """The depth of an expression tree (iterative; chains built here are known already)."""
        best = 0
        stack: list[tuple[ast.Expr, int]] = [(expr, 1)]
        while stack:
            node, level = stack.pop()
            chain = self._by_node.get(id(node))
            if chain is not None and chain.node is node:
                best = max(best, level - 1 + chain.depth)
                continue
            best = max(best, level)
            if isinstance(node, ast.BinOp):
                stack += [(node.left, level + 1), (node.right, level + 1)]
            elif isinstance(node, ast.Neg):
                stack.append((node.operand, level + 1))
            elif isinstance(node, ast.Call):
                stack += [(a.value, level + 1) for a in node.args]
        return best

    def binop(self, left: ast.Expr, op: ast.ArithOp, right: ast.Expr, span: Span) -> tuple[ast.Expr, int]:
        family = _FAMILY.get(op)
        plain = ast.BinOp(op, left, right, span)
        if family is None:
            return plain, 1 + max(self.depth(left), self.depth(right))
        chain = self._by_node.get(id(left))
        if chain is None or chain.node is not left or chain.family != family:
            left_depth = self.depth(left)
            chain = _Chain(family, [_Part(None, left, 1, left_depth)], 1, left, left_depth)
        else:  # continued: the old node is an intermediate result no one else holds
            del self._by_node[id(left)]
        right_depth = self.depth(right)
        chain.parts.append(_Part(op, right, 1, right_depth))
        chain.length += 1
        self._merge(chain.parts, family)
        node: ast.Expr
        if chain.length < BALANCE_FROM:
            node, chain.depth = plain, 1 + max(chain.depth, right_depth)
        else:
            node, chain.depth = self._fold(chain.parts, span)
        chain.node = node
        self._by_node[id(node)] = chain
        return node, chain.depth

    @staticmethod
    def _merge(parts: list[_Part], family: str) -> None:
        """Join the last two groups while they are equally large (a binary counter)."""
        while len(parts) >= 2 and parts[-1].count == parts[-2].count:
            a, b = parts[-2], parts[-1]
            assert b.join is not None  # only the first part has no join
            join = _merged_join(a.join, b.join, family)
            if join is None:
                return
            span = Span(a.node.span.source, a.node.span.start, b.node.span.end)
            parts[-2:] = [_Part(a.join, ast.BinOp(join, a.node, b.node, span), a.count + b.count,
                                1 + max(a.depth, b.depth))]

    @staticmethod
    def _fold(parts: list[_Part], span: Span) -> tuple[ast.Expr, int]:
        """The groups joined left to right; the last node takes the whole chain's span."""
        node, depth = parts[0].node, parts[0].depth
        for k, part in enumerate(parts[1:], start=2):
            where = span if k == len(parts) else Span(span.source, parts[0].node.span.start,
                                                       part.node.span.end)
            assert part.join is not None  # only the first part has no join
            node = ast.BinOp(part.join, node, part.node, where)
            depth = 1 + max(depth, part.depth)
        return node, depth
