"""The front-end benchmark still runs: `benchmarks/frontend.py --smoke` exits 0.

No timing is asserted (CI machines vary); the benchmark itself aborts when its generated model
does not check clean, so this also keeps the generator in step with the language."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "frontend.py"


def test_frontend_benchmark_smoke() -> None:
    proc = subprocess.run([sys.executable, str(SCRIPT), "--smoke"], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "elements" in proc.stdout  # the table was printed
