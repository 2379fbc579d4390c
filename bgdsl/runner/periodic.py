"""Running a variant until cyclic steady state, when its `simulate` block asks for it.

Contract: `run_cycles(cm, directory, fmt, timeout)` returns (VariantRun, Ledger). Without
`simulate { steady { … } }` it is one run to `t_end`. With it, the run is integrated again from the
start to a longer end time (the output step kept) until bgdsl.energy.cycles finds steady state or
the run holds `max_cycles` whole cycles: each attempt ends on a whole number of cycles (a period
cycle exactly, an angle cycle at the period estimated so far plus half a period). Integrating from
the start again, rather than continuing from the last state, keeps one code path for the Python,
the C and the co-simulated back ends; it costs at most about the last attempt once more, since
each attempt asks for at least half as many cycles again. A failed attempt ends the loop.
"""

from __future__ import annotations

import math
from pathlib import Path

from bgdsl.energy.cycles import Cycles, CycleSpec, analyse, cycle_spec
from bgdsl.energy.ledger import Ledger, build_ledger
from bgdsl.energy.window import StoredRun
from bgdsl.runner.simulate import VariantRun, run_variant


def stored_of(run: VariantRun, ledger: Ledger) -> StoredRun:
    """The stored-run view of a run still in memory (what the analysis of a run directory reads)."""
    from bgdsl.report.data import energy_frame, instance_dict

    graph = run.compiled.graph
    summary = {"fidelity": {n: instance_dict(i) for n, i in graph.instances.items()},
               "ledger": {"method": ledger.method}}
    return StoredRun(run.directory, run.table, energy_frame(ledger), summary)


def cycles_of(run: VariantRun, ledger: Ledger) -> Cycles | None:
    """The per-cycle analysis of a run whose model declares a cycle (None otherwise)."""
    spec = cycle_spec(run.compiled.graph.settings)
    return None if spec is None else analyse(stored_of(run, ledger), spec)


def _next_end(spec: CycleSpec, cycles: Cycles, t0: float, t_end: float) -> float:
    count = cycles.count
    assert spec.steady is not None  # only a run to steady state is extended
    target = min(spec.steady.max_cycles, max(count + spec.last, math.ceil(1.5 * count)))
    if spec.period is not None:
        return t0 + target * spec.period
    if count == 0:
        return t0 + 2 * (t_end - t0)
    period = (cycles.boundaries[-1] - t0) / count
    return t0 + (target + 0.5) * period


def run_cycles(cm, directory: str | Path | None, fmt: str = "csv",
               timeout: float | None = None) -> tuple[VariantRun, Ledger]:
    """See the module contract."""
    run = run_variant(cm, None, fmt=fmt, directory=directory, timeout=timeout)
    ledger = build_ledger(cm, run.ode, run.table, run.cosim_energy)
    spec = cycle_spec(cm.graph.settings)
    if spec is None or spec.steady is None:
        return run, ledger
    overrides = {"output_step": run.settings.output_step}
    while run.ok:
        cycles = analyse(stored_of(run, ledger), spec)
        if cycles.steady_at is not None or cycles.count >= spec.steady.max_cycles:
            break
        t_end = _next_end(spec, cycles, run.settings.t_start, run.settings.t_end)
        run = run_variant(cm, None, {**overrides, "t_end": t_end}, fmt=fmt, directory=directory, timeout=timeout)
        ledger = build_ledger(cm, run.ode, run.table, run.cosim_energy)
    return run, ledger
