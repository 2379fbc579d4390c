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
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("equations", help="show the causality table and the equations (or the generated code)",
                       description="Compile a model variant and print its causality assignment and its "
                       "sorted equations in readable math; `--emit py` prints the generated Python instead.")
    p.add_argument("model", metavar="MODEL.bg")
    p.add_argument("--variant", help="the variant to compile (default: the model as written)")
    p.add_argument("--use", action="append", default=[], metavar="PATTERN=FIDELITY",
                   help="choose a fidelity for instances or a component type (repeatable)")
    p.add_argument("--emit", choices=("math", "py"), default="math", help="what to print")
    _add_format(p)
    p.set_defaults(func=cmd_equations)

    p = sub.add_parser("run", help="simulate a model variant and write its results",
                       description="Compile and simulate; writes DIR/<model>/<variant>/timeseries.csv "
                       "(see docs/outputs.md). Exit 0 ok, 1 model errors, 2 usage, 3 simulation failure.")
    p.add_argument("model", metavar="MODEL.bg")
    p.add_argument("--variant", help="the variant to run (default: the model as written, named `default`)")
    p.add_argument("--use", action="append", default=[], metavar="PATTERN=FIDELITY",
                   help="choose a fidelity for instances or a component type (repeatable)")
    p.add_argument("-o", "--output", default="out", metavar="DIR", help="output directory (default: out)")
    _add_format(p)
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("batch", help="run a study file: variants × parameter sweeps, resumable",
                       description="Run the study described in a YAML file (see bgdsl/runner/study.py "
                       "and docs/batch.md). Jobs already done with unchanged inputs are skipped; "
                       "exit 0 when every job succeeded, 3 when some failed, 1/2 for a bad study.")
    p.add_argument("study", metavar="STUDY.yaml")
    p.add_argument("--force", action="store_true", help="rerun every job, even unchanged ones")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="local processes (overrides the study)")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="dask scheduler, e.g. tcp://host:8786")
    p.set_defaults(func=cmd_batch)
    return parser


def cmd_batch(args: argparse.Namespace) -> int:
    from bgdsl.runner.batch import BatchError, plan, run_batch
    from bgdsl.runner.study import StudyError, load_study

    try:
        study = load_study(args.study)
        jobs = plan(study.model, study.variants, study.sweeps, study.uses, study.output, study.fmt,
                    all_variants=study.all_variants)
    except (StudyError, BatchError) as exc:
        print(f"bgdsl: error: {exc}", file=sys.stderr)
        return EXIT_MODEL
    records = run_batch(jobs, args.jobs if args.jobs is not None else study.jobs, args.dask or study.dask,
                        force=args.force)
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


def _compile(args: argparse.Namespace):
    """Compile or print diagnostics; returns (compiled or None, exit code)."""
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
    emit(cm.warnings, args.format)
    return cm, EXIT_OK


def cmd_equations(args: argparse.Namespace) -> int:
    cm, code = _compile(args)
    if cm is None:
        return code
    if args.emit == "py":
        print(cm.code.source)
        return EXIT_OK
    from bgdsl.compiler.show import causality_table, equations_text

    print("## causality\n")
    print(causality_table(cm))
    print()
    print(equations_text(cm))
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    cm, code = _compile(args)
    if cm is None:
        return code
    from bgdsl.runner.simulate import run_variant

    run = run_variant(cm, args.output)
    stats = run.ode.stats
    where = run.directory / "timeseries.csv" if run.directory else "(not written)"
    if not run.ok:
        print(f"bgdsl: simulation of {cm.graph.model}/{cm.graph.variant} failed: {run.failure_text()}",
              file=sys.stderr)
        print(f"partial results up to t = {run.ode.failure.t_reached:.9g} s in {where}", file=sys.stderr)
        return EXIT_SIM
    print(f"{cm.graph.model}/{cm.graph.variant}: t = {run.settings.t_start:g} … {run.settings.t_end:g} s, "
          f"{cm.system.n_states} states, {stats.n_steps} steps, {stats.nfev} rhs calls, "
          f"{stats.wall_time_s:.3f} s → {where}")
    return EXIT_OK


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
        return args.func(args)
    except UsageError as exc:
        print(f"bgdsl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("bgdsl: interrupted", file=sys.stderr)
        return 130
    except Exception:
        traceback.print_exc()
        print("bgdsl: internal error — this is a bgdsl bug; please report it with the model that "
              "triggered it", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
