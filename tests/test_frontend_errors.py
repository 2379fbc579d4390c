"""Front-end diagnostics: one bad input per case, checked for its code and the exact `line:col`.

The cases live in `tests/cases/frontend/`: a `NAME.bg` file is a one-file case, a `NAME/` folder a
multi-file case whose root is `NAME/main.bg` (imports). Expectations are comments in the case files:

    # E: ES004 @ 3:11                      an error with this code whose primary span starts at 3:11
    # E: ER004 @ b.bg:3:8 | msg: a → b     ... in another file of the case, with a message substring
    # W: WR001 @ 4:7 | help: did you mean   a warning; `msg:`, `help:` and `label:` check substrings
    # E: EU003 @ 4:20 | note: drag.bg:5:35  a note of the diagnostic points at this place
    # VARIANT: heavy                        check the model with `--variant heavy`

The diagnostics reported must be exactly the expected ones (no more, no fewer), so a case also
catches cascading or duplicated diagnostics. Files that cannot carry a comment (the empty file)
have their expectations in `UNCOMMENTABLE` below.

The cases in `tests/cases/userline/` are checked as `bgdsl check` does: the front end, then (when
it finds no error) the compilation of the model as written and of every variant, whose errors and
warnings inside component instances must point at the user's line.
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from bgdsl.codes import CODES
from bgdsl.compiler.check import check_file
from bgdsl.diagnostics import Diagnostic, render_concise
from bgdsl.source import SourceFile

CASES_DIR = Path(__file__).parent / "cases" / "frontend"
USERLINE_DIR = Path(__file__).parent / "cases" / "userline"

_EXPECT = re.compile(r"#\s*(?P<sev>[EW]):\s*(?P<code>[A-Z]{2}\d{3})\s*@\s*(?:(?P<file>[^:\s|]+):)?"
                     r"(?P<line>\d+):(?P<col>\d+)(?P<rest>[^\r\n]*)")
_VARIANT = re.compile(r"#\s*VARIANT:\s*(\S+)")


@dataclass(frozen=True)
class Expect:
    severity: str  # "error" | "warning"
    code: str
    file: str  # relative to the case folder
    line: int
    column: int
    checks: tuple[tuple[str, str], ...] = ()  # ("msg" | "help" | "label", substring)

    def key(self) -> tuple[str, str, str, int, int]:
        return (self.severity, self.code, self.file, self.line, self.column)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}: {self.severity}[{self.code}]"


#: Cases whose file cannot hold an expectation comment.
UNCOMMENTABLE: dict[str, list[Expect]] = {
    "empty.bg": [Expect("error", "ES008", "empty.bg", 1, 1, (("help", "model NAME"),))],
}

#: Every problem the brief lists must have at least one case (keeps the table complete).
REQUIRED_CODES = {
    "ES001", "ES002", "ES003", "ES004", "ES006", "ES007", "ES008", "ES010",
    "EU001", "EU002", "ER001", "ER002", "ER003", "ER004", "ER005", "ER006",
    "EV001", "EV002", "EV003", "EV005",
}


@dataclass(frozen=True)
class Case:
    name: str
    path: Path  # the case file or folder in the repository
    root: str  # the file to check, relative to the case folder
    expected: tuple[Expect, ...]
    variant: str | None
    compile: bool = False  # also compile every variant (the userline cases)


def _parse_expectations(text: str, file: str) -> tuple[list[Expect], str | None]:
    expects: list[Expect] = []
    variant = None
    for line in text.splitlines():
        m = _EXPECT.search(line)
        if m:
            checks = []
            for part in m.group("rest").split("|")[1:]:
                key, _, value = part.partition(":")
                assert key.strip() in ("msg", "help", "label", "note"), f"bad expectation check {part!r} in {file}"
                checks.append((key.strip(), value.strip()))
            expects.append(Expect("error" if m.group("sev") == "E" else "warning", m.group("code"),
                                  m.group("file") or file, int(m.group("line")), int(m.group("col")),
                                  tuple(checks)))
        v = _VARIANT.search(line)
        if v:
            variant = v.group(1)
    return expects, variant


def _collect(directory: Path = CASES_DIR) -> list[Case]:
    cases = []
    for path in sorted(directory.iterdir()):
        if path.is_dir():
            files, root = sorted(path.rglob("*.bg")), "main.bg"
            assert (path / root).is_file(), f"multi-file case {path.name} needs a main.bg"
        elif path.suffix == ".bg":
            files, root = [path], path.name
        else:
            continue
        expected: list[Expect] = []
        variant = None
        for f in files:
            # Expectations are ASCII comments; the undecodable bytes of the binary and latin-1 cases
            # do not matter for reading them.
            exp, var = _parse_expectations(f.read_bytes().decode("utf-8", "replace"),
                                           f.relative_to(path).as_posix() if path.is_dir() else f.name)
            expected += exp
            variant = variant or var
        expected += UNCOMMENTABLE.get(path.name, [])
        cases.append(Case(path.stem if path.is_file() else path.name, path, root, tuple(expected), variant,
                          directory == USERLINE_DIR))
    return cases


CASES = _collect() + _collect(USERLINE_DIR)


def _where(diag: Diagnostic, case_dir: Path) -> tuple[str, int, int]:
    assert diag.span is not None, f"diagnostic without a location: {render_concise(diag)}"
    file = Path(diag.span.path).resolve()
    try:
        shown = file.relative_to(case_dir.resolve()).as_posix()
    except ValueError:
        shown = str(file)
    return shown, diag.span.line, diag.span.column


def _run(case: Case, tmp_path: Path) -> tuple[Path, list[Diagnostic]]:
    """Copy the case into tmp_path (so that nothing outside it can be imported) and check it."""
    work = tmp_path / case.path.name
    if case.path.is_dir():
        shutil.copytree(case.path, work)
        case_dir = work
    else:
        shutil.copyfile(case.path, work)
        case_dir = tmp_path
    program, diags = check_file(case_dir / case.root, case.variant)
    if case.compile and program is not None and not any(d.is_error for d in diags):
        from bgdsl.compiler.pipeline import check_variants

        diags = [*diags, *check_variants(program)]
    return case_dir, diags


def test_cases_are_found():
    assert len(CASES) >= 25, [c.name for c in CASES]
    for case in CASES:
        assert case.expected, f"case {case.name} has no `# E:` expectation"
        for e in case.expected:
            assert e.code in CODES, f"case {case.name}: unknown code {e.code}"


def test_every_required_problem_has_a_case():
    covered = {e.code for c in CASES for e in c.expected}
    assert covered >= REQUIRED_CODES, f"no case for {sorted(REQUIRED_CODES - covered)}"


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_frontend_error(case: Case, tmp_path: Path):
    case_dir, diags = _run(case, tmp_path)
    shown = "\n".join(render_concise(d) for d in diags) or "(no diagnostics)"
    got = sorted((d.severity.value, d.code, *_where(d, case_dir)) for d in diags)
    want = sorted(e.key() for e in case.expected)
    assert got == want, f"reported:\n{shown}\nexpected:\n" + "\n".join(map(str, case.expected))
    for e in case.expected:
        diag = next(d for d in diags if (d.severity.value, d.code, *_where(d, case_dir)) == e.key())
        for what, needle in e.checks:
            if what == "note":
                places = [":".join(map(str, _where(n, case_dir))) for n in diag.notes if n.span is not None]
                assert any(p.endswith(needle) for p in places), f"{e}: no note at {needle} (notes at {places})"
                continue
            text = {"msg": diag.message, "help": diag.help, "label": diag.label}[what] or ""
            assert needle in text, f"{e}: {what} {text!r} does not contain {needle!r}"


def test_source_argument_gives_the_same_diagnostics(tmp_path: Path):
    """`check_file(path, source=...)` (text already in memory) reports what reading the file does."""
    text = (CASES_DIR / "three_errors.bg").read_text(encoding="utf-8")
    path = tmp_path / "three_errors.bg"
    path.write_text(text, encoding="utf-8")
    _, from_disk = check_file(path)
    _, from_memory = check_file(path, source=SourceFile(str(path), text))
    assert [render_concise(d) for d in from_memory] == [render_concise(d) for d in from_disk]
    assert len(from_disk) == 3


def test_syntax_errors_are_capped(tmp_path: Path):
    """Many broken lines: recovery reports several, but stops at MAX_SYNTAX_ERRORS."""
    from bgdsl.constants import MAX_SYNTAX_ERRORS

    path = tmp_path / "many.bg"
    path.write_text("model many\n" + "".join(f"param p{i} = = 1\n" for i in range(30)), encoding="utf-8")
    _, diags = check_file(path)
    assert [d.code for d in diags] == ["ES001"] * MAX_SYNTAX_ERRORS
    assert [d.span.line for d in diags] == list(range(2, 2 + MAX_SYNTAX_ERRORS))


@pytest.mark.parametrize(("text", "hinted"), [
    ("model m\nparam y = (1\n", [True]),
    ("model m\nM : I(1 kg\nparam z = 3\n", [True]),
    ("model m\nparam x = 1 2\n", [False]),  # `)` is a lookahead of that parser state, yet no `(` is open
    ("model m\nparam x = max(1, 2) 3\n", [False]),
    ("model m\nparam x = 1 \"a doc\" \"a second doc\"\n", [False]),
    # the second error comes after recovery blanked the first statement, whose `(` is not open any more
    ("model m\nM : I(1 kg\nparam z = 3\nparam y = 1 2\n", [True, False]),
])
def test_open_paren_hint_only_when_a_paren_is_open(text: str, hinted: list[bool], tmp_path: Path):
    path = tmp_path / "paren.bg"
    path.write_text(text, encoding="utf-8")
    _, diags = check_file(path)
    assert [d.code for d in diags] == ["ES001"] * len(hinted)
    assert [("`(` left open" in (d.help or "")) for d in diags] == hinted, [d.help for d in diags]


def test_min_and_max_of_one_argument(tmp_path: Path):
    """`min(x)` is `x` (the language allows 1 to 16 arguments); it used to raise TypeError."""
    path = tmp_path / "minmax.bg"
    path.write_text("model mm\nparam a = -min(0)\nparam m = max(2 kg)\nparam n = min(3 kg, m, 5 kg)\n"
                    "M : I(m)\nN : I(n)\nv : 1\nv -> M\nv -> N\nparam bad = min(1 kg, 1 m)\n", encoding="utf-8")
    _, diags = check_file(path)
    assert [(d.code, d.span.line) for d in diags] == [("EU002", 10)]


# ---------------------------------------------------------------- scale: long chains, many variants
# Generated models can be long. These once crashed with RecursionError (parameter chains of ~200)
# or took seconds to minutes (following `extends` from every variant with a list of those seen).


def _check_text(tmp_path: Path, text: str) -> list[Diagnostic]:
    """Check a generated model. No wall-clock bound is asserted (it would depend on the machine and
    its load): a return to quadratic behaviour shows in `pytest --durations` and in
    benchmarks/frontend.py; the sizes here keep the recursion and the diagnostics honest."""
    path = tmp_path / "scale.bg"
    path.write_text(text, encoding="utf-8")
    _, diags = check_file(path)
    return diags


@pytest.mark.parametrize("n", [250, 3000])
def test_long_parameter_chain(tmp_path: Path, n: int):
    # A factor 1.01 per link: 2 per link would overflow double precision past ~1000 links (EU003).
    text = "model chain\n" + "".join(f"param p{i} = 1.01 * p{i + 1}\n" for i in range(n)) + f"param p{n} = 1 kg\n"
    diags = _check_text(tmp_path, text)
    assert diags == [], [render_concise(d) for d in diags]


def test_long_chain_to_an_error_reports_it_once_where_it_is(tmp_path: Path):
    n = 1000
    text = "model chain\n" + "".join(f"param p{i} = p{i + 1}\n" for i in range(n)) + f"param p{n} = 3 kgg\n"
    diags = _check_text(tmp_path, text)
    assert [(d.code, d.span.line, d.span.column) for d in diags] == [("EU001", n + 2, 17)]


def test_long_chain_into_a_cycle(tmp_path: Path):
    n = 1000
    text = "model chain\n" + "".join(f"param p{i} = p{i + 1}\n" for i in range(n)) + f"param p{n} = p{n}\n"
    diags = _check_text(tmp_path, text)
    assert [(d.code, d.span.line, d.span.column) for d in diags] == [("EU004", n + 2, 7)]


def test_parameter_cycle_too_long_to_follow_is_a_diagnostic(tmp_path: Path):
    n = 2000
    text = "model ring\n" + "".join(f"param p{i} = p{(i + 1) % n}\n" for i in range(n))
    diags = _check_text(tmp_path, text)
    assert diags, "a cycle must be reported"
    assert {d.code for d in diags} <= {"EU003", "EU004"}
    assert all(d.span is not None and d.span.text.startswith("p") for d in diags)


def test_variant_override_of_a_long_chain(tmp_path: Path):
    n = 1000
    text = ("model chain\n" + "".join(f"param p{i} = p{i + 1}\n" for i in range(n)) + f"param p{n} = 1 kg\n"
            "variant heavy\n  set p0 = 2 * p0\n  set p1 = 2 m\nend\n")
    diags = _check_text(tmp_path, text)
    assert [(d.code, d.span.line) for d in diags] == [("EU002", n + 5)]


@pytest.mark.parametrize("cyclic", [False, True])
def test_many_variants(tmp_path: Path, cyclic: bool):
    n = 2000
    target = (lambda i: (i + 1) % n) if cyclic else (lambda i: i + 1)
    text = "model many\n" + "".join(f"variant v{i} extends v{target(i)}\nend\n" for i in range(n))
    diags = _check_text(tmp_path, text)
    if cyclic:
        assert [d.code for d in diags] == ["EV002"] * n
        assert diags[0].message.startswith("variant inheritance cycle: v0 → v1 → v2")
    else:
        assert [(d.code, d.span.line, d.span.column) for d in diags] == [("EV001", 2 * n, 23)]
