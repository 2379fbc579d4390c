"""Batches: variants × parameter sweeps of one model, run unattended, with nothing lost.

Contract: `plan(model, variants, sweeps, uses, out_root, fmt)` checks the model once (front end)
and returns the jobs — one per variant and sweep point (full factorial over the sweeps) — or raises
`BatchError` with a message a person can act on (unknown variant, unknown parameter, a sweep value
whose dimension differs from the parameter's). `run_batch(...)` runs them with an executor and a
progress display, then writes the study report from the stored job records only.

Sweep syntax (command line and study files): `NAME=START..STOP:N` (N values, linear, ends
included) or `NAME=a,b,c`; values are .bg expressions with units (`600 rpm..700 rpm:3`,
`0.5 kg*m^2,0.8 kg*m^2`), converted to SI once, or text for a text parameter
(`B1.series=6206,6206-2RS1`; quotes optional). NAME is a model parameter or `inst.param`. The
unit the user typed is kept (`Sweep.unit`): the study report plots in it. `sets` (`--set`, a
study's `set:`) are `NAME=VALUE` overrides applied to every job (bgdsl.compiler.overrides).
A batch has at most `MAX_BATCH_JOBS` jobs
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
    values: tuple[Quantity | str, ...]  # str: a text value (or one that is not a number with a unit)
    text: str
    unit: str | None = None  # the unit the user typed (`rpm`), when every value carries the same one


def _typed_unit(text: str) -> str | None:
    """The unit of a value written `NUMBER UNIT` (`650 rpm` → `rpm`), else None."""
    m = re.fullmatch(r"\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*(.*?)\s*", text)
    return (m.group(1) or None) if m else None


def _text_or_value(text: str) -> Quantity | str:
    """A sweep item: a quantity, or the text itself when it is quoted or not a number with a unit
    (`6206-2RS1`); whether text is allowed is `plan`'s to say, once it knows the parameter."""
    t = text.strip()
    if len(t) >= 2 and t[0] == t[-1] == '"':
        return t[1:-1]
    try:
        return parse_value(t)
    except BatchError:
        return t


def parse_value(text: str) -> Quantity:
    """A .bg expression with units (constants only) → Quantity in SI."""
    from bgdsl.compiler.expr import ExprError
    from bgdsl.compiler.scope import ParamScope
    from bgdsl.source import SourceFile
    from bgdsl.syntax import ast
    from bgdsl.syntax.parser import parse_source

    if "\n" in text:
        raise BatchError(f"sweep value {text!r} spans lines")
    module, diags = parse_source(SourceFile("<sweep>", f"model sweep\nparam v = {text}\n"))
    if module is None or any(d.is_error for d in diags):
        raise BatchError(f"cannot read sweep value {text!r}: write a number with an optional unit, e.g. `600 rpm`")
    param = module.body[0]
    assert isinstance(param, ast.Param)  # the text parsed is one `param v = …`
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
    if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z_0-9]*(\.[A-Za-z_][A-Za-z_0-9]*)*", name) or not rhs.strip():
        raise BatchError(f"sweep {text!r}: write NAME=START..STOP:N or NAME=a,b,c")
    m = re.fullmatch(r"(.+?)\.\.(.+):\s*(\d+)\s*", rhs)
    if m:
        digits = m.group(3).lstrip("0") or "0"
        if len(digits) > len(str(MAX_BATCH_JOBS)) or int(digits) > MAX_BATCH_JOBS:
            raise _too_many(f"sweep {text!r} asks for")
        a, b = m.group(1).strip(), m.group(2).strip()
        ua, ub = _typed_unit(a), _typed_unit(b)
        if ua is None and ub is not None and _typed_unit(a + " " + ub) == ub:  # `550..650 rpm`: one unit
            a = f"{a} {ub}"
        start, stop, n = parse_value(a), parse_value(b), int(digits)
        if start.dim != stop.dim:
            raise BatchError(f"sweep {text!r}: start and stop have different units ({start.dim}, {stop.dim})")
        if n < 2:
            raise BatchError(f"sweep {text!r}: a range needs N ≥ 2 points")
        values: tuple[Quantity | str, ...] = tuple(Quantity(float(v), start.dim)
                                                  for v in np.linspace(start.value, stop.value, n))
        units = {_typed_unit(a), _typed_unit(b)}
    else:
        items = [v.strip() for v in rhs.split(",") if v.strip()]
        values = tuple(_text_or_value(v) for v in items)
        if not values:
            raise BatchError(f"sweep {text!r}: no values")
        units = {_typed_unit(v) for v in items}
    unit = units.pop() if len(units) == 1 else None
    return Sweep(name, values, text, unit)


def plan(model: str | Path, variants: Sequence[str] | None, sweeps: Sequence[Sweep] = (),
         uses: Sequence[tuple[str, str]] = (), out_root: str | Path = "out", fmt: str = "csv",
         all_variants: bool = False, sets: Sequence[str] = ()) -> list[Job]:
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
    set_items = _set_items(program, sets)
    kinds = _sweep_kinds(program, names, sweeps)
    total = len(names)
    for s in sweeps:
        total *= len(s.values)
    if total > MAX_BATCH_JOBS:
        raise _too_many(f"{len(names)} variant(s) × the sweep points give {total},", "sweeps")
    digest = files_hash(model)
    points = list(itertools.product(*[[(s.name, _job_value(s, v, kinds[s.name])) for v in s.values]
                                      for s in sweeps])) or [()]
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
                            program.name, label, digest, sets=tuple(set_items),
                            units=tuple((sw.name, sw.unit) for sw in sweeps if sw.unit)))
    return jobs


def _warn_masked(program, variant: str, sweeps: Sequence[Sweep]) -> None:
    """A sweep acts on the model parameter and the variant's own `set` lines apply on top
    (docs/batch.md): say so where a variant's `set` replaces the swept value outright."""
    from bgdsl.compiler.variants import masking_sets

    for name, item in masking_sets(program, variant, [s.name for s in sweeps]).items():
        print(f"bgdsl: warning: variant `{variant}` sets `{name}` without using it "
              f"({item.span.path}:{item.span.line}: `{item.span.text}`): the sweep of `{name}` "
              "changes nothing in it", file=sys.stderr)


def _set_items(program, sets: Sequence[str]) -> list[str]:
    """The `--set` texts, checked against the model's parameters (BatchError at key `set`)."""
    from bgdsl.compiler.overrides import check_sets, parse_sets

    items, problems = parse_sets(sets, list(program.params))
    problems += check_sets(program, None, items)
    if problems:
        raise BatchError("; ".join(d.message + (f" ({d.help})" if d.help else "") for d in problems), "set")
    return list(sets)


def _sweep_kinds(program, names: Sequence[str], sweeps: Sequence[Sweep]) -> dict[str, str]:
    """What each swept name is — "param" (a numeric model parameter, swept in SI), "text" (a text
    parameter, model or instance) or "instance" (a numeric `inst.param`, set as typed) — after
    checking it exists, is swept once and gets values of its own kind (BatchError at `sweeps[i]`)."""
    from bgdsl.compiler.scope import ParamScope
    from bgdsl.names import did_you_mean

    scope = ParamScope(dict(program.params))
    graph = None
    kinds: dict[str, str] = {}
    for i, s in enumerate(sweeps):
        key = f"sweeps[{i}]"
        if any(t.name == s.name for t in sweeps[:i]):
            raise BatchError(f"sweep {s.text!r}: `{s.name}` is swept twice; give all its values in one sweep", key)
        if "." in s.name:
            graph = graph or _graph(program, names)
            inst, pname = s.name.rsplit(".", 1)
            if graph is None or inst not in graph.instances:
                hint = did_you_mean(inst, graph.instances) if graph else None
                raise BatchError(f"sweep {s.text!r}: the model has no instance `{inst}`"
                                 + (f" ({hint})" if hint else ""), key)
            params = graph.instances[inst].params
            if pname not in params:
                hint = did_you_mean(pname, params) or f"its parameters: {', '.join(params)}"
                raise BatchError(f"sweep {s.text!r}: instance `{inst}` has no parameter `{pname}` ({hint})", key)
            base = params[pname]
        elif s.name not in program.params:
            hint = did_you_mean(s.name, program.params)
            raise BatchError(f"sweep {s.text!r}: model `{program.name}` has no parameter `{s.name}`"
                             + (f" ({hint})" if hint else ""), key)
        else:
            from bgdsl.ir.callables import using

            with using(program.callables):  # a parameter's value may call the model's functions
                base = scope.value(s.name)
        if isinstance(base, str):
            kinds[s.name] = "text"
            continue
        dim = getattr(base, "dim", None)
        for v in s.values:
            if isinstance(v, str):  # a number was meant: say what is wrong with it (`1 kgg`)
                try:
                    parse_value(v)
                except BatchError as exc:
                    raise BatchError(str(exc), key) from None
                raise BatchError(f"sweep {s.text!r}: `{s.name}` is a number, not the text {v!r}", key)
        if any(dim is not None and isinstance(v, Quantity) and v.dim != dim for v in s.values):
            raise BatchError(f"sweep {s.text!r}: `{s.name}` is in {dim if dim is not None else 'SI units'}; "
                             "give the values in a unit of that dimension", key)
        kinds[s.name] = "param" if "." not in s.name else "instance"
    return kinds


def _graph(program, names: Sequence[str]):
    """The elaborated first variant (its instances), or None when it does not elaborate."""
    from bgdsl.compiler.elaborate import elaborate
    from bgdsl.diagnostics import CompileError

    try:
        return elaborate(program, None if names[0] == "default" else names[0])
    except CompileError:
        return None


def _job_value(sweep: Sweep, value: Quantity | str, kind: str) -> float | str:
    """A sweep point's value as a job carries it: SI for a model parameter, else the `--set` text."""
    if kind == "text":
        text = value if isinstance(value, str) else sweep_item_text(sweep, value)
        return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
    assert isinstance(value, Quantity)  # _sweep_kinds refused text values of a number
    if kind == "param":
        return value.value
    from bgdsl.units import format_si

    return format_si(value.value, value.dim)


def sweep_item_text(sweep: Sweep, value: Quantity) -> str:
    """The text a numeric item of a list sweep was typed as (`6206` for a designation)."""
    items = [v.strip() for v in sweep.text.partition("=")[2].split(",") if v.strip()]
    return items[sweep.values.index(value)].strip('"')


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
