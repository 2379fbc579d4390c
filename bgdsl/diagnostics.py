"""Diagnostics: what the compiler tells a person about a model, and how it is shown.

Contract: stages never print and never raise Python errors at the user. They create `Diagnostic`
values (a stable code from `bgdsl.codes`, a message, the primary span with an optional label,
notes that may point elsewhere, a help line) and collect them in a `DiagnosticBag`; a stage that
cannot go on raises `CompileError` carrying everything collected so far. Only the CLI renders —
`render_full` (rustc-style with source line and carets), `render_concise` (one line, for grep,
editors and CI) or `render_json` (one JSON object per line) — and only it decides about colour.
Rendered text never carries a line break or control character that came from a model: messages,
labels, notes, help and paths go through `bgdsl.escape.one_line` (a concise diagnostic stays one
line, a terminal is never sent an escape sequence), and a quoted source line shows U+FFFD for a
control character (one for one, so the carets stay under their column).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from enum import Enum

from bgdsl.codes import CODES
from bgdsl.escape import CONTROL_CHARS, one_line
from bgdsl.source import Span


class Severity(str, Enum):
    ERROR = "error"
    WARNING = "warning"
    NOTE = "note"  # information about what the compiler did for the model (N-codes); never a problem


@dataclass(frozen=True)
class Note:
    """A secondary message, optionally pointing at another place (`S1` declared here …)."""

    message: str
    span: Span | None = None


@dataclass(frozen=True)
class Diagnostic:
    code: str
    message: str
    span: Span | None = None
    label: str | None = None
    notes: tuple[Note, ...] = ()
    help: str | None = None
    severity: Severity = Severity.ERROR

    def __post_init__(self) -> None:
        # A code outside the catalogue is a bgdsl bug; fail loudly in tests, not in a user's run.
        if self.code not in CODES:
            raise ValueError(f"diagnostic code {self.code!r} is not in bgdsl.codes.CODES")

    @property
    def is_error(self) -> bool:
        return self.severity is Severity.ERROR

    def sort_key(self) -> tuple[str, int, str]:
        if self.span is None:
            return ("", 0, self.code)
        return (self.span.path, self.span.start, self.code)


def error(code: str, message: str, span: Span | None = None, *, label: str | None = None,
          notes: Iterable[Note] = (), help: str | None = None) -> Diagnostic:
    return Diagnostic(code, message, span, label, tuple(notes), help, Severity.ERROR)


def warning(code: str, message: str, span: Span | None = None, *, label: str | None = None,
            notes: Iterable[Note] = (), help: str | None = None) -> Diagnostic:
    return Diagnostic(code, message, span, label, tuple(notes), help, Severity.WARNING)


def note(code: str, message: str, span: Span | None = None, *, label: str | None = None,
         notes: Iterable[Note] = (), help: str | None = None) -> Diagnostic:
    return Diagnostic(code, message, span, label, tuple(notes), help, Severity.NOTE)


@dataclass
class DiagnosticBag:
    """An ordered, de-duplicated collection of diagnostics from one or more stages."""

    items: list[Diagnostic] = field(default_factory=list)
    _seen: set[tuple] = field(default_factory=set, repr=False)

    def add(self, diag: Diagnostic) -> None:
        key = (diag.code, diag.message, diag.span.path if diag.span else None,
               diag.span.start if diag.span else None)
        if key not in self._seen:
            self._seen.add(key)
            self.items.append(diag)

    def extend(self, diags: Iterable[Diagnostic]) -> None:
        for d in diags:
            self.add(d)

    @property
    def has_errors(self) -> bool:
        return any(d.is_error for d in self.items)

    def errors(self) -> list[Diagnostic]:
        return [d for d in self.items if d.is_error]

    def __iter__(self) -> Iterator[Diagnostic]:
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)


class CompileError(Exception):
    """Raised by a stage that cannot continue; carries every diagnostic collected so far."""

    def __init__(self, diagnostics: Iterable[Diagnostic]):
        self.diagnostics = list(diagnostics)
        first = next((d for d in self.diagnostics if d.is_error), None)
        super().__init__(first.message if first else "compile error")


# ---------------------------------------------------------------- rendering

_COLORS = {"error": "\x1b[1;31m", "warning": "\x1b[1;33m", "note": "\x1b[1;36m",
           "help": "\x1b[1;32m", "bold": "\x1b[1m", "blue": "\x1b[1;34m", "reset": "\x1b[0m"}


def _paint(text: str, what: str, color: bool) -> str:
    return f"{_COLORS[what]}{text}{_COLORS['reset']}" if color else text


def _caret_lines(span: Span, label: str | None, color: bool, sev: str) -> list[str]:
    """The source line(s) of a span with carets under it (multi-line spans mark the first line)."""
    line, col = span.line, span.column
    end_line, end_col = span.end_line_col
    text = span.source.line_text(line)
    width = len(str(end_line if end_line > line else line))
    gutter = " " * width + " |"
    if end_line > line or span.end <= span.start:
        n = max(1, len(text) - col + 1) if end_line > line else 1
    else:
        n = max(1, end_col - col)
    shown = CONTROL_CHARS.sub("\ufffd", text.expandtabs(1))
    marks = " " * (col - 1) + "^" * n + (f" {label}" if label else "")
    return [_paint(gutter, "blue", color),
            _paint(f"{line:>{width}} |", "blue", color) + f" {shown}",
            _paint(gutter, "blue", color) + " " + _paint(marks, sev, color)]


def render_full(diag: Diagnostic, color: bool = False) -> str:
    """rustc-style: `error[CODE]: message`, `--> file:line:col`, source line, carets, notes, help."""
    sev = diag.severity.value
    out = [_paint(f"{sev}[{diag.code}]", sev, color) + _paint(f": {one_line(diag.message)}", "bold", color)]
    if diag.span is not None:
        out.append(_paint("  --> ", "blue", color) + one_line(str(diag.span)))
        out.extend(_caret_lines(diag.span, one_line(diag.label) if diag.label else None, color, sev))
    for note in diag.notes:
        where = f" (at {one_line(str(note.span))})" if note.span is not None else ""
        out.append("   = " + _paint("note", "note", color) + f": {one_line(note.message)}{where}")
    if diag.help:
        out.append("   = " + _paint("help", "help", color) + f": {one_line(diag.help)}")
    return "\n".join(out)


def render_concise(diag: Diagnostic) -> str:
    """One line: `file:line:col: error[CODE]: message (help: …)`."""
    where = f"{one_line(str(diag.span))}: " if diag.span is not None else ""
    tail = f" (help: {one_line(diag.help)})" if diag.help else ""
    return f"{where}{diag.severity.value}[{diag.code}]: {one_line(diag.message)}{tail}"


def to_json(diag: Diagnostic) -> dict:
    def pos(span: Span | None) -> dict | None:
        if span is None:
            return None
        end_line, end_col = span.end_line_col
        return {"file": span.path, "line": span.line, "column": span.column,
                "end_line": end_line, "end_column": end_col}

    return {"severity": diag.severity.value, "code": diag.code, "message": diag.message,
            "location": pos(diag.span), "label": diag.label,
            "notes": [{"message": n.message, "location": pos(n.span)} for n in diag.notes],
            "help": diag.help}


def render_json(diag: Diagnostic) -> str:
    """One JSON object (a JSON-lines record) per diagnostic."""
    return json.dumps(to_json(diag), ensure_ascii=False)


def summary_line(diags: Iterable[Diagnostic]) -> str:
    diags = list(diags)
    n_err = sum(d.is_error for d in diags)
    n_note = sum(d.severity is Severity.NOTE for d in diags)
    n_warn = len(diags) - n_err - n_note
    parts = []
    if n_err:
        parts.append(f"{n_err} error{'s' if n_err != 1 else ''}")
    if n_warn:
        parts.append(f"{n_warn} warning{'s' if n_warn != 1 else ''}")
    if n_note:
        parts.append(f"{n_note} note{'s' if n_note != 1 else ''}")
    return ", ".join(parts) if parts else "no problems"
