"""Lark parse tree → frozen AST (`bgdsl.syntax.ast`).

Contract: a pure transformation of one file's tree; every node gets the span lark propagated for
it. Lexically valid but malformed pieces that the grammar lets through on purpose (a loose number
like `1.2.3`, a junction other than 0/1, a bad string escape) are not fatal here: they become
diagnostics in `self.diagnostics` and a placeholder node, so that one run reports them all.
"""

from __future__ import annotations

import re

from lark import Token, Transformer, v_args

from bgdsl.diagnostics import Diagnostic, error
from bgdsl.source import SourceFile, Span
from bgdsl.syntax import ast

_NUMBER = re.compile(r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NUMBER_PREFIX = re.compile(r"(\d[\d.]*|\.\d[\d.]*)([eE][+-]?[\d.]*)?")
_ESCAPES = {'"': '"', "\\": "\\", "n": "\n", "t": "\t"}

#: Words with a meaning in the grammar. The contextual lexer would accept some of them as names
#: where no keyword can stand, but a model that names an element `end` breaks as soon as it is
#: moved into a block, so they are reserved everywhere.
KEYWORDS = frozenset({
    "model", "library", "import", "param", "signal", "component", "port", "input", "output",
    "category", "fidelity", "default", "end", "variant", "extends", "use", "set", "simulate", "via",
})


class AstBuilder(Transformer):
    """Builds `ast.Module` from the tree of `grammar/bgdsl.lark`."""

    def __init__(self, source: SourceFile):
        super().__init__(visit_tokens=False)
        self.source = source
        self.diagnostics: list[Diagnostic] = []

    # ------------------------------------------------------------ helpers
    def _span(self, meta) -> Span:
        if getattr(meta, "empty", True):
            return Span(self.source, 0, 0)
        return Span(self.source, meta.start_pos, meta.end_pos)

    def _tok(self, tok: Token) -> Span:
        return Span(self.source, tok.start_pos, tok.end_pos)

    def _name(self, tok: Token) -> str:
        """A declared name; keywords are refused (ES010) but kept so that checking goes on."""
        if tok.value in KEYWORDS:
            self.diagnostics.append(error(
                "ES010", f"`{tok.value}` is a keyword and cannot be used as a name", self._tok(tok),
                help=f"rename it, e.g. `{tok.value}_`"))
        return tok.value

    def _string(self, tok: Token) -> str:
        raw = tok.value[1:-1]
        if "\\" not in raw:
            return raw
        out, i = [], 0
        while i < len(raw):
            ch = raw[i]
            if ch == "\\" and i + 1 < len(raw):
                nxt = raw[i + 1]
                if nxt in _ESCAPES:
                    out.append(_ESCAPES[nxt])
                else:
                    start = tok.start_pos + 1 + i
                    self.diagnostics.append(error(
                        "ES012", f"unknown escape `\\{nxt}` in a string", Span(self.source, start, start + 2),
                        help='the escapes are \\" \\\\ \\n \\t; write a backslash as \\\\'))
                    out.append(nxt)
                i += 2
            else:
                out.append(ch)
                i += 1
        return "".join(out)

    def _number(self, tok: Token) -> ast.Number:
        text = tok.value
        m = _NUMBER_PREFIX.match(text)
        num_text = m.group(0) if m else text
        unit = text[len(num_text):].strip() or None
        span = self._tok(tok)
        if not _NUMBER.fullmatch(num_text):
            self.diagnostics.append(error(
                "ES004", f"malformed number `{num_text}`",
                Span(self.source, tok.start_pos, tok.start_pos + len(num_text)),
                help="numbers look like 12, 0.5, .5, 1e-3 or 2.5E+6; a unit follows after a space"))
            return ast.Number(0.0, unit, span)
        value = float(num_text)
        if value == float("inf"):
            self.diagnostics.append(error(
                "ES004", f"number `{num_text}` is too large", span, help="use a value below 1e308"))
            value = 0.0
        return ast.Number(value, unit, span)

    @staticmethod
    def _args(arg_list) -> tuple[ast.Arg, ...]:
        return tuple(arg_list) if arg_list is not None else ()

    # ------------------------------------------------------------ file
    @v_args(meta=True)
    def start(self, meta, children):
        header, *body = children
        kind, name_tok, doc = header
        return ast.Module(kind, name_tok.value, doc, tuple(body), self.source,
                          Span(self.source, 0, len(self.source.text)), self._tok(name_tok))

    def model_header(self, children):
        _, name, doc = children
        return ("model", name, self._string(doc) if doc is not None else None)

    def library_header(self, children):
        _, name, doc = children
        return ("library", name, self._string(doc) if doc is not None else None)

    @v_args(meta=True)
    def import_stmt(self, meta, children):
        (path,) = children
        return ast.Import(self._string(path), self._span(meta), self._tok(path))

    @v_args(meta=True)
    def param_decl(self, meta, children):
        name, unit, value = children
        return ast.Param(self._name(name), unit, value, self._span(meta), self._tok(name))

    param_item = param_decl

    # ------------------------------------------------------------ elements and connections
    @v_args(meta=True)
    def element_named(self, meta, children):
        name, kind, args = children
        return ast.Element(self._name(name), kind.value, tuple(args) if args is not None else None,
                           self._span(meta), self._tok(name), self._tok(kind))

    @v_args(meta=True)
    def element_junction(self, meta, children):
        name, qty = children
        if qty.value not in ("0", "1"):
            self.diagnostics.append(error(
                "ES011", f"`{qty.value}` is not an element kind; the junctions are `0` and `1`",
                self._tok(qty), help="write `NAME : 0` (common effort), `NAME : 1` (common flow) "
                                     "or `NAME : KIND(args)`"))
        kind = qty.value if qty.value in ("0", "1") else "1"
        return ast.Element(self._name(name), kind, None, self._span(meta), self._tok(name), self._tok(qty))

    def arg_list(self, children):
        return tuple(c for c in children if c is not None)

    @v_args(meta=True)
    def arg_positional(self, meta, children):
        return ast.Arg(None, children[0], self._span(meta))

    @v_args(meta=True)
    def arg_keyword(self, meta, children):
        name, value = children
        return ast.Arg(name.value, value, self._span(meta), self._tok(name))

    @v_args(meta=True)
    def connection(self, meta, children):
        src, arrow, dst, via = children
        stroke = {"->": "none", "->|": "head", "|->": "tail"}[arrow.value]
        return ast.Connection(src, dst, stroke, via, self._span(meta))

    @v_args(meta=True)
    def via(self, meta, children):
        kind, args = children
        return ast.Via(kind.value, self._args(args), self._span(meta), self._tok(kind))

    @v_args(meta=True)
    def path(self, meta, children):
        return ast.PortRef(tuple(t.value for t in children), self._span(meta))

    @v_args(meta=True)
    def signal_decl(self, meta, children):
        name, value = children
        return ast.Signal(self._name(name), value, self._span(meta), self._tok(name))

    # ------------------------------------------------------------ components
    @v_args(meta=True)
    def component_def(self, meta, children):
        name, params, doc, *items = children
        params = list(params or ())
        ports, signals, fidelities = [], [], []
        category = default = None
        for item in items:
            if isinstance(item, ast.Param):
                params.append(item)
            elif isinstance(item, ast.PortDecl):
                ports.append(item)
            elif isinstance(item, ast.SignalDecl):
                signals.append(item)
            elif isinstance(item, ast.Fidelity):
                fidelities.append(item)
            elif isinstance(item, ast.Category):
                if category is not None:
                    self.diagnostics.append(error(
                        "ER002", "a component has one `category`", item.span,
                        help=f"`category {category.name}` was given before"))
                category = item
            elif isinstance(item, ast.DefaultFidelity):
                if default is not None:
                    self.diagnostics.append(error(
                        "ER002", "a component has one `default` fidelity", item.span))
                default = item
        return ast.Component(name.value, self._string(doc) if doc is not None else None, tuple(params),
                             tuple(ports), tuple(signals), category, tuple(fidelities), default,
                             self._span(meta), self._tok(name))

    def param_list(self, children):
        return tuple(c for c in children if c is not None)

    @v_args(meta=True)
    def port_decl(self, meta, children):
        name, domain, causality = children
        return ast.PortDecl(name.value, domain.value, causality.value if causality is not None else None,
                            self._span(meta), self._tok(name), self._tok(domain),
                            self._tok(causality) if causality is not None else None)

    @v_args(meta=True)
    def input_decl(self, meta, children):
        name, unit, default = children
        return ast.SignalDecl("input", name.dotted, unit, default, self._span(meta), name.span)

    @v_args(meta=True)
    def output_decl(self, meta, children):
        name, unit = children
        return ast.SignalDecl("output", name.dotted, unit, None, self._span(meta), name.span)

    signal_name = path

    @v_args(meta=True)
    def category_decl(self, meta, children):
        return ast.Category(children[0].value, self._span(meta))

    @v_args(meta=True)
    def default_decl(self, meta, children):
        return ast.DefaultFidelity(children[0].value, self._span(meta))

    @v_args(meta=True)
    def fidelity_builtin(self, meta, children):
        name, ref = children
        return ast.Fidelity(name.value, ref, self._span(meta), self._tok(name))

    @v_args(meta=True)
    def fidelity_fragment(self, meta, children):
        name, frag = children
        return ast.Fidelity(name.value, frag, self._span(meta), self._tok(name))

    @v_args(meta=True)
    def builtin_ref(self, meta, children):
        *names, args = children
        return ast.BuiltinRef(tuple(t.value for t in names), self._args(args), self._span(meta))

    @v_args(meta=True)
    def fragment(self, meta, children):
        return ast.Fragment(tuple(c for c in children if c is not None), self._span(meta))

    # ------------------------------------------------------------ variants
    @v_args(meta=True)
    def variant_def(self, meta, children):
        name, extends, doc, *items = children
        return ast.Variant(name.value, extends.value if extends is not None else None,
                           self._string(doc) if doc is not None else None, tuple(items),
                           self._span(meta), self._tok(name),
                           self._tok(extends) if extends is not None else None)

    @v_args(meta=True)
    def use_item(self, meta, children):
        *patterns, fidelity = children
        return ast.Use(tuple(patterns), fidelity.value, self._span(meta), self._tok(fidelity))

    @v_args(meta=True)
    def pattern(self, meta, children):
        return ast.Pattern(children[0].value, self._tok(children[0]))

    @v_args(meta=True)
    def set_item(self, meta, children):
        target, value = children
        return ast.Set(target, value, self._span(meta))

    # ------------------------------------------------------------ simulate
    @v_args(meta=True)
    def simulate_stmt(self, meta, children):
        return ast.Simulate(children[0], self._span(meta))

    @v_args(meta=True)
    def simulate_lines(self, meta, children):
        return ast.Simulate(tuple(children), self._span(meta))

    def settings_block(self, children):
        return tuple(c for c in children if c is not None)

    @v_args(meta=True)
    def setting_value(self, meta, children):
        key, value = children
        return ast.Setting(key.value, value, self._span(meta), self._tok(key))

    setting_block = setting_value

    # ------------------------------------------------------------ expressions
    def number(self, children):
        return self._number(children[0])

    def string(self, children):
        return ast.String(self._string(children[0]), self._tok(children[0]))

    def ref(self, children):
        (p,) = children
        return ast.Ref(p.parts, p.span)

    @v_args(meta=True)
    def call(self, meta, children):
        name, args = children
        return ast.Call(name.value, self._args(args), self._span(meta), self._tok(name))

    @v_args(meta=True)
    def binop(self, meta, children):
        left, op, right = children
        return ast.BinOp(op.value, left, right, self._span(meta))

    @v_args(meta=True)
    def neg(self, meta, children):
        op, operand = children
        if op.value == "+":
            return operand
        return ast.Neg(operand, self._span(meta))

    @v_args(meta=True)
    def unit_expr(self, meta, children):
        span = self._span(meta)
        return ast.UnitAnnotation(span.text.replace(" ", ""), span)

    def unit_factor(self, children):
        return None
