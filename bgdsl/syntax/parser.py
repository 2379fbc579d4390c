"""Parsing: text → `ast.Module`, or diagnostics that a person can act on.

Contract: `parse_source` never raises for bad input; it returns the module (None when the text
could not be parsed) and a list of diagnostics. Syntax errors are recovered from line by line: the
offending statement is blanked out (offsets kept) and the file parsed again, so that several
independent syntax errors are reported in one run (at most `MAX_SYNTAX_ERRORS`). The lark parser
is built once per process from `grammar/bgdsl.lark` (LALR, contextual lexer, strict) and builds
the AST itself while it parses (`bgdsl.syntax.builder`): no parse tree is made.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import cast

from lark import Lark, Token
from lark.exceptions import (
    LarkError,
    UnexpectedCharacters,
    UnexpectedEOF,
    UnexpectedInput,
    UnexpectedToken,
)

from bgdsl.constants import MAX_SYNTAX_ERRORS
from bgdsl.diagnostics import Diagnostic, error
from bgdsl.source import SourceFile, Span
from bgdsl.syntax import ast
from bgdsl.syntax.builder import KEYWORDS, AstBuilder, install_callbacks

# What a person calls the grammar's terminals in "expected …" lists.
_TERMINAL_NAMES = {
    "NAME": "a name", "QUANTITY": "a number", "STRING": "a string", "ARROW": "`->`",
    "ADDOP": "`+` or `-`", "MULOP": "`*` or `/`", "POWOP": "`^`", "_NL": "a new line",
    "LPAR": "`(`", "RPAR": "`)`", "LBRACE": "`{`", "RBRACE": "`}`", "COMMA": "`,`", "COLON": "`:`",
    "EQUAL": "`=`", "DOT": "`.`", "PATTERN": "a name or pattern", "SIGNED_INT": "an integer",
    "MODEL": "`model`", "LIBRARY": "`library`", "$END": "the end of the file",
    "CMPOP": "a comparison (`<`, `>`, `==` …)",
}
# Blocks closed by `end`; `simulate {` opens a braced block instead (closed by `_bracket_close`).
_BLOCK_OPENERS = re.compile(r"[ \t]*(component|variant|simulate)\b(?![^\n]*\{)")


def _grammar_text() -> str:
    """The grammar: inside the installed wheel, or from the source tree for an editable install."""
    shipped = resources.files("bgdsl") / "grammar" / "bgdsl.lark"
    if shipped.is_file():
        return shipped.read_text(encoding="utf-8")
    return (Path(__file__).resolve().parents[2] / "grammar" / "bgdsl.lark").read_text(encoding="utf-8")


@functools.cache
def lark_parser() -> Lark:
    """The parser, built once per process. Its `parse` runs only inside `AstBuilder.parse`, which
    it returns the module to; positions are computed by the builder's callbacks, not by lark.
    Building the LALR tables takes about 0.5 s, which every batch job (a process of its own) would
    pay, so the built parser is kept on disk (`_load_cached`)."""
    grammar = _grammar_text()
    parser = _load_cached(grammar)
    if parser is None:
        parser = Lark(grammar, parser="lalr", lexer="contextual", propagate_positions=False,
                      strict=True, maybe_placeholders=True, start="start")
        _save_cached(grammar, parser)
    install_callbacks(parser)
    return parser


def _cache_path(grammar: str) -> Path:
    """`parser/lark-<hash>.pickle` in the private cache (bgdsl.cache), one file per grammar text,
    lark and Python version. Not lark's own `cache=True`, which writes a pickle into the shared
    temporary directory, and not atomically: a pickle runs code when loaded, so only a verified
    entry of the private cache is ever read."""
    import hashlib
    import sys

    import lark

    from bgdsl import cache

    key = f"{grammar}\0{lark.__version__}\0{sys.version_info[:2]}"
    return cache.directory("parser") / f"lark-{hashlib.sha256(key.encode()).hexdigest()[:20]}.pickle"


def _load_cached(grammar: str) -> Lark | None:
    from bgdsl import cache

    path = _cache_path(grammar)
    if not cache.verified(path):
        return None
    try:
        with open(path, "rb") as fh:
            return Lark.load(fh)
    except Exception:  # from an incompatible lark: build it afresh
        return None


def _save_cached(grammar: str, parser: Lark) -> None:
    import contextlib
    import io

    from bgdsl import cache

    buffer = io.BytesIO()
    parser.save(buffer)
    # atomic: concurrent jobs never read half; no writable cache: every process builds its own
    with contextlib.suppress(OSError):
        cache.publish(_cache_path(grammar), buffer.getvalue())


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


def _syntax_diagnostic(source: SourceFile, exc: UnexpectedInput, parsed: str | None = None) -> Diagnostic:
    """Turn one lark error into a named diagnostic with a hint. `parsed` is the text that was
    parsed (the source with statements already reported blanked out; same offsets)."""
    text = source.text
    if isinstance(exc, UnexpectedCharacters):
        pos = cast(int, exc.pos_in_stream)  # lark's class default is None; this subclass sets the offset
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
        unquoted = _unquoted_import(parsed or text, start)
        if unquoted is not None:
            name, path = unquoted
            return error("ES020", "an unquoted import is a library name: letters, digits and `_` only", span,
                         label="the name ends before this",
                         help=f'a file is imported by its path in quotes (`import "{path}"`), a library by '
                              f"its name alone (`import {name}`)")
        return error("ES001", f"unexpected {_describe(tok)}", span,
                     label=f"expected {_expected(expected)}" if expected else None,
                     help=_hint_for(tok, expected, _paren_open(parsed or text, start)))
    return error("ES001", f"syntax error: {exc}", None)


_UNQUOTED_IMPORT = re.compile(r"[ \t]*import[ \t]+([A-Za-z_][A-Za-z_0-9]*)[ \t]*")


def _unquoted_import(text: str, pos: int) -> tuple[str, str] | None:
    """(the library name, the rest of the line from it) when the statement at `pos` is `import NAME`
    followed by more (a path written without quotes, `import lib/parts.bg`), else None."""
    m = _UNQUOTED_IMPORT.fullmatch(text, _statement_start(text, pos), pos)
    if m is None:
        return None
    end = text.find("\n", pos)
    rest = text[m.start(1):end if end != -1 else len(text)].split("#")[0].strip()
    return m.group(1), rest


def _hint_for(tok: Token, expected: set[str], paren_open: bool) -> str | None:
    # LALR merges lookaheads, so `)` can be "expected" where no `(` is open: look at the text.
    if paren_open and "RPAR" in expected and "ARROW" not in expected:
        return "is a `(` left open? it must be closed before this point"
    if tok.type == "COLON" and "ARROW" in expected:
        return "a declaration is `NAME : KIND(args)`; a bond is `A -> B`"
    if tok.type in ("MODEL", "LIBRARY"):
        return "a file has exactly one header, on its first line"
    if tok.type == "CMPOP" or tok.value in ("and", "or"):
        return "a condition is no number: it stands only after `if`, as in `if x > 0 m then a else b`"
    return None


def _blank(text: str, start: int, end: int) -> str:
    """Replace text[start:end] by spaces, keeping newlines so offsets and lines stay valid."""
    return text[:start] + re.sub(r"[^\n]", " ", text[start:end]) + text[end:]


def _code(text: str, start: int, stop: int) -> Iterator[tuple[int, str]]:
    """(offset, character) for the characters of text[start:stop] outside strings and comments; a
    string left open ends at its line's end, and the newline ending a comment is code."""
    i, n = start, min(stop, len(text))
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
        yield i, ch
        i += 1


def _statement_start(text: str, pos: int) -> int:
    """Start of the line on which the statement containing `pos` began: the last line start before
    `pos` outside any parentheses or braces (strings and comments skipped)."""
    depth, start = 0, 0
    for i, ch in _code(text, 0, pos):
        if ch in "({":
            depth += 1
        elif ch in ")}":
            depth = max(0, depth - 1)
        elif ch == "\n" and depth == 0:
            start = i + 1
    return start


def _bracket_close(text: str, start: int, pos: int) -> int | None:
    """For the statement that began at `start`: the offset just after the bracket that closes the
    parentheses or braces still open at `pos` (`pos` itself when none are), or None when they are
    never closed."""
    depth = 0
    for i, ch in _code(text, start, len(text)):
        if i >= pos and depth == 0:
            return i
        if ch in "({":
            depth += 1
        elif ch in ")}":
            depth = max(0, depth - 1)
    return len(text) if depth == 0 else None


def _paren_open(text: str, pos: int) -> bool:
    """Whether a `(` of the statement containing `pos` is still open at `pos`."""
    depth = 0
    for _, ch in _code(text, _statement_start(text, pos), pos):
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth = max(0, depth - 1)
    return depth > 0


def _recovery_range(text: str, pos: int) -> tuple[int, int]:
    """The statement around `pos` to blank out: its lines, or a whole block when it opens one. A
    statement with brackets still open at the end of the line of `pos` (a fidelity's `{ … }`, a
    multi-line `simulate { … }` or argument list) is blanked to its closing bracket: blanking only
    up to the end of the line would leave the rest of their content to be reported as further,
    spurious, errors."""
    start = _statement_start(text, pos)
    end = text.find("\n", pos)
    end = len(text) if end == -1 else end
    if _BLOCK_OPENERS.match(text, start):
        m = re.compile(r"^[ \t]*end[ \t]*(#[^\n]*)?$", re.M).search(text, end)
        end = m.end() if m else len(text)
    else:
        close = _bracket_close(text, start, end)
        if close is not None and close > end:
            line_end = text.find("\n", close)
            end = len(text) if line_end == -1 else line_end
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
    header = re.search(r"\S", _without_comments(text))
    assert header is not None  # `model`/`library`: checked above
    header_at = header.start()
    for _ in range(MAX_SYNTAX_ERRORS + 1):
        # A fresh builder per attempt: an attempt that stops at a syntax error has built part of
        # the AST already, and its diagnostics must not be reported.
        builder = AstBuilder(source)
        try:
            module = builder.parse(parser, text)
        except UnexpectedInput as exc:
            diag = _syntax_diagnostic(source, exc, text)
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
        if builder.too_deep:
            return None, [error("ES001", "expression nested too deeply", builder.too_deep_span or Span(source, 0, 0),
                                help="split the expression into parameters")]
        return module, builder.diagnostics
    return None, diags
