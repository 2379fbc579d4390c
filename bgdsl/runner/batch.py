"""Batches: variants × parameter sweeps of one model, run unattended, with nothing lost.

Contract: `plan(model, variants, sweeps, uses, out_root, fmt)` checks the model once (front end)
and returns the jobs — one per variant and sweep point (full factorial over the sweeps) — or raises
`BatchError` with a message a person can act on (unknown variant, unknown parameter, a sweep value
whose dimension differs from the parameter's). `run_batch(...)` runs them with an executor and a
progress display, then writes the study report from the stored job records only.

Sweep syntax (command line and study files): `NAME=START..STOP:N` (N values, linear, ends
included) or `NAME=a,b,c`; values are .bg expressions with units (`600 rpm..700 rpm:3`,
`0.5 kg*m^2,0.8 kg*m^2`), converted to SI once. A batch has at most `MAX_BATCH_JOBS` jobs
(variants × sweep points): a larger sweep is refused (EX031) before any value is computed.
"""

from __future__ import annotations

import itertools
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bgdsl.runner.jobs import BatchError, Job, files_hash, point_label
from bgdsl.units import Quantity

#: Most jobs in one batch: each job is a process of a second or more, so 100,000 jobs are days of
#: computing already; a typo in N (`:1000000000`) must not allocate the points.
MAX_BATCH_JOBS = 100_000


def _too_many(what: str, key: str | None = None) -> BatchError:
    return BatchError(f"{what} more jobs than the limit of {MAX_BATCH_JOBS} (split the study, or "
                      "coarsen the sweep)", key, "EX031")


@dataclass(frozen=True)
class Sweep:
    name: str
    values: tuple[Quantity, ...]
    text: str


def parse_value(text: str) -> Quantity:
    """A .bg expression with units (constants only) → Quantity in SI."""
    from bgdsl.compiler.expr import ExprError
    from bgdsl.compiler.scope import ParamScope
    from bgdsl.source import SourceFile
    from bgdsl.syntax.parser import parse_source

    if "\n" in text:
        raise BatchError(f"sweep value {text!r} spans lines")
    module, diags = parse_source(SourceFile("<sweep>", f"model sweep\nparam v = {text}\n"))
    if module is None or any(d.is_error for d in diags):
        raise BatchError(f"cannot read sweep value {text!r}: write a number with an optional unit, e.g. `600 rpm`")
    param = module.body[0]
    try:
        value = ParamScope({"v": param}).value("v")
    except ExprError as exc:
        raise BatchError(f"sweep value {text!r}: {exc.message}") from None
    if not isinstance(value, Quantity):
        raise BatchError(f"sweep value {text!r} is not a number")
    return value


def parse_sweep(text: str) -> Sweep:
    name, sep, rhs = text.partition("=")
    name = name.strip()
    if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z_0-9]*", name) or not rhs.strip():
        raise BatchError(f"sweep {text!r}: write NAME=START..STOP:N or NAME=a,b,c")
    m = re.fullmatch(r"(.+?)\.\.(.+):\s*(\d+)\s*", rhs)
    if m:
        digits = m.group(3).lstrip("0") or "0"
        if len(digits) > len(str(MAX_BATCH_JOBS)) or int(digits) > MAX_BATCH_JOBS:
            raise _too_many(f"sweep {text!r} asks for")
        start, stop, n = parse_value(m.group(1).strip()), parse_value(m.group(2).strip()), int(digits)
        if start.dim != stop.dim:
            raise BatchError(f"sweep {text!r}: start and stop have different units ({start.dim}, {stop.dim})")
        if n < 2:
            raise BatchError(f"sweep {text!r}: a range needs N ≥ 2 points")
        values = tuple(Quantity(float(v), start.dim) for v in np.linspace(start.value, stop.value, n))
    else:
        values = tuple(parse_value(v.strip()) for v in rhs.split(",") if v.strip())
        if not values:
            raise BatchError(f"sweep {text!r}: no values")
    return Sweep(name, values, text)


def plan(model: str | Path, variants: Sequence[str] | None, sweeps: Sequence[Sweep] = (),
         uses: Sequence[tuple[str, str]] = (), out_root: str | Path = "out", fmt: str = "csv",
         all_variants: bool = False) -> list[Job]:
    from bgdsl.compiler.pipeline import front_end
    from bgdsl.diagnostics import CompileError, render_concise

    model = Path(model).resolve()
    try:
        program, _warnings = front_end(model)
    except CompileError as exc:
        lines = "\n".join(render_concise(d) for d in exc.diagnostics if d.is_error)
        raise BatchError(f"{model}: the model has errors; run `bgdsl check` on it\n{lines}", "model") from None
    if all_variants:
        from bgdsl.compiler.variants import all_variants as every_variant

        names = every_variant(program)
    else:
        names = list(variants or ["default"])
    for v in names:
        if v != "default" and v not in program.variants:
            from bgdsl.names import did_you_mean

            hint = did_you_mean(v, program.variants) or f"its variants: {', '.join(program.variants) or 'none'}"
            raise BatchError(f"model `{program.name}` has no variant `{v}` ({hint})", "variants")
        if names.count(v) > 1:
            raise BatchError(f"variant `{v}` is listed twice", "variants")
    if uses:  # a fidelity choice that matches nothing would be ignored silently by every job
        from bgdsl.compiler.elaborate import elaborate
        from bgdsl.compiler.variants import check_cli_uses

        try:
            graph = elaborate(program, None if names[0] == "default" else names[0])
        except CompileError:
            graph = None  # the variant's own error; its jobs report it
        problems = check_cli_uses(program, graph.instances, uses) if graph is not None else []
        if problems:
            raise BatchError("; ".join(d.message + (f" ({d.help})" if d.help else "") for d in problems), "use")
    from bgdsl.compiler.scope import ParamScope
    from bgdsl.ir.callables import using

    scope = ParamScope(dict(program.params))
    for i, s in enumerate(sweeps):
        if s.name not in program.params:
            from bgdsl.names import did_you_mean

            raise BatchError(f"sweep {s.text!r}: model `{program.name}` has no parameter `{s.name}`"
                             + (f" ({did_you_mean(s.name, program.params)})"
                                if did_you_mean(s.name, program.params) else ""), f"sweeps[{i}]")
        if any(t.name == s.name for t in sweeps[:i]):
            raise BatchError(f"sweep {s.text!r}: `{s.name}` is swept twice; give all its values in one sweep",
                             f"sweeps[{i}]")
        with using(program.callables):  # a parameter's value may call the model's functions
            base = scope.value(s.name)
        if not isinstance(base, Quantity) or any(v.dim != base.dim for v in s.values):
            raise BatchError(f"sweep {s.text!r}: `{s.name}` is in {getattr(base, 'dim', 'text')}; "
                             "give the values in a unit of that dimension", f"sweeps[{i}]")
    total = len(names)
    for s in sweeps:
        total *= len(s.values)
    if total > MAX_BATCH_JOBS:
        raise _too_many(f"{len(names)} variant(s) × the sweep points give {total},", "sweeps")
    digest = files_hash(model)
    points = list(itertools.product(*[[(s.name, v.value) for v in s.values] for s in sweeps])) or [()]
    if len(set(points)) < len(points):
        raise BatchError("the sweeps give the same point more than once (a value listed twice?)",
                         "sweeps[0]" if len(sweeps) == 1 else "sweeps")
    for digits in (6, 9, 12, 17):  # the shortest labels that keep every point's directory distinct
        labels = [point_label(p, digits) if p else "" for p in points]
        if len(set(labels)) == len(labels):
            break
    jobs = []
    for v in names:
        _warn_masked(program, v, sweeps)
        for point, label in zip(points, labels):
            jobs.append(Job(str(model), v, tuple(point), tuple(uses), str(Path(out_root).resolve()), fmt,
                            program.name, label, digest))
    return jobs


def _warn_masked(program, variant: str, sweeps: Sequence[Sweep]) -> None:
    """A sweep acts on the model parameter and the variant's own `set` lines apply on top
    (docs/batch.md): say so where a variant's `set` replaces the swept value outright."""
    from bgdsl.compiler.variants import masking_sets

    for name, item in masking_sets(program, variant, [s.name for s in sweeps]).items():
        print(f"bgdsl: warning: variant `{variant}` sets `{name}` without using it "
              f"({item.span.path}:{item.span.line}: `{item.span.text}`): the sweep of `{name}` "
              "changes nothing in it", file=sys.stderr)


def run_batch(jobs: Sequence[Job], jobs_n: int = 0, dask: str | None = None, force: bool = False,
              live: bool | None = None, timeout: float | None = None) -> list[dict]:
    """Run `jobs` (local processes, or on a dask scheduler); a job running longer than `timeout`
    seconds is killed and recorded as failed."""
    from bgdsl.runner.executors import DaskExecutor, LocalExecutor, run_jobs
    from bgdsl.runner.progress import BatchProgress

    executor = DaskExecutor(dask, timeout) if dask else LocalExecutor(jobs_n, timeout)
    workers = getattr(executor, "workers", 2)
    with BatchProgress(len(jobs), workers, live=live) as progress:
        records = run_jobs(jobs, executor, progress, force=force)
    if jobs:
        from bgdsl.runner.study_report import write_study_report

        write_study_report(jobs, records)
    return records
