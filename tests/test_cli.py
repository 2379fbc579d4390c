"""The `bgdsl` command line, run as a user runs it: the installed console script in a subprocess.

Checks exit codes (0 clean, 1 model errors, 2 usage), that `--help` lists every subcommand that
`bgdsl.cli.build_parser()` registers, the concise and JSON diagnostic formats, that colour is only
used on a terminal, that an unreadable file is a diagnostic (not a traceback), and that a wheel
(a non-editable install) carries the grammar and can check a model.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from bgdsl import __version__
from bgdsl.cli import EXIT_MODEL, EXIT_OK, EXIT_USAGE, build_parser, main

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((REPO / "models" / "examples").glob("*.bg"))
BGDSL = Path(sys.executable).with_name("bgdsl")
ANSI = re.compile(r"\x1b\[[0-9;]*m")
TRACEBACK = "Traceback (most recent call last)"

BAD_MODEL = "model bad\nparam mass = 2 kgg\nM : I(mas)\n"  # EU001 at 2:16, ER001 at 3:7


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NO_COLOR", "FORCE_COLOR")}
    env["COLUMNS"] = "200"  # argparse wraps help to the terminal width; keep each entry on one line
    env.update(extra)
    return env


def run(*args: str | Path, cwd: Path | None = None, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BGDSL), *map(str, args)], capture_output=True, text=True, timeout=60,
                          cwd=cwd, env=_env(**env))


def _subcommands() -> dict[str, str | None]:
    """Every subcommand registered on the parser, with its one-line help."""
    parser = build_parser()
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert actions, "bgdsl has no subcommands"
    return {choice.dest: choice.help for a in actions for choice in a._choices_actions}


SUBCOMMANDS = _subcommands()


@pytest.fixture
def bad_file(tmp_path: Path) -> Path:
    path = tmp_path / "bad.bg"
    path.write_text(BAD_MODEL, encoding="utf-8")
    return path


def test_console_script_exists():
    assert BGDSL.is_file(), f"no console script next to {sys.executable}"


def test_version():
    r = run("--version")
    assert r.returncode == EXIT_OK, r.stderr
    assert re.fullmatch(r"bgdsl \d+\.\d+\.\d+\S*", r.stdout.strip()), r.stdout
    assert r.stdout.strip() == f"bgdsl {__version__}"


def test_help_lists_every_subcommand():
    r = run("--help")
    assert r.returncode == EXIT_OK, r.stderr
    flat = " ".join(r.stdout.split())
    assert "check" in SUBCOMMANDS
    for name, help_text in SUBCOMMANDS.items():
        assert help_text and help_text.strip(), f"subcommand `{name}` has no help line"
        assert "\n" not in help_text, f"help of `{name}` is not one line"
        # argparse may wrap a long line; compare with whitespace normalised
        assert f"{name} {' '.join(help_text.split())}" in flat, f"`{name}` is missing from --help:\n{r.stdout}"


@pytest.mark.parametrize("name", sorted(SUBCOMMANDS))
def test_subcommand_help(name: str, capsys):
    # in-process: the console script's own start-up is covered above; the parser is the same object
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == EXIT_OK
    out = capsys.readouterr().out
    assert out.startswith("usage: bgdsl " + name), out


def test_no_arguments_is_a_usage_error():
    r = run()
    assert r.returncode == EXIT_USAGE
    assert "usage:" in r.stdout + r.stderr
    assert TRACEBACK not in r.stderr


def test_unknown_option_is_a_usage_error():
    r = run("--no-such-option")
    assert r.returncode == EXIT_USAGE
    assert "unrecognized arguments: --no-such-option" in r.stderr
    assert TRACEBACK not in r.stderr


def test_check_unknown_option_is_a_usage_error(bad_file: Path):
    r = run("check", bad_file, "--format", "xml")
    assert r.returncode == EXIT_USAGE
    assert "invalid choice" in r.stderr


def test_check_examples_are_clean():
    # one console-script run for all of them (`check` takes several models; each process costs
    # the interpreter's start-up): clean means no error in any of them (warnings allowed, as before)
    r = run("check", *EXAMPLES)
    assert r.returncode == EXIT_OK, r.stderr
    assert "error[" not in r.stderr
    assert r.stderr.startswith(f"check ok: {len(EXAMPLES)} models, "), r.stderr


def test_examples_exist():
    assert len(EXAMPLES) >= 6


def test_check_bad_file_concise(bad_file: Path):
    r = run("check", "--format", "concise", "bad.bg", cwd=bad_file.parent)
    assert r.returncode == EXIT_MODEL
    assert r.stderr.splitlines() == [
        "bad.bg:2:16: error[EU001]: unknown unit `kgg` (help: did you mean `kg`?)",
        "bad.bg:3:7: error[ER001]: undefined name `mas` (help: did you mean `mass`?)",
    ], r.stderr
    assert r.stdout == ""


def test_check_bad_file_json(bad_file: Path):
    r = run("check", "--format", "json", bad_file)
    assert r.returncode == EXIT_MODEL
    records = [json.loads(line) for line in r.stderr.splitlines()]
    assert [(d["code"], d["location"]["line"], d["location"]["column"]) for d in records] == [
        ("EU001", 2, 16), ("ER001", 3, 7)]
    for d in records:
        assert isinstance(d, dict)
        assert {"severity", "code", "message", "location"} <= d.keys()
        assert d["severity"] == "error"
        assert isinstance(d["message"], str) and d["message"]
        assert {"file", "line", "column"} <= d["location"].keys()
        assert d["location"]["file"] == str(bad_file)
        assert isinstance(d["location"]["line"], int) and isinstance(d["location"]["column"], int)


def test_json_of_a_clean_model_is_empty():
    r = run("check", "--format", "json", EXAMPLES[0])
    assert r.returncode == EXIT_OK
    assert r.stderr.strip() == "" and r.stdout.strip() == ""


def test_full_format_shows_source_and_carets(bad_file: Path):
    r = run("check", bad_file)
    assert r.returncode == EXIT_MODEL
    assert "error[EU001]: unknown unit `kgg`" in r.stderr
    assert f"--> {bad_file}:2:16" in r.stderr
    assert "2 | param mass = 2 kgg" in r.stderr
    assert "check failed: 1 model, 2 errors" in r.stderr


def test_no_colour_when_stderr_is_not_a_tty(bad_file: Path):
    r = run("check", bad_file)
    assert r.returncode == EXIT_MODEL
    assert "error[EU001]" in r.stderr
    assert not ANSI.search(r.stderr + r.stdout), repr(r.stderr)


@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_colour_on_a_tty_unless_no_color(bad_file: Path):
    """The counterpart of the test above: on a terminal there is colour (so that test can fail),
    and NO_COLOR turns it off."""
    import pty

    def stderr_on_tty(**env: str) -> str:
        leader, follower = pty.openpty()
        try:
            proc = subprocess.Popen([str(BGDSL), "check", str(bad_file)], stdout=subprocess.PIPE,
                                    stderr=follower, env=_env(TERM="xterm", **env))
            os.close(follower)
            chunks = []
            while True:
                try:
                    chunk = os.read(leader, 4096)
                except OSError:  # EIO: the child closed the terminal
                    break
                if not chunk:
                    break
                chunks.append(chunk)
            proc.wait(timeout=60)
        finally:
            os.close(leader)
        return b"".join(chunks).decode("utf-8", "replace")

    assert ANSI.search(stderr_on_tty())
    no_color = stderr_on_tty(NO_COLOR="1")
    assert "error[EU001]" in no_color
    assert not ANSI.search(no_color)


def test_nonexistent_file_is_a_diagnostic(tmp_path: Path):
    missing = tmp_path / "no_such_model.bg"
    r = run("check", "--format", "concise", missing)
    assert r.returncode == EXIT_MODEL, r.stderr
    assert TRACEBACK not in r.stderr
    assert f"{missing}:1:1: error[ES009]: cannot read" in r.stderr


def test_directory_is_a_diagnostic(tmp_path: Path):
    r = run("check", "--format", "concise", tmp_path)
    assert r.returncode == EXIT_MODEL, r.stderr
    assert TRACEBACK not in r.stderr
    assert "error[ES009]" in r.stderr


def test_several_models_worst_exit_code(bad_file: Path):
    r = run("check", "--format", "concise", EXAMPLES[0], bad_file)
    assert r.returncode == EXIT_MODEL
    assert r.stderr.count("error[") == 2


def test_unknown_variant(tmp_path: Path):
    drivetrain = REPO / "models" / "examples" / "drivetrain.bg"
    r = run("check", "--format", "concise", "--variant", "heavy_lod", drivetrain)
    assert r.returncode == EXIT_MODEL
    assert "error[EV005]: model `drivetrain` has no variant `heavy_lod`" in r.stderr
    assert "did you mean `heavy_load`?" in r.stderr
    assert run("check", "--variant", "heavy_load", drivetrain).returncode == EXIT_OK


def test_binary_file(tmp_path: Path):
    path = tmp_path / "image.bg"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    r = run("check", "--format", "concise", path)
    assert r.returncode == EXIT_MODEL
    assert f"{path}:3:1: error[ES007]" in r.stderr
    assert TRACEBACK not in r.stderr


@pytest.mark.slow  # builds a wheel in an isolated build environment: 2-5 s with a warm pip cache, more without
def test_wheel_ships_the_grammar(tmp_path: Path):
    """A non-editable install must find the grammar: build the wheel, check that it holds
    `bgdsl/grammar/bgdsl.lark`, unpack it (a pure-Python wheel unpacked is an install) and check a
    model with that copy, away from the source tree."""
    out = tmp_path / "dist"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(REPO)],
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    (wheel,) = out.glob("bgdsl-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        assert "bgdsl/grammar/bgdsl.lark" in names, names
        shipped = zf.read("bgdsl/grammar/bgdsl.lark").decode("utf-8")
        assert shipped == (REPO / "grammar" / "bgdsl.lark").read_text(encoding="utf-8")
        site = tmp_path / "site"
        zf.extractall(site)
    probe = (
        "import sys, bgdsl, pathlib\n"
        "from bgdsl.compiler.check import check_file\n"
        "assert pathlib.Path(bgdsl.__file__).resolve().is_relative_to(pathlib.Path(sys.argv[1]).resolve()), "
        "bgdsl.__file__\n"
        "program, diags = check_file(sys.argv[2])\n"
        "assert program is not None and not diags, diags\n"
        "print('ok', program.name)\n"
    )
    env = _env(PYTHONPATH=str(site))
    r = subprocess.run([sys.executable, "-c", probe, str(site), str(EXAMPLES[0])], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.startswith("ok ")
