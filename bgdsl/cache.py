"""Bounded on-disk caches (generated Python modules, compiled model libraries).

Contract: `prune(directory, pattern, keep)` deletes the least recently used files matching
`pattern` beyond the newest `keep` (by modification time; `touch` on every use keeps a file
young). A parameter sweep makes one model text per point, so without a bound a long study would
fill the disk with one compiled library per point. Deleting is safe for readers on POSIX: a
process that has a library loaded keeps its mapping; one that finds a file gone rebuilds it.
Errors (a file removed by another process meanwhile) are ignored.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

#: Files kept per cache directory (the loom's libraries are ~160 kB, its modules ~90 kB).
CACHE_KEEP = 256


def touch(path: Path) -> None:
    with contextlib.suppress(OSError):  # removed by another process meanwhile: nothing to refresh
        os.utime(path)


def prune(directory: Path, pattern: str, keep: int = CACHE_KEEP) -> int:
    """Delete all but the `keep` most recently used `pattern` files; returns how many went."""
    entries = []
    for p in directory.glob(pattern):
        try:
            entries.append((p.stat().st_mtime, p))
        except OSError:
            continue
    if len(entries) <= keep:
        return 0
    entries.sort(reverse=True)
    removed = 0
    for _mtime, p in entries[keep:]:
        with contextlib.suppress(OSError):
            p.unlink()
            removed += 1
    return removed
