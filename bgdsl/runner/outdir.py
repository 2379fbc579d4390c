"""One run's ownership of a variant output directory: a lock, a clean start, a manifest written last.

Contract: `claim(directory, run_id)` (a context manager) creates the directory, takes an exclusive
lock on it for the life of the block (`.bgdsl.lock`, an advisory `flock`: the system releases it
when the process dies, so a killed run never blocks the next one) and raises `OutputLocked` when
another live run holds it. Holding the lock it inspects what an earlier run left: a directory with
result files but without a `manifest.json` is reported as incomplete, one whose files no longer
have the sizes its manifest lists as changed (`Claim.previous`);
then the earlier run's files are removed (the names bgdsl writes and whatever the old manifest
listed, never other files), and so are stale hidden temporary files (`.NAME.XXXX.tmp` from
bgdsl.atomic, left by a killed write, older than this run's start). `Claim.finish(files, status)`
writes `manifest.json` last: the run id, the status ("ok", "failed", "interrupted"), every listed
file with its size and sha256, and which of them hold a partial result. A directory is complete
exactly when its manifest exists and every file in it has the listed size and hash (`verify`).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import bgdsl
from bgdsl.atomic import write_text

MANIFEST = "manifest.json"
LOCK = ".bgdsl.lock"
#: Files a variant run writes (bgdsl.runner.simulate, bgdsl.report): what a new run may remove.
RESULT_FILES = ("timeseries.csv", "timeseries.parquet", "columns.csv", "energy.csv", "summary.json", "report.md",
                "energy_share.png", "power.png", "sankey.png", "graph.svg", "graph.png", "graph.pdf", "graph.dot")


class OutputLocked(Exception):
    """Another run holds the directory (its pid and run id, as it wrote them, are in the message)."""


def new_run_id() -> str:
    """A run id: UTC time, pid and a random part (unique across concurrent runs and machines)."""
    return f"{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(directory: Path) -> dict | None:
    """The manifest of `directory`, or None (absent or unreadable: the directory is incomplete)."""
    try:
        doc = json.loads((directory / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and isinstance(doc.get("files"), list) else None


def verify(directory: str | Path) -> list[str]:
    """What makes `directory` not a complete result of one run (empty: complete)."""
    directory = Path(directory)
    doc = read_manifest(directory)
    if doc is None:
        return [f"no readable {MANIFEST}: the run that wrote this directory did not finish"]
    problems = []
    for entry in doc["files"]:
        path = directory / str(entry.get("name", ""))
        if not path.is_file():
            problems.append(f"{entry.get('name')}: missing")
        elif path.stat().st_size != entry.get("bytes") or _sha256(path) != entry.get("sha256"):
            problems.append(f"{entry.get('name')}: changed after the run (size or sha256 differ)")
    return problems


@dataclass
class Claim:
    """A locked variant directory (see the module contract)."""

    directory: Path
    run_id: str
    started: float
    previous: str | None = None  # "incomplete" (no manifest) or "changed" (files differ from it), else None
    removed_tmp: list[str] = field(default_factory=list)

    def discard_results(self) -> None:
        """Remove what this run has written so far (an interrupted variant: a part of a result set
        must not pass for one)."""
        remove_results(self.directory)

    def finish(self, files: Mapping[str, str], status: str, partial: Sequence[str] = ()) -> Path:
        """Write the manifest (last): `files` role → file name (those that exist are listed)."""
        entries = []
        for role, name in files.items():
            path = self.directory / name
            if path.is_file():
                entries.append({"role": role, "name": name, "bytes": path.stat().st_size, "sha256": _sha256(path),
                                "partial": name in partial})
        doc = {"bgdsl_version": bgdsl.__version__, "run_id": self.run_id, "status": status,
               "started": _iso(self.started), "finished": _iso(time.time()), "files": entries}
        target = self.directory / MANIFEST
        write_text(json.dumps(doc, indent=2) + "\n", target)
        return target


def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t))


def _lock(directory: Path, run_id: str):
    """An open lock file holding an exclusive flock, or raise OutputLocked; None where flock is missing."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (the manifest still tells complete from partial)
        return None
    fh = open(directory / LOCK, "a+", encoding="utf-8")  # noqa: SIM115 - held open for the run
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.seek(0)
        holder = fh.read().strip() or "another bgdsl run"
        fh.close()
        raise OutputLocked(f"{directory} is being written by {holder}") from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"pid {os.getpid()}, run {run_id}\n")
    fh.flush()
    return fh


def _clean(directory: Path, started: float) -> tuple[str | None, list[str]]:
    """Remove an earlier run's files and stale temporary files; say whether it was incomplete."""
    old = read_manifest(directory)
    names = set(RESULT_FILES) | {str(e.get("name")) for e in (old or {}).get("files", []) if e.get("name")}
    present = [n for n in sorted(names) if "/" not in n and (directory / n).is_file()]
    previous = None
    if present and old is None:
        previous = "incomplete"
    elif old is not None and any(not (directory / str(e.get("name"))).is_file()
                                 or (directory / str(e.get("name"))).stat().st_size != e.get("bytes")
                                 for e in old["files"]):
        previous = "changed"  # files missing or rewritten since (sizes only: hashing a big series is slow)
    (directory / MANIFEST).unlink(missing_ok=True)  # first: from here the directory reads incomplete
    remove_results(directory, present)
    return previous, remove_stale_tmp(directory, started)


def remove_results(directory: Path, names=RESULT_FILES) -> None:
    """Remove the result files `names` (plain names in `directory`) that exist."""
    for name in names:
        (Path(directory) / name).unlink(missing_ok=True)


def remove_stale_tmp(directory: Path, before: float) -> list[str]:
    """Remove the hidden temporary files of bgdsl.atomic (`.NAME.XXXX.tmp`) in `directory` last
    changed before `before` (a write that was killed; a live write's file is younger than the
    run that looks); returns their names."""
    removed = []
    for path in Path(directory).glob(".*.tmp"):
        try:
            if path.is_file() and path.stat().st_mtime < before:
                path.unlink()
                removed.append(path.name)
        except OSError:  # gone meanwhile, or not ours to remove: not this run's business
            continue
    return removed


@contextmanager
def claim(directory: str | Path, run_id: str, started: float | None = None) -> Iterator[Claim]:
    """Lock `directory` for one variant run and clear what an earlier run left (module contract)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    started = time.time() if started is None else started
    fh = _lock(directory, run_id)
    try:
        previous, removed = _clean(directory, started)
        yield Claim(directory, run_id, started, previous, removed)
    finally:
        if fh is not None:
            fh.close()  # releases the flock; the file stays (removing it would race the next locker)
