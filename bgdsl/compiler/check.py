"""The front-end pipeline: file → loaded modules → checked `Program` (+ diagnostics).

Contract: `check_file(path, variant)` never raises for bad input; it returns the program (None
when the model could not be resolved) and every diagnostic, sorted by file and position. Passing
`variant` also checks that the variant exists (EV005).
"""

from __future__ import annotations

from pathlib import Path

from bgdsl.compiler.loader import load
from bgdsl.compiler.resolve import resolve
from bgdsl.diagnostics import Diagnostic, error
from bgdsl.ir.program import Program
from bgdsl.names import did_you_mean
from bgdsl.source import SourceFile


def check_file(path: str | Path, variant: str | None = None,
               source: SourceFile | None = None) -> tuple[Program | None, list[Diagnostic]]:
    loaded = load(path, source)
    program, diags = resolve(loaded)
    if program is not None and variant is not None and variant != "default" \
            and variant not in program.variants:
        diags.append(error("EV005", f"model `{program.name}` has no variant `{variant}`",
                           program.root.name_span,
                           help=did_you_mean(variant, program.variants)
                           or (f"its variants are {', '.join(program.variants)}" if program.variants
                               else "it declares no variants; leave out --variant")))
    return program, diags
