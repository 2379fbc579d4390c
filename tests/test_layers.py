"""The import layers of pyproject.toml's [tool.importlinter] hold: bgdsl's packages import only what
stands below them, solvers/ imports nothing of bgdsl, and no modules or packages import each other in
a cycle. An upward import (say `bgdsl.compiler` importing `bgdsl.runner`) fails this test, naming the
import chain; the fix is to move the shared piece down, not to add an exception."""

from __future__ import annotations

from pathlib import Path

import pytest

importlinter_cli = pytest.importorskip("importlinter.cli")

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def test_import_contracts_are_kept(capsys):
    code = importlinter_cli.lint_imports(config_filename=str(PYPROJECT), no_cache=True)
    out = capsys.readouterr().out
    assert code == 0, out
