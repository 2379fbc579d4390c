"""Parsing: text → `ast.Module`, or diagnostics that a person can act on.

Contract: `parse_source` never raises for bad input; it returns the module (None when the text
could not be parsed) and a list of diagnostics. Syntax errors are recovered from line by line: the
offending statement is blanked out (offsets kept) and the file parsed again, so that several
independent syntax errors are reported in one run (at most `MAX_SYNTAX_ERRORS`). The lark parser
is built once per process from `grammar/bgdsl.lark` (LALR, contextual lexer, strict,
positions propagated).
"""

from __future__ import annotations

import functools
import re
from importlib import resources
from pathlib import Path

from lark import Lark, Token
from lark.exceptions import (
    LarkError,
    UnexpectedCharacters,
    UnexpectedEOF,
    UnexpectedInput,
    UnexpectedToken,
    VisitError,
)

from bgdsl.constants import MAX_SYNTAX_ERRORS
from bgdsl.diagnostics import Diagnostic, error
from bgdsl.source import SourceFile, Span
from bgdsl.syntax import ast
from bgdsl.syntax.builder import KEYWORDS, AstBuilder

# What a person calls the grammar's terminals in "expected …" lists.
_TERMINAL_NAMES = {
    "NAME": "a name", "QUANTITY": "a number", "STRING": "a string", "ARROW": "`->`",
    "ADDOP": "`+` or `-`", "MULOP": "`*` or `/`", "POWOP": "`^`", "_NL": "a new line",
    "LPAR": "`(`", "RPAR": "`)`", "LBRACE": "`{`", "RBRACE": "`}`", "COMMA": "`,`", "COLON": "`:`",
    "EQUAL": "`=`", "DOT": "`.`", "PATTERN": "a name or pattern", "SIGNED_INT": "an integer",
    "MODEL": "`model`", "LIBRARY": "`library`", "$END": "the end of the file",
}
_BLOCK_OPENERS = re.compile(r"[ \t]*(component|variant|simulate)\b(?![^\n]*\{[^\n]*\})")


def _grammar_text() -> str:
    """The grammar: inside the installed wheel, or from the source tree for an editable install."""
    shipped = resources.files("bgdsl") / "grammar" / "bgdsl.lark"
    if shipped.is_file():
        return shipped.read_text(encoding="utf-8")
    return (Path(__file__).resolve().parents[2] / "grammar" / "bgdsl.lark").read_text(encoding="utf-8")


@functools.cache
def lark_parser() -> Lark:
    return Lark(_grammar_text(), parser="lalr", lexer="contextual", propagate_positions=True,
                strict=True, maybe_placeholders=True, start="start")


def _describe(tok: Token) -> str:
    if tok.type == "$END":
        return "end of file"
    if tok.type == "_NL":
        return "end of line"
    value = tok.value if len(tok.value) <= 30 else tok.value[:27] + "..."
    return f"`{value}`"


def _expected(expected: set[str]) -> str:
    names = sorted({_TERMINAL_NAMES.get(t, f"`{t.lower()}`" if t.isupper() and t.isalpha() else t)
                    for t in expected})
    if len(names) > 8:
        names = [*names[:8], "…"]
    return ", ".join(names)


def _keyword_of(value: str) -> bool:
    return value in KEYWORDS


def _syntax_diagnostic(source: SourceFile, exc: UnexpectedInput) -> Diagnostic:
    """Turn one lark error into a named diagnostic with a hint."""
    text = source.text
    if isinstance(exc, UnexpectedCharacters):
        pos = exc.pos_in_stream
        ch = text[pos] if pos < len(text) else ""
        span = Span(source, pos, pos + 1)
        if ch == '"':
            end = text.find("\n", pos)
            end = len(text) if end == -1 else end
            return error("ES003", "unterminated string", Span(source, pos, end),
                         label="this string has no closing `\"` on its line",
                         help='close the string with `"` before the end of the line')
        if ch.isprintable() and ch not in "\t\r":
            if ch in "!$&;`~'@?[]<>|" or not ch.isascii():
                return error("ES005", f"invalid character `{ch}`", span,
                             help="names use letters, digits and `_`; see docs/language.md for the syntax")
            allowed = _expected(set(exc.allowed or ()))
            return error("ES001", f"unexpected `{ch}`", span,
                         help=f"expected {allowed}" if allowed else None)
        return error("ES005", f"invalid character U+{ord(ch):04X}" if ch else "invalid character", span,
                     help="remove the control character")
    if isinstance(exc, UnexpectedToken | UnexpectedEOF):
        tok = exc.token
        expected = set(getattr(exc, "expected", ()) or ())
        if tok.type == "$END" or isinstance(exc, UnexpectedEOF):
            pos = len(text.rstrip())
            span = Span(source, pos, pos)
            hint = "the file ends inside a statement or block"
            if "END" in expected or '"end"' in expected:
                hint = "a `component`, `variant` or `simulate` block is missing its `end`"
            return error("ES002", "unexpected end of file", span,
                         label=f"expected {_expected(expected)}" if expected else None, help=hint)
        start = tok.start_pos if tok.start_pos is not None else 0
        end = tok.end_pos if tok.end_pos is not None else start + 1
        span = Span(source, start, end)
        if _keyword_of(tok.value) and "NAME" in expected:
            return error("ES010", f"`{tok.value}` is a keyword and cannot be used as a name", span,
                         help=f"rename it, e.g. `{tok.value}_`")
        return error("ES001", f"unexpected {_describe(tok)}", span,
                     label=f"expected {_expected(expected)}" if expected else None,
                     help=_hint_for(tok, expected))
    return error("ES001", f"syntax error: {exc}", None)


def _hint_for(tok: Token, expected: set[str]) -> str | None:
    if "RPAR" in expected and "ARROW" not in expected:
        return "is a `(` left open? it must be closed before this point"
    if tok.type == "COLON" and "ARROW" in expected:
        return "a declaration is `NAME : KIND(args)`; a bond is `A -> B`"
    if tok.type in ("MODEL", "LIBRARY"):
        return "a file has exactly one header, on its first line"
    return None


def _blank(text: str, start: int, end: int) -> str:
    """Replace text[start:end] by spaces, keeping newlines so offsets and lines stay valid."""
    return text[:start] + re.sub(r"[^\n]", " ", text[start:end]) + text[end:]


def _statement_start(text: str, pos: int) -> int:
    """Start of the line on which the statement containing `pos` began: the last line start before
    `pos` outside any parentheses or braces (strings and comments skipped)."""
    depth, start, i, n = 0, 0, 0, min(pos, len(text))
    while i < n:
        ch = text[i]
        if ch == '"':
            j = text.find('"', i + 1)
            nl = text.find("\n", i + 1)
            i = j + 1 if j != -1 and (nl == -1 or j < nl) else (nl if nl != -1 else n)
            continue
        if ch == "#":
            nl = text.find("\n", i)
            i = nl if nl != -1 else n
            continue
        if ch in "({":
            depth += 1
        elif ch in ")}":
            depth = max(0, depth - 1)
        elif ch == "\n" and depth == 0:
            start = i + 1
        i += 1
    return start


def _recovery_range(text: str, pos: int) -> tuple[int, int]:
    """The statement around `pos` to blank out: its lines, or a whole block when it opens one."""
    start = _statement_start(text, pos)
    end = text.find("\n", pos)
    end = len(text) if end == -1 else end
    if _BLOCK_OPENERS.match(text, start):
        m = re.compile(r"^[ \t]*end[ \t]*(#[^\n]*)?$", re.M).search(text, end)
        end = m.end() if m else len(text)
    return start, end


def _without_comments(text: str) -> str:
    """The text with comments blanked, not removed, so that offsets found in it are offsets in `text`."""
    return re.sub(r"#[^\n]*", lambda m: " " * len(m.group()), text)


def _header_problem(source: SourceFile) -> Diagnostic | None:
    stripped = _without_comments(source.text)
    if not stripped.strip():
        return error("ES008", "empty file: a model needs at least a header", Span(source, 0, 0),
                     help="start the file with `model NAME` (or `library NAME` for a component library)")
    first = re.search(r"\S+", stripped)
    if first and first.group(0) not in ("model", "library"):
        span = Span(source, first.start(), first.end())
        looks_yaml = bool(re.match(r"\s*(version|root|models)\s*:", stripped))
        return error("ES006", "a .bg model must start with `model NAME` or `library NAME`", span,
                     label="expected `model` or `library` here",
                     help="this looks like a BondGraphTools YAML netlist, which bgdsl does not read"
                     if looks_yaml else "add a header line such as `model msd \"Mass-spring-damper\"`")
    return None


def parse_source(source: SourceFile) -> tuple[ast.Module | None, list[Diagnostic]]:
    """Parse one file. Returns (module or None, diagnostics); never raises for bad input."""
    problem = _header_problem(source)
    if problem is not None:
        return None, [problem]
    parser = lark_parser()
    diags: list[Diagnostic] = []
    text = source.text
    header_at = re.search(r"\S", _without_comments(text)).start()  # `model`/`library`: checked above
    for _ in range(MAX_SYNTAX_ERRORS + 1):
        try:
            tree = parser.parse(text)
        except UnexpectedInput as exc:
            diag = _syntax_diagnostic(source, exc)
            diags.append(diag)
            if diag.code == "ES002" or len(diags) >= MAX_SYNTAX_ERRORS or diag.span is None:
                return None, diags
            start, end = _recovery_range(text, diag.span.start)
            # Blanking the header would only add errors about its absence at the next statement.
            if not text[start:end].strip() or start <= header_at:
                return None, diags
            text = _blank(text, start, end)
            continue
        except (LarkError, RecursionError) as exc:  # defensive: lark internals on pathological input
            diags.append(error("ES001", f"cannot parse this file: {type(exc).__name__}", Span(source, 0, 0),
                               help="simplify deeply nested expressions"))
            return None, diags
        if diags:
            return None, diags
        builder = AstBuilder(source)
        try:
            module = builder.transform(tree)
        except (RecursionError, VisitError):
            return None, [error("ES001", "expression nested too deeply", Span(source, 0, 0),
                                help="split the expression into parameters")]
        return module, builder.diagnostics
    return None, diags
