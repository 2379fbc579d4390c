"""docs/language.md stays true: its error-code table matches `bgdsl.codes.CODES`, and its examples check.

Conventions of the examples (fenced as ```bg):
  * a block whose first code line is a `model` or `library` header is a complete file and must
    check without errors, both with `bgdsl.compiler.check.check_file` (the front end) and with
    the command `bgdsl check` (which goes on to causality for every variant); warnings are allowed;
  * a block whose first line is `# error: CODE` shows a mistake, and `bgdsl check` must report CODE;
  * `# file: PATH` (among the leading comments) is where the block is written, relative to the
    examples folder; that is how models import the libraries shown elsewhere on the page.
    Without it a block is written to `NAME.bg` after its header name;
  * a block without a header is a fragment and must say so: its first line is `# fragment`;
  * a ```csv block whose first line is `# file: PATH` is a table file (docs/language.md §22), written there (its
    `#` lines are comments to the table reader).
A library cannot be checked on its own (ER010), so it is checked through a one-line model that
imports it. All library blocks are written before any block is checked.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from bgdsl.cli import main as bgdsl_main
from bgdsl.codes import CODES
from bgdsl.compiler.check import check_file

DOC = Path(__file__).resolve().parents[1] / "docs" / "language.md"
TEXT = DOC.read_text(encoding="utf-8")

_FENCE = re.compile(r"^```(?P<lang>[\w-]*)[ \t]*\n(?P<body>.*?)^```[ \t]*$", re.M | re.S)
_HEADER = re.compile(r"^(?P<kind>model|library)\s+(?P<name>[A-Za-z_][A-Za-z_0-9]*)")
_ERROR = re.compile(r"^#\s*error:\s*(?P<code>[A-Z]{2}\d{3})\b")
_FILE = re.compile(r"^#\s*file:\s*(?P<path>\S+)")
_ROW = re.compile(r"^\|\s*`(?P<code>[A-Z]{2}\d{3})`\s*\|(?P<title>.*?)(?<!\\)\|(?P<example>.*)\|\s*$")


# ---------------------------------------------------------------- the error-code table


def _code_table() -> list[tuple[str, str, str]]:
    """(code, title, example) for each row of the table in the section `Error codes`."""
    m = re.search(r"^## [\d.]*\s*Error codes\s*$(?P<body>.*?)(?=^## |\Z)", TEXT, re.M | re.S)
    assert m, "docs/language.md has no `## … Error codes` section"
    rows = []
    for line in m.group("body").splitlines():
        row = _ROW.match(line)
        if row:
            rows.append((row.group("code"), row.group("title").strip(), row.group("example").strip()))
    return rows


def _plain(cell: str) -> str:
    return cell.replace("\\|", "|").strip()


def test_every_code_is_documented_once():
    rows = _code_table()
    documented = [code for code, _, _ in rows]
    duplicates = sorted({c for c in documented if documented.count(c) > 1})
    assert not duplicates, f"codes listed more than once in docs/language.md: {duplicates}"
    missing = sorted(set(CODES) - set(documented))
    assert not missing, f"codes in bgdsl.codes.CODES but not in the table of docs/language.md: {missing}"
    unknown = sorted(set(documented) - set(CODES))
    assert not unknown, f"codes in docs/language.md but not in bgdsl.codes.CODES: {unknown}"


def test_code_titles_and_examples():
    for code, title, example in _code_table():
        assert _plain(title) == CODES[code], f"{code}: the table says {title!r}, codes.py {CODES[code]!r}"
        assert example, f"{code}: the table gives no example of what triggers it"


# ---------------------------------------------------------------- the examples


@dataclass(frozen=True)
class Block:
    index: int  # position among the ```bg blocks
    line: int  # line of the opening fence in docs/language.md
    text: str
    kind: str | None  # "model" | "library" | None (fragment)
    name: str | None
    expect: str | None  # the code of a `# error: CODE` block
    path: str | None  # where it is written, relative to the examples folder

    @property
    def id(self) -> str:
        return f"{self.index:02d}-{self.name or 'fragment'}"


def _blocks() -> list[Block]:
    out = []
    for i, m in enumerate(b for b in _FENCE.finditer(TEXT) if b.group("lang") == "bg"):
        text = m.group("body")
        lines = text.splitlines()
        first = lines[0] if lines else ""
        expect = _ERROR.match(first)
        path = None
        header = None
        for line in lines:
            stripped = line.strip()
            if not stripped:
                continue
            if stripped.startswith("#"):
                f = _FILE.match(stripped)
                if f and path is None:
                    path = f.group("path")
                continue
            header = _HEADER.match(stripped)
            break
        kind = header.group("kind") if header else None
        name = header.group("name") if header else None
        if header and path is None:
            path = f"{name}.bg"
        out.append(Block(i, TEXT.count("\n", 0, m.start()) + 1, text, kind, name,
                         expect.group("code") if expect else None, path))
    return out


BLOCKS = _blocks()
FILES = [b for b in BLOCKS if b.kind is not None]


def test_examples_exist_and_are_marked():
    assert len(FILES) >= 10, "docs/language.md should show complete, checked examples"
    paths = [b.path for b in FILES]
    assert len(paths) == len(set(paths)), "two examples would be written to the same file"
    for b in BLOCKS:
        if b.kind is None:
            assert b.text.lstrip().startswith("# fragment"), (
                f"docs/language.md:{b.line}: a ```bg block without a header must start with `# fragment`")
        if b.expect is not None:
            assert b.expect in CODES, f"docs/language.md:{b.line}: `# error: {b.expect}` is not a known code"


def _data_files() -> list[tuple[str, str]]:
    """(path, text) of the ```csv blocks that name their file."""
    out = []
    for m in _FENCE.finditer(TEXT):
        f = _FILE.match(m.group("body"))
        if m.group("lang") == "csv" and f:
            out.append((f.group("path"), m.group("body")))
    return out


@pytest.fixture(scope="module")
def examples(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("language_examples")
    for path, text in _data_files():
        target = root / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text, encoding="utf-8")
    for b in FILES:
        target = root / b.path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(b.text, encoding="utf-8")
    return root


def _checked_file(block: Block, root: Path) -> Path:
    if block.kind == "model":
        return root / block.path
    importer = root / f"_imports_{block.name}.bg"
    importer.write_text(f'model imports_{block.name}\nimport "{block.path}"\n', encoding="utf-8")
    return importer


def _bgdsl_check(path: Path, capsys) -> tuple[int, list[dict]]:
    """Run `bgdsl check --format json PATH`: (exit code, the diagnostics as dicts)."""
    capsys.readouterr()
    rc = bgdsl_main(["check", "--format", "json", str(path)])
    err = capsys.readouterr().err
    return rc, [json.loads(line) for line in err.splitlines() if line.startswith("{")]


def _show(diags: list[dict]) -> str:
    return "\n".join(f"{(d.get('location') or {}).get('line')}: {d['severity']}[{d['code']}]: {d['message']}"
                     for d in diags)


@pytest.mark.parametrize("block", FILES, ids=[b.id for b in FILES])
def test_example_checks(block: Block, examples: Path, capsys):
    path = _checked_file(block, examples)
    where = f"the example at docs/language.md:{block.line}"
    rc, diags = _bgdsl_check(path, capsys)
    if block.expect is None:
        _program, front = check_file(path)
        errors = [f"{d.span}: {d.code}: {d.message}" for d in front if d.is_error]
        assert not errors, f"{where} should check clean:\n" + "\n".join(errors)
        assert rc == 0, f"{where} should pass `bgdsl check` (exit {rc}):\n" + _show(diags)
    else:
        codes = {d["code"] for d in diags}
        assert block.expect in codes, (
            f"{where} is marked `# error: {block.expect}`, but `bgdsl check` reports "
            f"{sorted(codes) or 'nothing'}:\n" + _show(diags))
        assert rc == 1, f"{where}: `bgdsl check` should exit 1 for an error, not {rc}"


def test_user_bearing_fidelity_runs_in_the_c_back_end(examples: Path, tmp_path, monkeypatch, capsys):
    """The Palmgren bearing of docs/language.md §22, a user's own fidelity in a library outside the repository with its
    measured correction table, selected by a variant's `use`: it runs in compiled C, and the
    bearings dissipate energy in it (and none in the default, ideal fidelity)."""
    monkeypatch.chdir(tmp_path)  # the table is found relative to the library, not to the cwd
    out = tmp_path / "out"
    model = str(examples / "palmgren_demo.bg")
    assert bgdsl_main(["run", model, "-o", str(out)]) == 0
    assert bgdsl_main(["run", model, "--variant", "measured", "-o", str(out)]) == 0
    capsys.readouterr()
    summaries = {v: json.loads((out / "palmgren_demo" / v / "summary.json").read_text())
                 for v in ("default", "measured")}
    assert summaries["measured"]["solver"]["backend"] == "C (RK45)", summaries["measured"]["solver"]
    assert summaries["measured"]["by_category"]["bearings"]["dissipated_J"] > 0
    assert summaries["default"]["by_category"].get("bearings", {}).get("dissipated_J", 0.0) == 0.0
