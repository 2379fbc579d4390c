"""Variants, fidelity selection, `via` loop-breakers and `simulate` settings: their checks and the
rules that later stages apply.

Contract: `check_*` functions return diagnostics and change nothing. `fidelity_choice` is the one
place that decides which fidelity an instance gets, with this precedence (highest first):
  1. the command line (`--use PATTERN=FIDELITY`, last one wins),
  2. the variant's own `use` lines, then those of the variants it extends (nearest first);
     within one variant a later line wins over an earlier one,
  3. the component type's `default`.
A pattern matches an instance by its (qualified) name, by a glob over names (`B*`, `mech_?`,
`gearbox.*`), or by its component type name (`Bearing`).
"""

from __future__ import annotations

import fnmatch
from collections.abc import Iterable, Mapping, Sequence

from bgdsl.compiler.coupling import COUPLING_KEYS, check_coupling_setting
from bgdsl.compiler.expr import ExprError, references
from bgdsl.compiler.scope import ParamScope
from bgdsl.diagnostics import Diagnostic, Note, error
from bgdsl.ir.program import ComponentType, Program
from bgdsl.names import did_you_mean
from bgdsl.syntax import ast
from bgdsl.units import DIMENSIONLESS, TIME, Dim, Quantity

#: Loop-breakers for signal connections (issue: implicit loops), with their arguments and dims.
VIA_KINDS: dict[str, dict[str, Dim]] = {
    "previous": {}, "extrapolate": {"order": DIMENSIONLESS}, "lowpass": {"fc": TIME ** -1},
    "postprocess": {}, "solve": {},
}

#: simulate settings: key → ("time" | "number" | "quantity" | "method" | "name:a|b" | "block" | "cycle")
SIMULATE_KEYS: dict[str, str] = {
    "t_start": "time", "t_end": "time", "output_step": "time", "max_step": "time", "first_step": "time",
    "method": "method", "rtol": "number", "atol": "number", "ledger": "name:exact|postprocess",
    "balance_tol": "number", "cosim": "block", "bearing_life_min": "time", "bearing_s0_min": "number",
    "max_steps": "number", "cycle": "cycle", "steady": "block",
}
COSIM_KEYS: dict[str, str] = {
    "scheme": "name:gauss_seidel|jacobi", "macro_step": "macro", "extrapolation":
    "name:constant|linear|quadratic", "master": "name:units|model", "method": "method",
    **dict.fromkeys(COUPLING_KEYS, "coupling"),  # iterate, tol, max_iter, …: bgdsl.compiler.coupling
}
#: `cycle { angle = 360 deg, of = w_main }`: the angle per cycle of a flow (bgdsl.energy.cycles)
CYCLE_KEYS: dict[str, str] = {"angle": "quantity", "of": "name"}
#: `steady { tol = 1e-4, max_cycles = 50, last = 3 }` (bgdsl.energy.cycles)
STEADY_KEYS: dict[str, str] = {"tol": "number", "max_cycles": "number", "last": "number"}
BLOCK_KEYS: dict[str, Mapping[str, str]] = {"cosim": COSIM_KEYS, "steady": STEADY_KEYS, "cycle": CYCLE_KEYS}
METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def all_variants(program: Program) -> list[str]:
    """What `--all-variants` (and a study's `variants: all`) runs: the model as written, named
    `default`, then every declared variant in declaration order."""
    return ["default", *(v for v in program.variants if v != "default")]


def masking_sets(program: Program, variant: str | None, names: Iterable[str]) -> dict[str, ast.Set]:
    """The `set NAME = …` lines of `variant` (or its bases) that replace a swept parameter NAME
    without using its value: there the sweep changes nothing (the nearest such line, by name)."""
    chain = program.variant_chain(variant) if variant not in (None, "default") else ()
    out: dict[str, ast.Set] = {}
    wanted = set(names)
    for v in chain:  # base first: a later variant's line is the one that applies
        for item in v.items:
            if isinstance(item, ast.Set) and len(item.target.parts) == 1 and item.target.parts[0] in wanted:
                name = item.target.parts[0]
                if any(r.parts == (name,) for r in references(item.value)):
                    out.pop(name, None)  # `set X = 0.8 * X`: it composes with the sweep
                else:
                    out[name] = item
    return out


def matches(pattern: str, instance: str, type_name: str) -> bool:
    return pattern == type_name or fnmatch.fnmatchcase(instance, pattern)


def fidelity_choice(instance: str, ctype: ComponentType, variant_uses: Sequence[ast.Use],
                    cli_uses: Sequence[tuple[str, str]] = ()) -> str:
    """The fidelity of `instance` (see the module docstring for the precedence).
    `variant_uses` are the `use` lines of the variant chain, base first."""
    for pattern, fid in reversed(cli_uses):
        if matches(pattern, instance, ctype.name) and fid in ctype.fidelities:
            return fid
    for use in reversed(variant_uses):
        if any(matches(p.text, instance, ctype.name) for p in use.targets) and use.fidelity in ctype.fidelities:
            return use.fidelity
    return ctype.default


def check_cli_uses(program: Program, instances, uses: Sequence[tuple[str, str]]) -> list[Diagnostic]:
    """`--use PATTERN=FIDELITY` choices against the expanded instances (`BondGraph.instances`):
    a pattern must match something and the fidelity must exist for what it matches."""
    types: dict[str, ComponentType] = {}
    for scope in program.component_scopes.values():
        types.update(scope)
    types.update(program.components)
    out: list[Diagnostic] = []
    for pattern, fid in uses:
        hit = [i for i in instances.values() if matches(pattern, i.name, i.type_name)]
        if not hit:
            out.append(error("EV004", f"--use {pattern}={fid}: `{pattern}` matches no component instance",
                             None, help=did_you_mean(pattern, [*instances, *types])
                             or "give an instance name, a glob over instance names, or a component type"))
            continue
        for type_name in sorted({i.type_name for i in hit}):
            ctype = types.get(type_name)
            if ctype is not None and fid not in ctype.fidelities:
                out.append(error("EV003", f"--use {pattern}={fid}: `{type_name}` has no fidelity `{fid}`", None,
                                 help=did_you_mean(fid, ctype.fidelities)
                                 or f"its fidelities are {', '.join(ctype.fidelities)}"))
    return out


def nested_instances(program: Program, instances: Mapping[str, ComponentType]) -> dict[str, ComponentType]:
    """The model's instances and, qualified (`drive.gear`), every instance declared inside an
    inline fidelity of theirs, at any depth and in any of the fidelities (which one exists in a
    run depends on the fidelity chosen for its parent)."""
    out: dict[str, ComponentType] = {}
    todo: list[tuple[str, ComponentType, tuple[str, ...]]] = [(name, ctype, (ctype.name,))
                                                             for name, ctype in instances.items()]
    while todo:
        name, ctype, path = todo.pop()
        out[name] = ctype
        visible = program.component_scopes.get(ctype.module_key, {})
        for fid in ctype.fidelities.values():
            if not isinstance(fid.impl, ast.Fragment):
                continue
            for stmt in fid.impl.body:
                if not isinstance(stmt, ast.Element):
                    continue
                child = visible.get(stmt.kind)
                if child is not None and child.name not in path:  # a recursive type is the resolver's error
                    todo.append((f"{name}.{stmt.name}", child, (*path, child.name)))
    return dict(sorted(out.items()))


def check_variants(program: Program, instances: Mapping[str, ComponentType]) -> list[Diagnostic]:
    """The variants' `extends`, `use`, `set` and `simulate` lines; `instances` are the model's own
    (`use`/`set` may also name the instances nested in them: `drive.gear`)."""
    out: list[Diagnostic] = []
    variants = program.variants
    instances = nested_instances(program, instances)
    if "default" in variants:
        out.append(error("ER060", "a variant cannot be named `default`: that is the name of the model as "
                         "written", variants["default"].name_span,
                         help="rename the variant; `--variant default` and `--all-variants` already run the "
                              "model as written"))
    for v in variants.values():
        if v.extends is not None and v.extends not in variants:
            out.append(error("EV001", f"variant `{v.name}` extends an unknown variant `{v.extends}`",
                             v.extends_span, help=did_you_mean(v.extends, variants)
                             or (f"the variants are {', '.join(variants)}" if variants else None)))
    cycles = _extends_cycles(variants)
    for v in variants.values():
        if v.name in cycles:
            chain = " → ".join([*cycles[v.name], v.name])
            out.append(error("EV002", f"variant inheritance cycle: {chain}", v.extends_span,
                             help="a variant cannot extend itself, directly or through others"))
    types = {c.name: c for c in program.components.values()}
    for v in variants.values():
        for item in v.items:
            if isinstance(item, ast.Use):
                out.extend(_check_use(item, instances, types))
            elif isinstance(item, ast.Simulate):
                out.extend(check_simulate(item.settings, scope=ParamScope(dict(program.params))))
            else:
                out.extend(_check_set(item, program, instances))
    return out


def _extends_cycles(variants: Mapping[str, ast.Variant]) -> dict[str, list[str]]:
    """Each variant on an `extends` cycle → the cycle read from it (`a → b → a`: a → [a, b]).
    Linear: each variant is walked once (following the chain from every variant, with a list for
    what was seen, took seconds for a few hundred generated variants)."""
    state: dict[str, str] = {}  # "walking" (on the current walk) or "done"
    cycles: dict[str, list[str]] = {}
    for start in variants:
        walk: list[str] = []
        cur: str | None = start
        while cur is not None and cur in variants and cur not in state:
            state[cur] = "walking"
            walk.append(cur)
            cur = variants[cur].extends
        if cur is not None and state.get(cur) == "walking":  # this walk closed a new cycle
            ring = walk[walk.index(cur):]
            for i, name in enumerate(ring):
                cycles[name] = ring[i:] + ring[:i]
        for name in walk:
            state[name] = "done"
    return cycles


def _check_use(use: ast.Use, instances: Mapping[str, ComponentType],
               types: Mapping[str, ComponentType]) -> list[Diagnostic]:
    out: list[Diagnostic] = []
    for pattern in use.targets:
        hit = {n: c for n, c in instances.items() if matches(pattern.text, n, c.name)}
        if not hit:
            if pattern.text in types:  # a type with no instance: the line is harmless but useless
                hit = {}
                ctype = types[pattern.text]
                if use.fidelity not in ctype.fidelities:
                    out.append(_undeclared(use, ctype))
                continue
            out.append(error("EV004", f"`use {pattern.text}` matches no component instance", pattern.span,
                             help=did_you_mean(pattern.text, [*instances, *types])
                             or "name an instance, a glob over instance names, or a component type"))
            continue
        for ctype in {c.name: c for c in hit.values()}.values():
            if use.fidelity not in ctype.fidelities:
                out.append(_undeclared(use, ctype))
    return out


def _undeclared(use: ast.Use, ctype: ComponentType) -> Diagnostic:
    return error("EV003", f"`{ctype.name}` has no fidelity `{use.fidelity}`", use.fidelity_span,
                 notes=[Note(f"`{ctype.name}` is declared here", ctype.decl.name_span)],
                 help=did_you_mean(use.fidelity, ctype.fidelities)
                 or f"its fidelities are {', '.join(ctype.fidelities)}")


class _OwnValue(Exception):
    """`set inst.p = … p …`: the expression uses the instance parameter's own value."""


def _check_set(item: ast.Set, program: Program, instances: Mapping[str, ComponentType]) -> list[Diagnostic]:
    parts = item.target.parts
    scope = ParamScope(dict(program.params))
    try:
        if len(parts) == 1:
            if parts[0] not in program.params:
                return [error("EV004", f"`set {parts[0]}`: no model parameter `{parts[0]}`", item.target.span,
                              help=did_you_mean(parts[0], program.params))]
            from bgdsl.compiler.scope import Override

            ParamScope(dict(program.params), overrides={parts[0]: Override(item.value)}).value(parts[0])
            return []
        inst, pname = ".".join(parts[:-1]), parts[-1]
        ctype = instances.get(inst)
        if ctype is None:
            return [error("EV004", f"`set {item.target.dotted}`: no component instance `{inst}`",
                          item.target.span, help=did_you_mean(inst, instances))]
        if pname not in ctype.params:
            return [error("EV004", f"`{ctype.name}` has no parameter `{pname}`", item.target.span,
                          help=did_you_mean(pname, ctype.params))]
        from bgdsl.compiler.expr import evaluate

        def lookup(ref: ast.Ref):
            # the parameter's own name means its value so far (docs/language.md §19): known only per
            # instance, so the elaboration evaluates and checks such an expression
            if ref.parts == (pname,):
                raise _OwnValue
            return scope.lookup(ref)

        try:
            evaluate(item.value, lookup)
        except _OwnValue:
            return []
    except ExprError as exc:
        return [error(exc.code, exc.message, exc.span, help=exc.help)]
    return []


def check_via(via: ast.Via, scope: ParamScope) -> list[Diagnostic]:
    spec = VIA_KINDS.get(via.kind)
    if spec is None:
        return [error("ER018", f"unknown loop-breaker `via {via.kind}`", via.kind_span,
                      help=did_you_mean(via.kind, VIA_KINDS) or f"use one of {', '.join(VIA_KINDS)}")]
    out: list[Diagnostic] = []
    for arg in via.args:
        if arg.name is None or arg.name not in spec:
            out.append(error("ER018", f"`via {via.kind}` takes "
                             + (", ".join(f"`{k} = …`" for k in spec) or "no arguments"), arg.span))
            continue
        try:
            value = scope.evaluate(arg.value)
        except ExprError as exc:
            out.append(error(exc.code, exc.message, exc.span, help=exc.help))
            continue
        want = spec[arg.name]
        if not isinstance(value, Quantity) or value.dim != want:
            out.append(error("EU002", f"`{arg.name}` of `via {via.kind}` should be {want.in_words()}", arg.span))
    if via.kind == "lowpass" and not any(a.name == "fc" for a in via.args):
        out.append(error("ER018", "`via lowpass` needs its cut-off: `via lowpass(fc = 50 Hz)`", via.span))
    return out


def check_simulate(settings: Iterable[ast.Setting], keys: Mapping[str, str] = SIMULATE_KEYS,
                   where: str = "simulate", scope: ParamScope | None = None) -> list[Diagnostic]:
    """Keys, value kinds and dimensions of `simulate` settings; values may use model parameters."""
    out: list[Diagnostic] = []
    seen: dict[str, ast.Setting] = {}
    scope = scope if scope is not None else ParamScope({})
    for s in settings:
        if s.key in seen:
            out.append(error("ER002", f"`{s.key}` is set twice in {where}", s.key_span,
                             notes=[Note("first set here", seen[s.key].span)]))
            continue
        seen[s.key] = s
        kind = keys.get(s.key)
        if kind is None:
            out.append(error("ER016", f"unknown {where} setting `{s.key}`", s.key_span,
                             help=did_you_mean(s.key, keys) or f"the settings are {', '.join(keys)}"))
            continue
        if kind == "coupling":
            out.extend(check_coupling_setting(s, scope))
            continue
        if kind == "cycle":
            out.extend(_check_cycle(s, scope))
            continue
        if kind == "block":
            if not isinstance(s.value, tuple):
                out.append(error("ER016", f"`{s.key}` is a block: `{s.key} {{ key = value, … }}`", s.span))
            else:
                inner = check_simulate(s.value, BLOCK_KEYS[s.key], where=s.key, scope=scope)
                out.extend(inner or (_check_steady(s, scope) if s.key == "steady" else []))
            continue
        if isinstance(s.value, tuple):
            out.append(error("ER016", f"`{s.key}` takes a value, not a block", s.span))
            continue
        out.extend(_check_setting_value(s, kind, scope))
    return out


def _expr(s: ast.Setting) -> ast.Expr:
    """The value of a setting that check_simulate has seen is not a block."""
    assert not isinstance(s.value, tuple), s.key
    return s.value


def _block(s: ast.Setting) -> tuple[ast.Setting, ...]:
    assert isinstance(s.value, tuple), s.key
    return s.value


_CYCLE_HELP = ("write a period, `cycle = 0.1 s`, or an angle per cycle of a flow, "
               "`cycle { angle = 360 deg, of = w_main }`")


def _check_cycle(s: ast.Setting, scope: ParamScope) -> list[Diagnostic]:
    """`cycle = PERIOD` (a positive time) or `cycle { angle = ANGLE, of = NAME }` (both given, the
    angle positive). Whether NAME exists is decided per variant, at elaboration (ER091)."""
    if not isinstance(s.value, tuple):
        try:
            q = scope.evaluate(_expr(s))
        except ExprError as exc:
            return [error(exc.code, exc.message, exc.span, help=exc.help)]
        if not isinstance(q, Quantity) or q.dim != TIME or not q.value > 0:
            what = f", this is {q.dim.in_words()}" if isinstance(q, Quantity) and q.dim != TIME else ""
            return [error("ER090", f"`cycle` should be a positive time (the period){what}", _expr(s).span,
                          help=_CYCLE_HELP)]
        return []
    out = check_simulate(_block(s), CYCLE_KEYS, where="cycle", scope=scope)
    if out:
        return out
    given = {x.key: x for x in _block(s)}
    missing = [k for k in CYCLE_KEYS if k not in given]
    if missing:
        return [error("ER090", f"`cycle {{ … }}` needs {' and '.join(f'`{k}`' for k in missing)}", s.span,
                      help=_CYCLE_HELP)]
    angle = scope.evaluate(_expr(given["angle"]))
    if not (isinstance(angle, Quantity) and angle.value > 0):
        return [error("ER090", "the `angle` of a cycle must be positive", _expr(given["angle"]).span,
                      help=_CYCLE_HELP)]
    return []


def _number(q: Quantity | str) -> float:
    return q.value if isinstance(q, Quantity) else float("nan")  # text: refused by the checks below


def _check_steady(s: ast.Setting, scope: ParamScope) -> list[Diagnostic]:
    """`steady { tol, max_cycles, last }`: 0 < tol < 1, max_cycles a whole number ≥ 2,
    1 ≤ last < max_cycles (a whole number)."""
    values = {x.key: (x, _number(scope.evaluate(_expr(x)))) for x in _block(s)}
    out: list[Diagnostic] = []
    if "tol" in values and not 0 < values["tol"][1] < 1:
        out.append(error("ER092", "`tol` of `steady` must lie between 0 and 1 (a relative change per cycle)",
                         _expr(values["tol"][0]).span, help="e.g. `steady { tol = 1e-4 }`"))
    for key, low in (("max_cycles", 2), ("last", 1)):
        if key in values:
            v = values[key][1]
            if v != int(v) or v < low:
                out.append(error("ER092", f"`{key}` of `steady` must be a whole number ≥ {low}",
                                 _expr(values[key][0]).span))
    if not out and "last" in values and "max_cycles" in values and values["last"][1] >= values["max_cycles"][1]:
        out.append(error("ER092", "`last` must be smaller than `max_cycles`", _expr(values["last"][0]).span,
                         help="steady state needs `last` cycles after the first one that each change less than `tol`"))
    return out


def _check_setting_value(s: ast.Setting, kind: str, scope: ParamScope) -> list[Diagnostic]:
    value = _expr(s)
    if kind.startswith("name") or kind == "method":
        if kind == "method":
            text = value.value if isinstance(value, ast.String) else (
                value.dotted if isinstance(value, ast.Ref) else None)
            if text is None or text.lower() not in {m.lower() for m in METHODS}:
                return [error("ER016", f"unknown integration method {_show(value)}", value.span,
                              help=did_you_mean(str(text), METHODS) or f"the methods are {', '.join(METHODS)}")]
            return []
        choices = kind.split(":", 1)[1].split("|") if ":" in kind else None
        text = value.dotted if isinstance(value, ast.Ref) else (
            value.value if isinstance(value, ast.String) else None)
        if text is None or (choices and text not in choices):
            return [error("ER016", f"`{s.key}` must be one of {', '.join(choices or ['a name'])}", value.span,
                          help=did_you_mean(str(text), choices or []))]
        return []
    if kind == "macro":
        if isinstance(value, ast.Call) and value.func == "adaptive":
            bad = [a for a in value.args if a.name not in ("tol", "min", "max", "initial")]
            if bad:
                return [error("ER016", "`adaptive` takes tol, min, max and initial", bad[0].span)]
            out = []
            for a in value.args:
                out.extend(_check_setting_value(ast.Setting(a.name or "", a.value, a.span, a.span),
                                                "number" if a.name == "tol" else "time", scope))
            return out
        kind = "time"
    try:
        q = scope.evaluate(value)
    except ExprError as exc:
        return [error(exc.code, exc.message, exc.span, help=exc.help)]
    want = TIME if kind == "time" else DIMENSIONLESS
    if kind == "quantity":  # any dimension: the caller relates it to something else
        if not isinstance(q, Quantity):
            return [error("ER016", f"`{s.key}` should be a number with a unit", value.span)]
    elif not isinstance(q, Quantity) or q.dim != want:
        return [error("EU002" if isinstance(q, Quantity) else "ER016",
                      f"`{s.key}` should be {'a time' if kind == 'time' else 'a plain number'}"
                      + (f", this is {q.dim.in_words()}" if isinstance(q, Quantity) else ""), value.span,
                      help="write it with a time unit, e.g. `1 ms`" if kind == "time" else None)]
    if q.value < 0 or (q.value == 0 and s.key in ("output_step", "max_step", "first_step", "rtol")):
        return [error("ER016", f"`{s.key}` must be positive", value.span)]
    return []


def check_interval(settings: Iterable[ast.Setting], scope: ParamScope) -> list[Diagnostic]:
    """t_end after t_start, and output_step / first_step not longer than the run."""
    found = {s.key: s for s in settings if not isinstance(s.value, tuple)}
    values = {}
    for key in ("t_start", "t_end", "output_step", "first_step"):
        if key in found:
            try:
                q = scope.evaluate(_expr(found[key]))
            except ExprError:
                return []
            if isinstance(q, Quantity):
                values[key] = q.value
    t0, t1 = values.get("t_start", 0.0), values.get("t_end", 1.0)
    if "t_end" in found and t1 <= t0:
        return [error("ER016", f"`t_end` ({t1:g} s) must be after `t_start` ({t0:g} s)", _expr(found["t_end"]).span)]
    for key in ("output_step", "first_step"):
        if key in values and values[key] > t1 - t0:
            return [error("ER016", f"`{key}` ({values[key]:g} s) is longer than the run ({t1 - t0:g} s)",
                          _expr(found[key]).span)]
    return []


def _show(value: ast.Expr) -> str:
    return f"`{value.span.text}`"
