"""Keep the tables of docs/library.md in step with the library they describe.

Contract: a markdown file marks each generated block with a pair of HTML comments,

    <!-- components NAME -->
    … (generated: `bgdsl components NAME --format markdown`) …
    <!-- end components -->

where NAME is a component type of the standard library (`Bearing`) or a registered implementation
(`bearing.skf`). `sync(text)` returns the text with every block regenerated from the installed
library and registry, everything outside the blocks unchanged; an unknown NAME raises ValueError.
`python -m bgdsl.library.docsync [FILE]` rewrites FILE (default docs/library.md) in place, and
tests/test_stdlib.py checks that the committed file equals its regeneration.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from bgdsl.compiler.search_path import STDLIB_DIR, SUFFIX, stdlib_names

_BLOCK = re.compile(r"(<!-- components (?P<name>[\w.]+) -->\n)(?P<body>.*?)(<!-- end components -->)", re.S)


def _tables(name: str) -> str:
    from bgdsl.library.catalog import catalog

    libs = [STDLIB_DIR / f"{n}{SUFFIX}" for n in stdlib_names()]
    text, _diags, found = catalog(libs, name, "markdown")
    if not found:
        raise ValueError(f"docs block names `{name}`, which is neither a standard-library type nor a built-in")
    return text


def sync(text: str) -> str:
    """`text` with every `<!-- components NAME -->` block regenerated."""
    return _BLOCK.sub(lambda m: m.group(1) + "\n" + _tables(m.group("name")).strip() + "\n\n" + m.group(4), text)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0] if args else "docs/library.md")
    old = path.read_text(encoding="utf-8")
    new = sync(old)
    if new != old:
        path.write_text(new, encoding="utf-8")
        print(f"{path}: regenerated")
    else:
        print(f"{path}: in step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
