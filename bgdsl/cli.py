"""The `bgdsl` command line.

Contract: the only place that prints diagnostics and chooses colour (only on a tty, never when
NO_COLOR is set). Exit codes: 0 ok (warnings allowed), 1 model errors, 2 usage errors, 3 simulation
failure, 70 internal error (a bgdsl bug: the traceback is shown, with a request to report it).
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

from bgdsl import __version__
from bgdsl.diagnostics import Diagnostic, render_concise, render_full, render_json, summary_line

EXIT_OK, EXIT_MODEL, EXIT_USAGE, EXIT_SIM, EXIT_INTERNAL = 0, 1, 2, 3, 70


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own exits with 2 too, but prints to stderr tersely
        self.print_usage(sys.stderr)
        print(f"bgdsl: error: {message}", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def _use_color(stream) -> bool:
    return stream.isatty() and "NO_COLOR" not in os.environ and os.environ.get("TERM") != "dumb"


def emit(diags: Sequence[Diagnostic], fmt: str, stream=None) -> None:
    stream = stream or sys.stderr
    color = _use_color(stream)
    for d in diags:
        if fmt == "json":
            print(render_json(d), file=stream)
        elif fmt == "concise":
            print(render_concise(d), file=stream)
        else:
            print(render_full(d, color=color) + "\n", file=stream)


def _add_format(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", choices=("full", "concise", "json"), default="full",
                   help="diagnostics: full (source and carets), concise (one line each), json (JSON lines)")


def _add_lib_path(p: argparse.ArgumentParser) -> None:
    p.add_argument("--lib-path", action="append", default=[], metavar="DIR",
                   help="a directory searched by `import NAME` after the model's own directory and before "
                        "BGDSL_PATH and the standard library (repeatable; see docs/language.md)")


def _apply_lib_path(args: argparse.Namespace) -> None:
    """Put the `--lib-path` directories in front of BGDSL_PATH: the loader and batch jobs (other
    processes) then see the same search path."""
    from bgdsl.compiler.search_path import prepend_user_dirs

    dirs = getattr(args, "lib_path", None) or []
    missing = [d for d in dirs if not Path(d).is_dir()]
    if missing:
        raise UsageError(f"--lib-path: no such directory: {', '.join(missing)}")
    prepend_user_dirs(dirs)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bgdsl", description="Causal bond-graph models in text: check, compile, "
                     "simulate and analyse where the energy goes.")
    parser.add_argument("--version", action="version", version=f"bgdsl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    p = sub.add_parser("check", help="check models: syntax, names, units, variants, and causality of every variant",
                       description="Check one or more .bg models. Exit 0 when clean (warnings allowed), "
                       "1 when a model has errors, 2 for usage errors.")
    p.add_argument("models", nargs="+", metavar="MODEL.bg")
    p.add_argument("--variant", help="also check this variant")
    _add_format(p)
    _add_lib_path(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("equations", help="show the causality table and the equations (or the generated code)",
                       description="Compile a model variant and print its causality assignment and its "
                       "sorted equations in readable math; `--emit py` prints the generated Python instead.")
    p.add_argument("model", metavar="MODEL.bg")
    p.add_argument("--variant", help="the variant to compile (default: the model as written)")
    p.add_argument("--use", action="append", default=[], metavar="PATTERN=FIDELITY",
                   help="choose a fidelity for instances or a component type (repeatable)")
    p.add_argument("--emit", choices=("math", "py"), default="math", help="what to print")
    p.add_argument("--form", choices=("equations", "state-space"), default="equations",
                   help="`state-space`: the matrices A, B, C, D of a linear time-invariant model")
    _add_format(p)
    _add_lib_path(p)
    p.set_defaults(func=cmd_equations)

    p = sub.add_parser("linearize", help="linearise at an operating point: eigenvalues, frequencies, damping",
                       description="Compile a model variant, integrate it to the operating point (--at; "
                       "default: the initial state), linearise its right-hand side numerically and print "
                       "the modes: eigenvalues, natural and damped frequencies, damping ratios, time "
                       "constants and the states that take part most.")
    p.add_argument("model", metavar="MODEL.bg")
    p.add_argument("--variant", help="the variant to compile (default: the model as written)")
    p.add_argument("--use", action="append", default=[], metavar="PATTERN=FIDELITY",
                   help="choose a fidelity for instances or a component type (repeatable)")
    p.add_argument("--at", type=float, default=None, metavar="SECONDS",
                   help="time of the operating point (default: t_start, the initial state)")
    p.add_argument("--matrix", action="store_true", help="also print the Jacobian A")
    _add_format(p)
    p.set_defaults(func=cmd_linearize)

    p = sub.add_parser("run", help="simulate model variants and write their results and energy reports",
                       description="Compile and simulate each variant; writes DIR/<model>/<variant>/ with the "
                       "time series, energy.csv, summary.json, report.md, figures and graph.svg, and "
                       "DIR/<model>/comparison.md/.csv when several variants ran (see docs/outputs.md). "
                       "A failing variant does not stop the others. Exit 0 ok, 1 model errors, 2 usage, "
                       "3 simulation failure of any variant.")
    p.add_argument("model", metavar="MODEL.bg")
    p.add_argument("--variant", action="append", default=None, metavar="NAME",
                   help="a variant to run (repeatable; default: the model as written, named `default`)")
    p.add_argument("--all-variants", action="store_true",
                   help="run every variant the model declares (the model as written if it declares none)")
    p.add_argument("--use", action="append", default=[], metavar="PATTERN=FIDELITY",
                   help="choose a fidelity for instances or a component type (repeatable)")
    p.add_argument("-o", "--output", default="out", metavar="DIR", help="output directory (default: out)")
    p.add_argument("--format", choices=("csv", "parquet"), default="csv",
                   help="time-series file format: timeseries.csv (default) or timeseries.parquet")
    p.add_argument("--messages", choices=("full", "concise", "json"), default="full",
                   help="diagnostics: full (source and carets), concise (one line each), json (JSON lines)")
    p.add_argument("--sweep", action="append", default=[], metavar="NAME=START..STOP:N|NAME=a,b,c",
                   help="sweep a model parameter (values with units; repeatable: full factorial); runs as a batch")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="run as a batch on N local processes (0: one per core), each job isolated")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="run as a batch on a dask scheduler")
    p.add_argument("--force", action="store_true", help="batch: rerun jobs whose inputs are unchanged too")
    p.add_argument("--job-timeout", type=float, default=None, metavar="SECONDS",
                   help="batch: kill a job that runs longer and record it as failed (default: no limit)")
    _add_lib_path(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("draw", help="draw the bond graph (half-arrows, causal strokes, components)",
                       description="Draw a model variant's flat bond graph with Graphviz: power half-arrows, "
                       "causal strokes, elements as KIND:name, components as clusters with category and "
                       "fidelity. Renders with `dot` if on PATH, else `graphviz-pure`; without either, writes "
                       "the .dot source. The output format follows the file suffix (.svg, .png, .pdf, .dot).")
    p.add_argument("model", metavar="MODEL.bg")
    p.add_argument("--variant", help="the variant to draw (default: the model as written)")
    p.add_argument("--use", action="append", default=[], metavar="PATTERN=FIDELITY",
                   help="choose a fidelity for instances or a component type (repeatable)")
    p.add_argument("-o", "--output", default="graph.svg", metavar="FILE", help="output file (default: graph.svg)")
    p.add_argument("--messages", choices=("full", "concise", "json"), default="full",
                   help="diagnostics: full (source and carets), concise (one line each), json (JSON lines)")
    _add_lib_path(p)
    p.set_defaults(func=cmd_draw)
    p = sub.add_parser("batch", help="run a study file: variants × parameter sweeps, resumable",
                       description="Run the study described in a YAML file (see bgdsl/runner/study.py "
                       "and docs/batch.md). Jobs already done with unchanged inputs are skipped; "
                       "exit 0 when every job succeeded, 3 when some failed, 1/2 for a bad study.")
    p.add_argument("study", metavar="STUDY.yaml")
    p.add_argument("--force", action="store_true", help="rerun every job, even unchanged ones")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="local processes (overrides the study)")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--job-timeout", type=float, default=None, metavar="SECONDS",
                   help="kill a job that runs longer and record it as failed (overrides the study)")
    _add_lib_path(p)
    p.set_defaults(func=cmd_batch)
    p = sub.add_parser("components", help="browse the component library: types, fidelities, parameters, built-ins",
                       description="List the component types of the standard library (or of the libraries "
                       "given with --lib) with their ports, signals, parameters (unit, default, meaning) and "
                       "fidelities, then every registered built-in implementation; TYPE shows one of either "
                       "(a type such as Bearing or a built-in such as bearing.skf).")
    p.add_argument("type", nargs="?", metavar="TYPE", help="a component type (Bearing) or built-in (gear.mesh)")
    p.add_argument("--lib", action="append", default=None, metavar="NAME|FILE",
                   help="a library by name (found like `import NAME`, from the current directory) or a .bg "
                        "file (repeatable; default: every library of the standard library)")
    p.add_argument("--format", choices=("auto", "plain", "rich", "markdown"), default="auto",
                   help="tables: rich on a terminal and plain otherwise (auto), or as chosen")
    p.add_argument("--messages", choices=("full", "concise", "json"), default="full",
                   help="diagnostics: full (source and carets), concise (one line each), json (JSON lines)")
    p.add_argument("--at", default=None, metavar="'KEY=VALUE, …'",
                   help="evaluate TYPE's loss law at one operating point, e.g. --at \"series=6206, n=1500 rpm, "
                        "Fr=3 kN, Fa=0.5 kN, nu=20 mm^2/s\" (Bearing, Seal)")
    _add_lib_path(p)
    p.set_defaults(func=cmd_components)
    return parser


def _component_libs(names: Sequence[str] | None) -> list[Path]:
    """The library files `components` lists: those named by --lib (a file, or a name on the search
    path from the current directory), else the whole standard library."""
    from bgdsl.compiler.search_path import STDLIB_DIR, SUFFIX, find_library, names_on, stdlib_names
    from bgdsl.names import did_you_mean

    if not names:
        return [STDLIB_DIR / f"{n}{SUFFIX}" for n in stdlib_names()]
    out = []
    for name in names:
        if name.endswith(SUFFIX) or os.sep in name or "/" in name:
            out.append(Path(name))
            continue
        found, places = find_library(name, Path.cwd())
        if found is None:
            hint = did_you_mean(name, names_on(places))
            raise UsageError(f"--lib: no library `{name}` on the search path ("
                             + ", ".join(str(p.directory) for p in places) + ")" + (f"; {hint}" if hint else ""))
        out.append(found)
    return out


def _table_style(fmt: str) -> str:
    if fmt != "auto":
        return fmt
    return "rich" if _use_color(sys.stdout) else "plain"


def cmd_components(args: argparse.Namespace) -> int:
    from bgdsl.library.catalog import catalog

    if args.at is not None:
        return _components_at(args)
    libs = _component_libs(args.lib)
    try:
        text, diags, found = catalog(libs, args.type, _table_style(args.format))
    except FileNotFoundError as exc:
        print(f"bgdsl: library file `{exc}` not found (give one with --lib NAME|FILE)", file=sys.stderr)
        return EXIT_USAGE
    emit(diags, args.messages)
    if any(d.is_error for d in diags) and not text:
        return EXIT_MODEL
    if not found:
        print(f"bgdsl: no component type or built-in implementation `{args.type}` (in "
              f"{', '.join(p.stem for p in libs)} or the registry); run `bgdsl components` for the list",
              file=sys.stderr)
        return EXIT_USAGE
    print(text, end="" if text.endswith("\n") else "\n")
    return EXIT_MODEL if any(d.is_error for d in diags) else EXIT_OK


def _components_at(args: argparse.Namespace) -> int:
    """`bgdsl components TYPE --at "…"`: the loss law of TYPE at one operating point (no library needed)."""
    from bgdsl.library.operating_point import evaluate_at

    if not args.type:
        raise UsageError("--at needs a component type: bgdsl components Bearing --at \"series=6206, …\"")
    text, diags = evaluate_at(args.type, args.at)
    emit(diags, args.messages)
    if diags:
        return EXIT_MODEL
    print(text, end="")
    return EXIT_OK


def cmd_batch(args: argparse.Namespace) -> int:
    from bgdsl.runner.batch import BatchError, run_batch
    from bgdsl.runner.study import StudyError, load_study, plan_study

    if args.jobs is not None and args.jobs < 0:
        raise UsageError(f"--jobs takes a non-negative number of processes (0: one per core), got {args.jobs}")
    try:
        study = load_study(args.study)
        jobs = plan_study(study)
    except (StudyError, BatchError) as exc:
        print(f"bgdsl: error: {exc}", file=sys.stderr)
        return EXIT_MODEL
    try:
        timeout = _job_timeout(args.job_timeout if args.job_timeout is not None else study.job_timeout)
        records = run_batch(jobs, args.jobs if args.jobs is not None else study.jobs, args.dask or study.dask,
                            force=args.force, timeout=timeout)
    except BatchError as exc:  # the dask scheduler cannot be reached
        print(f"bgdsl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    failed = [r for r in records if r.get("status") != "ok"]
    print(f"batch: {len(records) - len(failed)} ok, {len(failed)} failed → {study.output}", file=sys.stderr)
    return EXIT_SIM if failed else EXIT_OK


def _parse_uses(items: Sequence[str]) -> list[tuple[str, str]]:
    out = []
    for item in items:
        pattern, sep, fidelity = item.partition("=")
        if not sep or not pattern.strip() or not fidelity.strip():
            raise UsageError(f"--use takes PATTERN=FIDELITY, got {item!r}")
        out.append((pattern.strip(), fidelity.strip()))
    return out


class UsageError(Exception):
    pass


def _compile(args: argparse.Namespace, seen: set[str] | None = None):
    """Compile or print diagnostics; returns (compiled or None, exit code). Warnings already in
    `seen` (rendered, from an earlier variant of the same model) are not printed again."""
    from bgdsl.compiler.pipeline import compile_model
    from bgdsl.diagnostics import CompileError

    uses = _parse_uses(args.use)
    try:
        cm = compile_model(args.model, args.variant, uses)
    except CompileError as exc:
        emit(exc.diagnostics, args.format)
        return None, EXIT_MODEL
    from bgdsl.compiler.variants import check_cli_uses

    problems = check_cli_uses(cm.program, cm.graph.instances, uses)
    if problems:
        emit(problems, args.format)
        return None, EXIT_MODEL
    warnings = list(cm.warnings)
    if seen is not None:
        warnings = [d for d in warnings if render_concise(d) not in seen]
        seen.update(render_concise(d) for d in warnings)
    emit(warnings, args.format)
    return cm, EXIT_OK


def cmd_equations(args: argparse.Namespace) -> int:
    cm, code = _compile(args)
    if cm is None:
        return code
    if args.emit == "py":
        print(cm.code.source)
        return EXIT_OK
    if args.form == "state-space":
        from bgdsl.runner.linearize import state_space, state_space_text

        ss = state_space(cm)
        if ss is None:
            print(f"bgdsl: error: {args.model} (variant {cm.graph.variant}) is not linear time-invariant "
                  "(a nonlinear law, a modulated element, an algebraic loop or co-simulated units): "
                  "`bgdsl linearize` linearises it at an operating point", file=sys.stderr)
            return EXIT_MODEL
        print(state_space_text(ss, cm.graph.model, cm.graph.variant))
        return EXIT_OK
    from bgdsl.compiler.show import causality_table, equations_text

    print("## causality\n")
    print(causality_table(cm))
    print()
    print(equations_text(cm))
    return EXIT_OK


def cmd_linearize(args: argparse.Namespace) -> int:
    cm, code = _compile(args)
    if cm is None:
        return code
    if cm.graph.cosim:
        print(f"bgdsl: error: {args.model} (variant {cm.graph.variant}) co-simulates "
              f"{', '.join(sorted(cm.graph.cosim))} in their own solvers: there is no single Jacobian to "
              "take; linearise a variant whose mechanisms run at the `kinematic` fidelity", file=sys.stderr)
        return EXIT_MODEL
    from bgdsl.runner.linearize import jacobian, matrix_text, modes, modes_text, operating_point

    try:
        t, x = operating_point(cm, args.at)
    except ValueError as exc:
        print(f"bgdsl: error: {exc}", file=sys.stderr)
        return EXIT_SIM
    a = jacobian(cm, t, x)
    names = cm.state_names[: cm.n_physical]
    print(f"# model {cm.graph.model}, variant {cm.graph.variant}: linearised at t = {t:g} s, "
          f"{cm.n_physical} states")
    if args.matrix:
        print("\n".join(matrix_text("A = df/dx", a, names, names)))
    print()
    print(modes_text(modes(a, names)))
    return EXIT_OK


def _run_variants(args: argparse.Namespace) -> list[str | None] | None:
    """The variants `run` was asked for, in order; None after printing a model error."""
    names: list[str | None] = list(dict.fromkeys(args.variant or []))
    if args.all_variants:
        from bgdsl.compiler.check import check_file

        program, diags = check_file(args.model)
        if program is None or any(d.is_error for d in diags):
            emit(diags, args.messages)
            return None
        names = list(dict.fromkeys([*program.variants, *names])) or ["default"]
    return names or [None]


def _job_timeout(value: float | None) -> float | None:
    """A positive number of seconds, or None (no limit)."""
    if value is None:
        return None
    if not value > 0 or value != value or value == float("inf"):
        raise UsageError(f"--job-timeout takes a positive number of seconds, got {value:g}")
    return float(value)


def _run_as_batch(args: argparse.Namespace) -> int:
    """`bgdsl run` with sweeps, --jobs, --dask or --force: the variants × sweep points as batch jobs
    (bgdsl.runner.batch: each job its own process, resumable, a study report at the end)."""
    from bgdsl.runner.batch import BatchError, parse_sweep, plan, run_batch

    if args.jobs is not None and args.jobs < 0:
        raise UsageError(f"--jobs takes a non-negative number of processes (0: one per core), got {args.jobs}")
    try:
        sweeps = [parse_sweep(text) for text in args.sweep]
        jobs = plan(args.model, args.variant, sweeps, _parse_uses(args.use), args.output, args.format,
                    all_variants=args.all_variants)
        records = run_batch(jobs, args.jobs or 0, args.dask, force=args.force,
                            timeout=_job_timeout(args.job_timeout))
    except BatchError as exc:
        print(f"bgdsl: error: {exc}", file=sys.stderr)
        return EXIT_MODEL
    failed = [r for r in records if r.get("status") != "ok"]
    print(f"run: {len(records) - len(failed)} ok, {len(failed)} failed → {args.output}", file=sys.stderr)
    return EXIT_SIM if failed else EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    if args.sweep or args.jobs is not None or args.dask or args.force or args.job_timeout is not None:
        return _run_as_batch(args)
    from bgdsl.energy.ledger import build_ledger
    from bgdsl.report import write_comparison, write_variant_reports
    from bgdsl.runner.cosim import CosimRefused
    from bgdsl.runner.simulate import run_variant

    variants = _run_variants(args)
    if variants is None:
        return EXIT_MODEL
    uses = _parse_uses(args.use)
    code, summaries, seen = EXIT_OK, [], set()
    model_dir = None
    for variant in variants:
        cm, _ = _compile(argparse.Namespace(**{**vars(args), "variant": variant, "format": args.messages}), seen)
        if cm is None:
            code = EXIT_MODEL
            continue
        try:
            run = run_variant(cm, args.output, fmt=args.format)
        except CosimRefused as exc:  # a coupling that cannot run as configured: a model error
            emit([exc.diagnostic], args.messages)
            code = EXIT_MODEL
            continue
        ledger = build_ledger(cm, run.ode, run.table, run.cosim_energy)
        summaries.append(write_variant_reports(cm, run, ledger, run.directory, uses))
        model_dir = run.directory.parent
        stats, bal = run.ode.stats, ledger.balance
        label = f"{cm.graph.model}/{cm.graph.variant}"
        if not run.ok:
            if getattr(run.cosim, "diagnostic", None) is not None:  # a coupling that did not converge
                emit([run.cosim.diagnostic], args.messages)
            print(f"bgdsl: simulation of {label} failed: {run.failure_text()}", file=sys.stderr)
            print(f"partial results up to t = {run.ode.failure.t_reached:.9g} s in {run.timeseries}",
                  file=sys.stderr)
            code = code if code == EXIT_MODEL else EXIT_SIM
            continue
        balance = summaries[-1]["balance"]["global"]
        print(f"{label}: t = {run.settings.t_start:g} … {run.settings.t_end:g} s, {cm.system.n_states} states, "
              f"{stats.n_steps} steps, {stats.nfev} rhs calls, {stats.wall_time_s:.3f} s → {run.timeseries}")
        print(f"  energy ({ledger.method} ledger): {bal.supplied_J:.4g} J supplied, {bal.dissipated_J:.4g} J "
              f"dissipated, {bal.stored_J:.4g} J stored; balance {bal.relative:.2g} "
              f"({'ok' if balance['ok'] else '⚠ over the tolerance ' + format(balance['tolerance'], 'g')}) "
              f"→ {run.directory / 'report.md'}")
    if len(summaries) > 1 and model_dir is not None:
        _csv, md = write_comparison(model_dir, summaries)
        print(f"comparison of {len(summaries)} variants → {md}")
    return code


def cmd_draw(args: argparse.Namespace) -> int:
    from bgdsl.compiler.causality import assign_causality
    from bgdsl.compiler.elaborate import elaborate
    from bgdsl.compiler.pipeline import front_end
    from bgdsl.compiler.variants import check_cli_uses
    from bgdsl.diagnostics import CompileError
    from bgdsl.report.draw import draw

    uses = _parse_uses(args.use)
    try:
        program, warnings = front_end(args.model, args.variant)
        graph = elaborate(program, args.variant, uses)
    except CompileError as exc:
        emit(exc.diagnostics, args.messages)
        return EXIT_MODEL
    problems = check_cli_uses(program, graph.instances, uses)
    if problems:
        emit(problems, args.messages)
        return EXIT_MODEL
    emit(warnings, args.messages)
    code, recv = EXIT_OK, None
    try:
        causal = assign_causality(graph)
        recv = causal.recv
        emit(causal.warnings, args.messages)
    except CompileError as exc:  # still worth a picture: the bonds without strokes
        emit(exc.diagnostics, args.messages)
        code = EXIT_MODEL
    result = draw(graph, recv, args.output)
    note = "" if recv is not None else " (causality failed: the bonds have no strokes)"
    if result.image is not None or result.dot == Path(args.output):
        print(result.message + note)
    else:  # no renderer: the .dot source instead of the picture, said clearly
        print(f"bgdsl: {result.message}{note}", file=sys.stderr)
    return code


def cmd_check(args: argparse.Namespace) -> int:
    from bgdsl.compiler.check import check_file

    worst = EXIT_OK
    all_diags: list[Diagnostic] = []
    from bgdsl.compiler.pipeline import check_variants
    from bgdsl.diagnostics import DiagnosticBag

    for model in args.models:
        program, diags = check_file(model, args.variant)
        if program is not None and not any(d.is_error for d in diags):
            bag = DiagnosticBag()
            bag.extend(diags)
            bag.extend(check_variants(program, None if args.variant is None else [args.variant]))
            diags = bag.items
        emit(diags, args.format)
        all_diags.extend(diags)
        if any(d.is_error for d in diags):
            worst = EXIT_MODEL
    if args.format == "full":
        n = len(args.models)
        status = "ok" if worst == EXIT_OK else "failed"
        print(f"check {status}: {n} model{'s' if n != 1 else ''}, {summary_line(all_diags)}", file=sys.stderr)
    return worst


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        _apply_lib_path(args)
        return args.func(args)
    except UsageError as exc:
        print(f"bgdsl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("bgdsl: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `bgdsl … | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except Exception:
        traceback.print_exc()
        print("bgdsl: internal error — this is a bgdsl bug; please report it with the model that "
              "triggered it", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
