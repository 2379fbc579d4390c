"""The rapier drive under the co-simulation master with the 1D model, against Exudyn alone.

Rows, for the rigid and the flexible mechanism at 1 ms macro steps:
  exudyn alone    the Exudyn model stepped directly (benchmarks/mechanism.py, loop 1);
  bgdsl cosim     `tests/models/mechanism/cosim_rigid.bg` run by bgdsl: the generated 1D model
                  (drive, compliant shaft, six joint dampers) as an OdeUnit, the mechanism as its
                  unit, Gauss-Seidel, linear extrapolation, the energy ledger and coupling residuals;
and the coupling overhead = (the mechanism unit's time + the master's own time per macro step) / (µs
per step of Exudyn alone), target ≤ 2×; the 1D model's integration is shown apart (it is the
model's own cost), and the real-time factor (wall / simulated time) of the whole 1 s run. Timings on a shared 2-core VM
vary by ±30 %; the median of --repeat runs is shown.

    python benchmarks/cosim_mechanism.py [--repeat 3] [--smoke]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import mechanism as mb  # noqa: E402  (benchmarks/mechanism.py)

from bgdsl.compiler.pipeline import compile_model  # noqa: E402
from bgdsl.runner.simulate import run_variant  # noqa: E402

MODEL = ROOT / "tests" / "models" / "mechanism" / "cosim_rigid.bg"


def exudyn_alone(variant: str, n: int) -> float:
    """Seconds per step of the same mechanism (as the model configures it) stepped directly."""
    from bgdsl.runner.cosim import _mechanism_unit

    cm = compile_model(MODEL, variant)
    (spec,) = cm.graph.cosim.values()
    return mb.loop_exudyn(_mechanism_unit(spec), n) / n


def bgdsl_run(variant: str, t_end: float) -> dict[str, float]:
    """Wall times per macro step of one bgdsl co-simulation run, split by who spent them."""
    cm = compile_model(MODEL, variant)
    settings = {**cm.graph.settings, "t_end": t_end}
    cm = dataclasses.replace(cm, graph=dataclasses.replace(cm.graph, settings=settings))
    t0 = time.perf_counter()
    run = run_variant(cm, None)
    wall = time.perf_counter() - t0
    assert run.ok, run.failure_text()
    st = run.cosim.master.stats
    n = st.macro_steps
    return {"wall": wall, "steps": n, "mech": st.unit_wall_s["mech"] / n, "model": st.unit_wall_s["model"] / n,
            "master": st.master_wall_s / n}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--smoke", action="store_true", help="50 ms, one repeat")
    args = ap.parse_args()
    t_end = 0.05 if args.smoke else 1.0
    repeat = 1 if args.smoke else args.repeat
    n = round(t_end / 1e-3)
    print(f"# rapier drive under the master vs Exudyn alone, 1 ms macro steps, {t_end:g} s, median of {repeat}\n")
    print("| mechanism | Exudyn alone µs/step | mechanism unit under the master µs/step | master µs/step "
          "| coupling overhead (unit + master) / alone | 1D model µs/step | real-time factor of the whole run |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for kind, variant in (("rigid", "rigid"), ("flexible", "flexible")):
        alone = statistics.median(exudyn_alone(variant, n) for _ in range(repeat))
        runs = [bgdsl_run(variant, t_end) for _ in range(repeat)]
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        overhead = (med["mech"] + med["master"]) / alone
        print(f"| {kind} | {alone * 1e6:.0f} | {med['mech'] * 1e6:.0f} | {med['master'] * 1e6:.0f} | "
              f"{overhead:.2f}× | {med['model'] * 1e6:.0f} | {med['wall'] / t_end:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
