"""Study files: a batch described in YAML (`bgdsl batch study.yaml`).

Contract: `load_study(path)` reads the file (a regular file of at most
`bgdsl.paths.MAX_STUDY_BYTES`) with `yaml.safe_load` semantics (through `yaml.compose`, so that
errors can name the line; the composed graph is measured first, and a file whose aliases would
expand to more than `MAX_STUDY_NODES` values, or refer to themselves, is refused before anything is
expanded: a "billion laughs" file cannot exhaust memory) and returns a validated `Study`, or raises
`StudyError` whose message reads `study.yaml:LINE: key.path: what is wrong (what to write)`;
`plan_study(study)` plans its jobs, and what only the model can tell (an unknown variant,
parameter or fidelity, a sweep in the wrong unit) fails the same way, at the line concerned.
Paths in the study resolve relative to the study file. Schema (docs/batch.md):

    model: models/loom.bg            # required
    variants: [baseline, quick]      # or `all`; default: the model as written
    sweeps:                          # optional; full factorial
      - {param: wheel_J, start: 0.5 kg*m^2, stop: 1.0 kg*m^2, n: 6}
      - {param: speed, values: [600 rpm, 700 rpm]}
      - {param: B1.series, values: ["6206", "6206-2RS1"]}   # text, and an instance's parameter
    use: {Bearing: skf, "mech_*": kinematic}   # optional fidelity choices
    set: {T_m0: 11.3 N*m, motor.ie_class: IE4}  # optional overrides of every job (as `run --set`)
    output: out/study1                 # default: out
    format: csv                        # csv | parquet
    jobs: 2                            # local processes (default: one per core)
    dask: tcp://127.0.0.1:8786         # optional scheduler address
    confine: true                      # optional: confined reads for the model (docs/security.md)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from bgdsl.runner.batch import BatchError, Sweep, parse_sweep

KEYS = {"model", "variants", "sweeps", "use", "set", "output", "format", "jobs", "dask", "job_timeout",
        "confine"}
#: Most values (scalars, lists, mappings) a study may expand to: a real study has tens.
MAX_STUDY_NODES = 10_000
SWEEP_KEYS = {"param", "start", "stop", "n", "values"}


class StudyError(Exception):
    pass


@dataclass(frozen=True)
class Study:
    path: Path
    model: Path
    variants: tuple[str, ...] | None
    all_variants: bool
    sweeps: tuple[Sweep, ...]
    uses: tuple[tuple[str, str], ...]
    output: Path
    fmt: str = "csv"
    jobs: int = 0
    dask: str | None = None
    extra: dict = field(default_factory=dict)
    job_timeout: float | None = None  # seconds; a job running longer is killed and recorded failed
    confine: bool = False  # confined reads (bgdsl.paths) for the model and its jobs
    sets: tuple[str, ...] = ()  # `set:` as `NAME=VALUE` texts (bgdsl.compiler.overrides)


def _line(node) -> int:
    return node.start_mark.line + 1 if node is not None and getattr(node, "start_mark", None) else 0


def _mapping(node) -> dict[str, yaml.Node]:
    return {k.value: v for k, v in node.value} if isinstance(node, yaml.MappingNode) else {}


def _expanded_size(node, limit: int, stack: set[int] | None = None, sizes: dict[int, int] | None = None) -> int:
    """How many values `node` stands for once its aliases are expanded (counting stops past
    `limit`); ValueError for an alias to a node that contains it."""
    stack = set() if stack is None else stack
    sizes = {} if sizes is None else sizes
    key = id(node)
    if key in sizes:
        return sizes[key]
    if key in stack:
        raise ValueError("an alias refers to a node that contains it")
    stack.add(key)
    total = 1
    if isinstance(node, yaml.SequenceNode):
        children = node.value
    elif isinstance(node, yaml.MappingNode):
        children = [x for pair in node.value for x in pair]
    else:
        children = []
    for child in children:
        total += _expanded_size(child, limit, stack, sizes)
        if total > limit:
            break
    stack.discard(key)
    sizes[key] = total
    return total


def load_study(path: str | Path) -> Study:
    from bgdsl.paths import MAX_STUDY_BYTES, InputRefused, read_text

    path = Path(path)
    try:
        text = read_text(path, MAX_STUDY_BYTES)
    except (OSError, InputRefused) as exc:
        raise StudyError(f"{path}: cannot read the study file ({getattr(exc, 'message', None) or exc})") from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)  # aliases stay shared nodes: cheap
        try:
            size = _expanded_size(root, MAX_STUDY_NODES) if root is not None else 0
        except ValueError as exc:
            raise StudyError(f"{path}: {exc} (a recursive YAML alias); write the values out") from None
        if size > MAX_STUDY_NODES:
            raise StudyError(f"{path}: the YAML expands to more than {MAX_STUDY_NODES} values (aliases "
                             "nested in aliases?); a study needs only a few, written out")
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise StudyError(f"{where}: not valid YAML: {getattr(exc, 'problem', exc)}") from None

    def fail(node, key: str, msg: str) -> StudyError:
        return StudyError(f"{path}:{_line(node)}: {key}: {msg}")

    if not isinstance(data, dict):
        raise StudyError(f"{path}:1: a study is a mapping with at least `model: FILE.bg`")
    nodes = _mapping(root)
    for key in data:
        if key not in KEYS:
            from bgdsl.names import did_you_mean

            raise fail(nodes.get(key), str(key), "unknown key" + (f" ({did_you_mean(str(key), KEYS)})"
                                                                  if did_you_mean(str(key), KEYS) else
                                                                  f"; the keys are {', '.join(sorted(KEYS))}"))
    base = path.parent
    if "model" not in data:
        raise fail(root, "model", "required: the path of the .bg model (relative to the study file)")
    if not isinstance(data["model"], str):
        raise fail(nodes.get("model"), "model", "the path of the .bg model (relative to the study file)")
    model = (base / data["model"]).resolve()
    if not data["model"].lower().endswith(".bg"):
        raise fail(nodes["model"], "model", "a .bg model file")
    if not model.is_file():
        raise fail(nodes["model"], "model", f"file not found: {model}")
    variants, all_variants = None, False
    v = data.get("variants")
    if v == "all":
        all_variants = True
    elif isinstance(v, list) and all(isinstance(x, str) for x in v) and v:
        variants = tuple(v)
    elif v is not None:
        raise fail(nodes.get("variants"), "variants", "a list of variant names, or `all`")
    raw = data.get("sweeps") or []
    if not isinstance(raw, list):
        raise fail(nodes.get("sweeps"), "sweeps", "a list of {param, start, stop, n} or {param, values}")
    sweep_nodes = nodes["sweeps"].value if "sweeps" in nodes and isinstance(nodes["sweeps"], yaml.SequenceNode) else []
    sweeps = [_sweep(s, sweep_nodes[i] if i < len(sweep_nodes) else None, f"sweeps[{i}]", fail)
              for i, s in enumerate(raw)]
    u = data.get("use") or {}
    if not isinstance(u, dict) or not all(isinstance(k, str) and isinstance(x, str) for k, x in u.items()):
        raise fail(nodes.get("use"), "use", "a mapping PATTERN: FIDELITY")
    uses = tuple(u.items())
    sets = _sets(data.get("set"), nodes.get("set"), fail)
    fmt = data.get("format", "csv")
    if fmt not in ("csv", "parquet"):
        raise fail(nodes.get("format"), "format", "csv or parquet")
    jobs = data.get("jobs", 0)
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 0:
        raise fail(nodes.get("jobs"), "jobs", "a non-negative integer (0: one per core)")
    dask = data.get("dask")
    if dask is not None and not (isinstance(dask, str) and "://" in dask):
        raise fail(nodes.get("dask"), "dask", "a scheduler address such as tcp://127.0.0.1:8786")
    job_timeout = _timeout(data.get("job_timeout"), nodes.get("job_timeout"), fail)
    confine = data.get("confine", False)
    if not isinstance(confine, bool):
        raise fail(nodes.get("confine"), "confine", "true or false")
    output = (base / str(data.get("output", "out"))).resolve()
    lines = {"model": _line(nodes.get("model")), "variants": _line(nodes.get("variants")) or _line(root),
             "use": _line(nodes.get("use")) or _line(root), "set": _line(nodes.get("set")) or _line(root),
             "sweeps": _line(nodes.get("sweeps")), **{f"sweeps[{i}]": _line(n) for i, n in enumerate(sweep_nodes)}}
    return Study(path, model, variants, all_variants, tuple(sweeps), uses, output, fmt, jobs, dask,
                 {"lines": lines}, job_timeout, confine, sets)


def _sweep(s, node, key: str, fail) -> Sweep:
    """One entry of `sweeps:` — {param, values} or {param, start, stop, n} — as a Sweep."""
    if not isinstance(s, dict) or not isinstance(s.get("param"), str):
        raise fail(node, key, "needs `param: NAME` and either start/stop/n or values")
    for k in s:
        if k not in SWEEP_KEYS:
            from bgdsl.names import did_you_mean

            hint = did_you_mean(str(k), SWEEP_KEYS) or f"a sweep has {', '.join(sorted(SWEEP_KEYS))}"
            raise fail(_mapping(node).get(k, node), f"{key}.{k}", f"unknown key ({hint})")
    try:
        if "values" in s:
            if not isinstance(s["values"], list) or not s["values"]:
                raise fail(node, key + ".values", "a non-empty list of values with units")
            return parse_sweep(f"{s['param']}={','.join(str(x) for x in s['values'])}")
        if {"start", "stop", "n"} <= set(s):
            if not isinstance(s["n"], int) or isinstance(s["n"], bool) or s["n"] < 2:
                raise fail(node, key + ".n", "an integer ≥ 2")
            return parse_sweep(f"{s['param']}={s['start']}..{s['stop']}:{s['n']}")
        raise fail(node, key, "give either `values: [...]` or `start`, `stop` and `n`")
    except BatchError as exc:
        raise fail(node, key, str(exc)) from None


def _sets(value, node, fail) -> tuple[str, ...]:
    """`set:` — a mapping NAME: VALUE (a number with its unit, or text) → `NAME=VALUE` texts."""
    if value is None:
        return ()
    if not isinstance(value, dict) or not all(isinstance(k, str) and isinstance(x, str | int | float)
                                              and not isinstance(x, bool) for k, x in value.items()):
        raise fail(node, "set", "a mapping NAME: VALUE, e.g. {n_op: 650 rpm, motor.ie_class: IE4}")
    return tuple(f"{k}={x}" for k, x in value.items())


def _timeout(value, node, fail) -> float | None:
    """`job_timeout`: seconds as a number, or a time with its unit ("10 min"); absent: no limit."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise fail(node, "job_timeout", "a time such as 600 (seconds) or '10 min'")
    if isinstance(value, int | float):
        seconds = float(value)
    else:
        from bgdsl.runner.batch import BatchError, parse_value
        from bgdsl.units import TIME

        try:
            q = parse_value(str(value))
        except BatchError:
            q = None
        if q is None or q.dim != TIME:
            raise fail(node, "job_timeout", "a time such as 600 (seconds) or '10 min'")
        seconds = q.value
    if not seconds > 0 or seconds == float("inf"):
        raise fail(node, "job_timeout", "a positive time")
    return seconds


def plan_study(study: Study) -> list:
    """The jobs of a study (`bgdsl.runner.batch.plan`), with confined reads turned on for this
    process and its jobs when the study asks for them; a `BatchError` about a part of the study
    (unknown variant or parameter, a sweep in the wrong unit) becomes a `StudyError` at its line."""
    from bgdsl.runner.batch import plan

    if study.confine:  # in the environment: the planner's front end and every job process see it
        import os

        from bgdsl.paths import CONFINE_ENV

        os.environ[CONFINE_ENV] = "1"
    try:
        return plan(study.model, study.variants, study.sweeps, study.uses, study.output, study.fmt,
                    all_variants=study.all_variants, sets=study.sets)
    except BatchError as exc:
        lines = study.extra.get("lines", {})
        if exc.key is None or exc.key not in lines:
            raise
        raise StudyError(f"{study.path}:{lines[exc.key] or 1}: {exc.key}: {exc}") from None
