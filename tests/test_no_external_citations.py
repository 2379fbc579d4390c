"""No text in the repository cites a document that is not in it.

Every git-tracked text file (code, docstrings, `.bg` models and libraries, CSV headers, tests, docs,
benchmarks, reports) is scanned line by line for

  * the names of background notes that were never part of the project (the loss-model, loom-data,
    co-simulation and Exudyn notes with their `.md` suffix, loom-data's short form `ld §N`, the anchors
    and the design notes) and the `shared/…` folder they lived in;
  * absolute paths under /work, /root, /home or /tmp: a build machine's files, which a user of the
    project does not have;
  * relative references to a `*.md` file that resolve to no tracked file and that the tool does not
    write itself (`report.md`, `comparison.md`, `study.md` are outputs: string literals in bgdsl/);
  * section references `§N`: in a Markdown file a bare `§N` is a section of that file, elsewhere it
    must follow the repository document it points into (`docs/loom.md §3`); either way the section
    must exist as a numbered heading of that document. Public sources are cited by their own
    section, clause, table or equation, not with `§` (so that the scan can tell them apart).

A failure lists every offending `file:line` with the rule it breaks. Binary files and this file
(which names the patterns) are skipped; outside a git checkout (an unpacked sdist) the scan is
skipped, because the list of tracked files is what defines "in the repository".
"""

from __future__ import annotations

import re
import subprocess
import sys
from functools import cache, lru_cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SELF = Path(__file__).resolve()

# Background notes of the team that built the project; users never had them.
_BACKGROUND = re.compile(
    r"\b(?:loss-models|loom-data|cosim-and-batch|exudyn-notes|language-sketch|handwritten_chain)\b"
    r"|\banchors\.md\b|\bld\s*§|\bshared/(?:reference|design|benchmarks|hooks)\b",
    re.IGNORECASE,
)
# An absolute path on a build machine (not a relative `out/tmp/…`, not a URL's path).
_ABSOLUTE = re.compile(r"(?<![\w.~/:-])/(?:work|root|home|tmp)/")
_URL = re.compile(r"\b(?:https?|ftp)://\S+")
# A reference to a Markdown file, with an optional relative folder in front of it.
_MD_REF = re.compile(r"(?<![\w.-])((?:[\w.<>{}*-]+/)*[\w.<>{}*-]*[\w-]\.md)(?![\w-])")
# A section sign with its number, and the Markdown document written just before it, if any.
_SECTION = re.compile(r"(?:(?P<doc>[\w./-]+\.md)[`'\"]?,?\s*)?§\s?(?P<num>\d+(?:\.\d+)*)")
_HEADING = re.compile(r"^#{1,6}\s+(\d+(?:\.\d+)*)\.?\s", re.MULTILINE)
_WRITTEN = re.compile(r"[\"']([\w.-]+\.md)[\"']")


@lru_cache(maxsize=1)
def _tracked() -> tuple[str, ...]:
    """Paths of the git-tracked files, relative to the repository root (posix)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return ()
    return tuple(p for p in out.stdout.decode("utf-8", "replace").split("\0") if p)


def _text(rel: str) -> str | None:
    """The file's text, or None for a binary, undecodable or missing file."""
    try:
        data = (ROOT / rel).read_bytes()
    except OSError:
        return None
    if b"\0" in data:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


@lru_cache(maxsize=1)
def _written_names() -> frozenset[str]:
    """`*.md` names the tool writes: string literals in the package's Python source."""
    names: set[str] = set()
    for rel in _tracked():
        if rel.startswith("bgdsl/") and rel.endswith(".py"):
            names.update(_WRITTEN.findall(_text(rel) or ""))
    return frozenset(names)


@cache
def _sections(rel: str) -> frozenset[str]:
    """Numbers of the numbered headings (`## 5.`, `### 5.1`) of a tracked Markdown file."""
    return frozenset(_HEADING.findall(_text(rel) or ""))


def _resolve_md(ref: str, rel: str, tracked: tuple[str, ...]) -> str | None:
    """The tracked file a Markdown reference in file `rel` points to, or None."""
    if any(c in ref for c in "<>{}*"):  # a pattern such as DIR/<model>/report.md: its name only
        ref = ref.rsplit("/", 1)[-1]
    candidates = [ref, (Path(rel).parent / ref).as_posix()]
    for cand in candidates:
        norm = Path(cand).as_posix()
        parts: list[str] = []
        for part in norm.split("/"):
            if part == "..":
                if parts:
                    parts.pop()
            elif part not in ("", "."):
                parts.append(part)
        norm = "/".join(parts)
        if norm in tracked:
            return norm
    tail = "/" + ref.lstrip("./")
    for path in tracked:
        if path.endswith(tail) or path == ref.lstrip("./"):
            return path
    return None


def find_citations(rel: str, text: str, tracked: tuple[str, ...]) -> list[str]:
    """`file:line: rule: excerpt` for every citation of a document outside the repository."""
    found: list[str] = []
    is_md = rel.endswith(".md")
    for lineno, line in enumerate(text.splitlines(), start=1):
        where = f"{rel}:{lineno}"
        excerpt = line.strip()[:120]
        if _BACKGROUND.search(line):
            found.append(f"{where}: background note not in the repository: {excerpt}")
        bare = _URL.sub(" ", line)
        if _ABSOLUTE.search(bare):
            found.append(f"{where}: absolute path on a build machine: {excerpt}")
        docs_on_line: list[tuple[int, str]] = []
        for m in _MD_REF.finditer(bare):
            ref = m.group(1)
            target = _resolve_md(ref, rel, tracked)
            written = ref.rsplit("/", 1)[-1] in _written_names()
            if target is None and not written and not _BACKGROUND.search(ref):  # else: reported above
                found.append(f"{where}: `{ref}` is not a file of the repository: {excerpt}")
            if target is not None:
                docs_on_line.append((m.start(), target))
        for m in _SECTION.finditer(bare):
            if m.group("doc"):
                doc = _resolve_md(m.group("doc"), rel, tracked)
            elif is_md:
                doc = rel
            else:
                before = [t for pos, t in docs_on_line if pos < m.start()]
                doc = before[-1] if before else None
            if doc is None:
                if not _BACKGROUND.search(line):
                    found.append(f"{where}: `§{m.group('num')}` names no document of the "
                                 f"repository (write `docs/x.md §N`, or cite a public source "
                                 f"by its own section/table): {excerpt}")
            elif m.group("num") not in _sections(doc):
                found.append(f"{where}: {doc} has no section {m.group('num')}: {excerpt}")
    return found


def test_no_tracked_file_cites_a_document_outside_the_repository():
    tracked = _tracked()
    if not tracked:
        pytest.skip("not a git checkout: the tracked files are unknown")
    self_rel = SELF.relative_to(ROOT).as_posix()
    problems: list[str] = []
    for rel in tracked:
        if rel == self_rel:
            continue
        text = _text(rel)
        if text is not None:
            problems.extend(find_citations(rel, text, tracked))
    assert not problems, (f"{len(problems)} citation(s) of documents that are not in the "
                          "repository (state the fact and its public source instead):\n"
                          + "\n".join(problems))


# ---------------------------------------------------------------- the scanner itself

_FAKE_TREE = ("docs/loom.md", "docs/language.md", "README.md", "bgdsl/x.py")


@pytest.mark.parametrize(
    ("rel", "line", "rule"),
    [
        ("bgdsl/x.py", "# constants of loss-models" + ".md §1.5", "background note"),
        ("models/a.bg", "param J = 2 kg*m^2  # ld §6 #30 [E]", "background note"),
        ("solvers/y.py", "see /work/shared/reference/cosim-and-batch" + ".md", "background note"),
        ("tests/t.py", "run it as /tmp/venv/bin/python make.py", "absolute path"),
        ("docs/loom.md", "the notes in design-notes.md say so", "not a file of the repository"),
        ("bgdsl/x.py", "the regularisation of §4.6", "names no document"),
        ("bgdsl/x.py", "see docs/loom.md §9", "has no section 9"),
    ],
)
def test_scanner_flags(rel, line, rule, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "_sections",
                        lambda doc: frozenset({"1", "2", "3", "5.1", "19"}))
    hits = find_citations(rel, line, _FAKE_TREE)
    assert hits and all(h.startswith(f"{rel}:1:") for h in hits)
    assert any(rule in h for h in hits), hits


@pytest.mark.parametrize(
    ("rel", "line"),
    [
        ("bgdsl/x.py", "# the parameter's own value (docs/language.md §19)"),
        ("docs/loom.md", "read against `quick` (§5.1); see docs/language.md §19 and README.md"),
        ("bgdsl/x.py", "(docs/loom.md §3, §5.1)"),
        ("docs/loom.md", "writes out/msd/default/report.md and `comparison.md`"),
        ("tests/t.py", "tmp_path / 'out' / 'tmp/x'; https://example.org/home/a.md"),
        ("bgdsl/x.py", "SKF catalogue 10000 EN, table 2a; ISO/TR 14179-2"),
    ],
)
def test_scanner_accepts(rel, line, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "_sections",
                        lambda doc: frozenset({"1", "2", "3", "5.1", "19"}))
    monkeypatch.setattr(sys.modules[__name__], "_written_names",
                        lambda: frozenset({"report.md", "comparison.md"}))
    assert find_citations(rel, line, _FAKE_TREE) == []
