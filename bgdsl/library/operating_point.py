"""The `--at` text of `bgdsl components TYPE --at "key=value, …"`: parsing, evaluation, diagnostics.

Contract: `evaluate_at(name, text)` returns (report text, diagnostics). The text is a
comma-separated list of `key = value` items (`series=6206, n=1500 rpm, Fr=3 kN, nu=20 mm^2/s`);
a value is a number with its unit (the project's unit syntax) or, for a text key, a word or a
quoted string. Every problem is a `Diagnostic` that points into the text, shown as the source
`--at` line 1: ER033 an item that is not `key = value`, ER030 an unknown key (did-you-mean),
ER031 a required key left out or a key given twice, ER032 a type without an evaluable law, EU030
a bad value (no number, a missing or wrong unit, a negative value, an unknown choice), ER034 a
value the law refuses (an unknown designation, with a did-you-mean from the catalogue). With any
error the report text is empty. Nothing is printed here.
"""

from __future__ import annotations

from bgdsl.diagnostics import Diagnostic, error
from bgdsl.library.evaluate import EvaluationError, evaluable, evaluator, resolve, resolve_key
from bgdsl.source import SourceFile, Span

SOURCE_NAME = "--at"


def _items(src: SourceFile) -> tuple[list[tuple[str, str, Span, Span]], list[Diagnostic]]:
    """(key, value, key span, value span) of each item, and the diagnostics of malformed items."""
    text, items, diags = src.text, [], []
    start = 0
    for end in [i for i, c in enumerate(text) if c == ","] + [len(text)]:
        raw = text[start:end]
        if raw.strip():
            lead = start + len(raw) - len(raw.lstrip())
            item_span = src.span(lead, start + len(raw.rstrip()))
            if "=" not in raw:
                diags.append(error("ER033", f"`{raw.strip()}` is not `key = value`", item_span,
                                   label="expected `key = value`",
                                   help="separate the items with commas: series=6206, n=1500 rpm, Fr=3 kN"))
            else:
                eq = start + raw.index("=")
                key = text[start:eq].strip()
                value = text[eq + 1:end].strip()
                k0 = start + len(text[start:eq]) - len(text[start:eq].lstrip())
                v0 = eq + 1 + len(text[eq + 1:end]) - len(text[eq + 1:end].lstrip())
                items.append((key, value, src.span(k0, k0 + len(key)), src.span(v0, v0 + len(value))))
        start = end + 1
    return items, diags


def evaluate_at(name: str, text: str) -> tuple[str, list[Diagnostic]]:
    """Evaluate the law of `name` at the operating point `text` (see the module contract)."""
    src = SourceFile(SOURCE_NAME, text)
    whole = src.span(0, len(text))
    ev = evaluator(name)
    if ev is None:
        return "", [error("ER032", f"`{name}` has no loss law that can be evaluated at a point", whole,
                          help=f"`--at` works for {', '.join(evaluable())}")]
    items, diags = _items(src)
    values: dict[str, str] = {}
    spans: dict[str, Span] = {}
    for key, value, kspan, vspan in items:
        if key in values:
            diags.append(error("ER031", f"`{key}` is given twice", kspan, label="again here",
                               help="give each key once"))
            continue
        values[key], spans[key] = value, vspan
        try:
            resolve_key(ev, key, value)
        except EvaluationError as exc:
            diags.append(error(exc.code, exc.message, kspan if exc.code == "ER030" else vspan, help=exc.help))
    if diags:
        return "", sorted(diags, key=Diagnostic.sort_key)
    try:
        result = ev.law(resolve(ev, values))
    except EvaluationError as exc:
        at = spans.get(exc.key or "", whole)
        return "", [error(exc.code, exc.message, at, help=exc.help)]
    return result.text(), []
