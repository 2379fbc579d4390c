"""The Python API (bgdsl.api, docs/api.md): the documented example runs as written, and the API
gives what `bgdsl run` gives.

The example's own assertion checks the damper's energy against ½·k·q0² (docs/api.md says why
the tolerance); here it is run as a script from the repository root, as a reader would.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from bgdsl import api

REPO = Path(__file__).resolve().parents[1]
MSD = REPO / "models" / "examples" / "msd.bg"


def test_docs_example_runs(tmp_path):
    text = (REPO / "docs" / "api.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    done = subprocess.run([sys.executable, str(script)], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "damper: 0.99995" in done.stdout  # the run's own number, printed by the example


def test_api_matches_stored_files_and_units(tmp_path):
    result = api.load(MSD).run(set={"k": 200.0}, out=tmp_path)  # a number: SI units (N/m)
    doc = json.loads((tmp_path / "msd" / "default" / "summary.json").read_text(encoding="utf-8"))
    assert result.summary == doc and result.ok
    assert result.units["K.q"] == "m" and result.timeseries.attrs["units"]["M.f"] == "m/s"
    assert result.energy.attrs["units"]["dissipated_J"] == "J"
    assert result.energy["dissipated_J"].sum() == pytest.approx(doc["totals"]["dissipated_J"], rel=1e-9)
    assert api.open_run(result.directory).summary == doc


def test_api_errors_are_model_errors(tmp_path):
    with pytest.raises(api.ModelError, match="ER096"):
        api.load(MSD).run(set={"kk": "1 N/m"}, out=tmp_path)
