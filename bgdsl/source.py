"""Source files and spans.

Contract: a `SourceFile` holds the decoded text of one model file and maps character offsets to
1-based line/column positions. A `Span` is a half-open character range in one file; every AST node,
every flat-graph element and every diagnostic carries one, so that an error found late (causality,
units, a solver failure) still points at the line that declared the culprit. Nothing here reads
files lazily or raises on bad text: decoding problems are reported by `read_source` as data.
"""

from __future__ import annotations

import bisect
import re
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class SourceFile:
    """One model file: its path as the user gave it (for messages) and its text. `root` is the
    directory of the model tree it belongs to (the folder of the model given to bgdsl; "" for
    that model itself and for text without a file): confined reads stay inside it."""

    path: str
    text: str
    root: str = ""
    _line_starts: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        starts = [0]
        find = self.text.find
        pos = find("\n")
        while pos != -1:
            starts.append(pos + 1)
            pos = find("\n", pos + 1)
        object.__setattr__(self, "_line_starts", tuple(starts))

    def line_col(self, offset: int) -> tuple[int, int]:
        """1-based (line, column) of a character offset; clamps offsets past the end."""
        offset = max(0, min(offset, len(self.text)))
        line = bisect.bisect_right(self._line_starts, offset) - 1
        return line + 1, offset - self._line_starts[line] + 1

    def line_text(self, line: int) -> str:
        """The text of a 1-based line without its newline ("" outside the file)."""
        if line < 1 or line > len(self._line_starts):
            return ""
        start = self._line_starts[line - 1]
        end = self._line_starts[line] - 1 if line < len(self._line_starts) else len(self.text)
        return self.text[start:end].rstrip("\r")

    def span(self, start: int, end: int) -> Span:
        """The span of characters [start, end)."""
        return Span(self, start, max(start, end))


@dataclass(frozen=True)
class Span:
    """Characters [start, end) of `source`. Compared by position only."""

    source: SourceFile = field(compare=False, repr=False)
    start: int
    end: int

    @property
    def path(self) -> str:
        return self.source.path

    @property
    def line(self) -> int:
        return self.source.line_col(self.start)[0]

    @property
    def column(self) -> int:
        return self.source.line_col(self.start)[1]

    @property
    def end_line_col(self) -> tuple[int, int]:
        return self.source.line_col(self.end)

    @property
    def text(self) -> str:
        return self.source.text[self.start : self.end]

    def to(self, other: Span) -> Span:
        """The span from the start of this one to the end of `other` (same file)."""
        return Span(self.source, min(self.start, other.start), max(self.end, other.end))

    def __str__(self) -> str:
        return f"{self.path}:{self.line}:{self.column}"


class SourceReadError(Exception):
    """A model file that cannot be turned into text; `code` is the diagnostic code to report."""

    def __init__(self, code: str, message: str, offset: int = 0, hint: str | None = None, text: str = ""):
        super().__init__(message)
        self.code = code
        self.message = message
        self.offset = offset  # a character offset into `text`
        self.hint = hint
        #: The file's text as far as it can be shown (undecodable bytes replaced), so that `offset`
        #: maps to the line and column of the offending byte and the diagnostic can quote its line.
        self.text = text


def _shown_text(data: bytes, byte_offset: int) -> tuple[str, int]:
    """The text of `data` up to the end of the line holding `byte_offset`, decoded as `decode_source`
    would (BOM dropped, CRLF → LF) with bad bytes and control characters replaced by U+FFFD so that
    the line can be quoted safely, and the character offset of that byte in it."""
    offset = len(data[:byte_offset].decode("utf-8-sig", "replace").replace("\r\n", "\n"))
    text = data.decode("utf-8-sig", "replace").replace("\r\n", "\n")
    end = text.find("\n", offset)
    text = text if end == -1 else text[:end]
    # One character for one character: offsets stay valid.
    return re.sub(r"[\x00-\x08\x0b-\x1f\x7f]", "\ufffd", text), offset


def decode_source(path: str, data: bytes) -> SourceFile:
    """Decode model bytes as UTF-8 (a BOM is dropped); binary or non-UTF-8 data raises SourceReadError."""
    if b"\x00" in data[:8192]:
        text, offset = _shown_text(data, data.index(b"\x00"))
        raise SourceReadError(
            "ES007",
            "this is a binary file, not a .bg model",
            offset=offset,
            hint="a model is a UTF-8 text file that starts with `model NAME` or `library NAME`",
            text=text,
        )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        shown, offset = _shown_text(data, exc.start)
        raise SourceReadError(
            "ES007",
            f"the file is not valid UTF-8 (byte 0x{data[exc.start]:02x} at offset {exc.start})",
            offset=offset,
            hint="save the model as UTF-8 text",
            text=shown,
        ) from None
    return SourceFile(path, text.replace("\r\n", "\n"))


def read_source(path: str | Path, shown_as: str | None = None, root: str | Path = "") -> SourceFile:
    """Read and decode a model file (a regular file of at most `bgdsl.paths.MAX_MODEL_BYTES`);
    OS errors become SourceReadError ES009, a FIFO or device ES030, a file too large ES031. The
    error of a file not named `.bg` quotes none of its text."""
    from bgdsl.paths import MAX_MODEL_BYTES, InputRefused, read_bounded

    try:
        data = read_bounded(path, MAX_MODEL_BYTES)
    except OSError as exc:
        raise SourceReadError("ES009", f"cannot read `{path}`: {exc.strerror or exc}") from None
    except InputRefused as exc:
        raise SourceReadError(exc.code, f"`{path}` is not read: {exc.message}",
                              hint="a model is a regular .bg text file") from None
    try:
        decoded = decode_source(shown_as or str(path), data)
    except SourceReadError as exc:
        if not str(path).lower().endswith(".bg"):  # not a model: nothing of it goes into a message
            exc.text, exc.offset = "", 0
        raise
    return SourceFile(decoded.path, decoded.text, str(root))
