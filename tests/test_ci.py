"""`.ci/run` stays in step with what it claims: it runs ruff, then every benchmark's `--smoke` mode,
then the README's test command, in that order, and fails on the first failure.

Static checks of the script's text (running it is CI itself: a fresh venv and the whole suite).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CI = ROOT / ".ci" / "run"
BENCHMARKS = sorted(p.stem for p in (ROOT / "benchmarks").glob("*.py"))


def _ci_text() -> str:
    return CI.read_text(encoding="utf-8")


def _commands() -> list[str]:
    """The script's lines that run something (comments, blank lines and `step` headers left out)."""
    lines = [ln.strip() for ln in _ci_text().splitlines()]
    return [ln for ln in lines if ln and not ln.startswith(("#", "step ", "step()"))]


def _readme_test_command() -> str:
    """The pytest part of the README's test command (the shell block after "run the tests")."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"run the tests.*?```sh\n(.*?)\n```", readme, re.S | re.I)
    assert block, "README.md has no test command block"
    pytest_part = [part.strip() for part in block.group(1).split("&&") if part.strip().startswith("pytest")]
    assert len(pytest_part) == 1, block.group(1)
    return pytest_part[0]


def test_ci_script_is_executable_strict_bash():
    assert os.access(CI, os.X_OK)
    text = _ci_text()
    assert text.startswith("#!/usr/bin/env bash\n")
    assert "set -euo pipefail" in text  # any failing check ends the run with its exit code
    if shutil.which("bash"):
        subprocess.run(["bash", "-n", str(CI)], check=True, timeout=30)


def test_ci_runs_the_readme_test_command_last():
    command = _readme_test_command()
    cmds = _commands()
    runs = [i for i, c in enumerate(cmds) if c == command or c.startswith(command + " ")]
    assert runs, f"`.ci/run` does not run the README's test command `{command}`"
    assert not any(c.startswith("pytest") for c in cmds[runs[-1] + 1:])


def test_every_benchmark_has_a_smoke_mode_that_ci_runs():
    text = _ci_text()
    listed = re.search(r"^SMOKE_BENCHMARKS=\((.*?)\)$", text, re.M)
    assert listed, "`.ci/run` has no SMOKE_BENCHMARKS list"
    assert sorted(listed.group(1).split()) == BENCHMARKS
    for name in BENCHMARKS:
        source = (ROOT / "benchmarks" / f"{name}.py").read_text(encoding="utf-8")
        assert '"--smoke"' in source, f"benchmarks/{name}.py has no --smoke option"


@pytest.mark.parametrize("first, then", [("ruff check .", "mypy"), ("mypy", "lint-imports"),
                                         ("lint-imports", "benchmarks/"), ("benchmarks/", "pytest ")])
def test_ci_order(first: str, then: str):
    cmds = _commands()
    a = next(i for i, c in enumerate(cmds) if first in c)
    b = next(i for i, c in enumerate(cmds) if then in c)
    assert a < b, f"`{first}` must run before `{then}`"
