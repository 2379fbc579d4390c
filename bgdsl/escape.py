"""Text from models (names, strings, doc lines) on its way into messages and reports.

Contract: `one_line(text)` returns text with no line break or control character: newlines, tabs,
escape sequences (ESC …), other C0/C1 controls and the Unicode line/paragraph separators become
visible escapes (`\\n`, `\\t`, `\\x1b`, `\\u2028`), so a concise diagnostic stays one line and a
terminal shows what the model says instead of obeying it. `markdown_text(text)` is `one_line`
plus Markdown and HTML made literal (`<`, `>`, `&` as entities; `*`, `_`, `[`, `]`, `` ` ``, `|`,
`~` and the backslash backslash-escaped; `://` and `www.` broken so no bare URL is linked), for
text placed after other text on a line, so a model's doc string shows as written in report.md: no
link, image, emphasis, table cell break or HTML tag.
"""

from __future__ import annotations

import re

#: Line breaks and control characters (C0, DEL, C1, the Unicode line and paragraph separators).
CONTROL_CHARS = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}
#: Markdown's inline syntax (emphasis, code, links and images need `[`, tables `|`); the text
#: always follows other text on its line, so block syntax (`#`, `-`, `>` at a line start) cannot start.
_MARKDOWN = re.compile(r"([\\`*_\[\]|~])")
_HTML = {"&": "&amp;", "<": "&lt;", ">": "&gt;"}


def _visible(match: re.Match[str]) -> str:
    ch = match.group(0)
    return _NAMED.get(ch) or (f"\\x{ord(ch):02x}" if ord(ch) < 0x100 else f"\\u{ord(ch):04x}")


def one_line(text: str) -> str:
    """`text` with every line break and control character written as a visible escape."""
    return CONTROL_CHARS.sub(_visible, text)


def markdown_text(text: str) -> str:
    """`text` shown literally in Markdown and HTML (see the module's contract)."""
    escaped = _MARKDOWN.sub(r"\\\1", one_line(text))
    escaped = re.sub(r"(?i)(?<=[a-z])://|(?<![\w.])www\.", lambda m: m.group(0)[:-1] + "\\" + m.group(0)[-1:],
                     escaped)  # GitHub links bare URLs; an escaped `/` or `.` keeps it text
    return re.sub(r"[&<>]", lambda m: _HTML[m.group(0)], escaped)
