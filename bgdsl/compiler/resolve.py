"""The resolver: scopes, names, arguments, connections, component interfaces.

Contract: input — the modules of a `LoadResult` (parsed, imports followed); output — a
`Program` and the diagnostics found, all of them in one pass where they are independent. It checks:
what may appear in a library or a model; duplicate names (across imports too); undefined names with
a did-you-mean; element kinds and their arguments; component instances' arguments; component
interfaces (domains, port causality, signals, fidelities, default; that each inline fidelity
connects every interface port exactly once and defines every output); connections (bond vs signal,
undefined ports, strokes, `via`); parameter values, units and dimensions (`bgdsl.compiler.dims`
checks dimensions against bond domains); run-time expressions — sources, moduli, laws, signals —
with the rules of constants (`bgdsl.compiler.rtcheck`); variants and simulate settings
(`bgdsl.compiler.variants`).
It does not expand components or assign causality — elaboration and causality do.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bgdsl.compiler import dims as dimcheck
from bgdsl.compiler.expr import CONSTANTS, FUNCTIONS, ExprError, Value, check_function, evaluate, references
from bgdsl.compiler.loader import gc_paused
from bgdsl.compiler.primitives import ELEMENT_VARIABLES, PRIMITIVES
from bgdsl.compiler.rtcheck import check_runtime
from bgdsl.compiler.scope import ParamScope, annotation_dim, check_annotation
from bgdsl.compiler.tables import load_table
from bgdsl.diagnostics import Diagnostic, DiagnosticBag, Note, error, warning
from bgdsl.ir.callables import Callables, LoadedTable, using
from bgdsl.ir.program import ComponentType, Program, frozen
from bgdsl.ir.registry import lookup_builtin
from bgdsl.names import did_you_mean
from bgdsl.source import Span
from bgdsl.syntax import ast
from bgdsl.units import DIMENSIONLESS, DOMAINS, TIME, Quantity

PORT_CAUSALITIES = ("effort_in", "flow_in")


def expr_diag(exc: ExprError) -> Diagnostic:
    return error(exc.code, exc.message, exc.span, help=exc.help)


# ---------------------------------------------------------------- endpoints


@dataclass(frozen=True)
class End:
    """A resolved end of a connection.

    kind: "element" (primitive or junction), "port" (an interface port inside a fidelity),
    "instance_port" (a power port of a component instance), "signal_out" (something that produces
    a signal: an instance output, a named signal, an interface input), "signal_in" (an instance
    input, or an interface output inside a fidelity)."""

    kind: str
    name: str  # element / instance / port / signal name in the body
    member: str | None  # port or signal name on an instance
    domain: str | None
    span: Span

    @property
    def is_power(self) -> bool:
        return self.kind in ("element", "port", "instance_port")


@dataclass
class BodyEnv:
    """What a body (the model, or one inline fidelity) can see."""

    scope: ParamScope
    components: Mapping[str, ComponentType]
    ports: Mapping[str, ast.PortDecl] = field(default_factory=dict)  # interface ports (fragments)
    inputs: Mapping[str, ast.SignalDecl] = field(default_factory=dict)
    outputs: Mapping[str, ast.SignalDecl] = field(default_factory=dict)
    where: str = "model"


@dataclass
class Body:
    elements: dict[str, ast.Element] = field(default_factory=dict)
    signals: dict[str, ast.Signal] = field(default_factory=dict)
    params: dict[str, ast.Param] = field(default_factory=dict)
    connections: list[ast.Connection] = field(default_factory=list)
    bonds: list[tuple[ast.Connection, End, End]] = field(default_factory=list)


class Resolver:
    def __init__(self, modules: Mapping[str, ast.Module], imports: Mapping[str, list[str]]):
        self.modules = modules
        self.imports = imports
        self.bag = DiagnosticBag()
        self.module_params: dict[str, dict[str, ast.Param]] = {}
        self.module_components: dict[str, dict[str, ComponentType]] = {}
        self.module_scopes: dict[str, ParamScope] = {}
        self._default_scopes: dict[tuple[str, str], ParamScope] = {}  # component → its declared values
        self.visible_components: dict[str, dict[str, ComponentType]] = {}

    # ------------------------------------------------------------ entry
    def run(self, root_key: str) -> Program | None:
        callables = self._callables()
        with using(callables):
            return self._run(root_key, callables)

    def _callables(self) -> Callables:
        """The functions and tables of every loaded file (one namespace, like component types),
        each table read and checked, each function body checked once on its own."""
        functions: dict[str, ast.Function] = {}
        tables: dict[str, LoadedTable] = {}
        seen: dict[str, Span] = {}
        for key, module in self.modules.items():
            for stmt in module.body:
                if not isinstance(stmt, ast.Function | ast.TableDecl):
                    continue
                if stmt.name in FUNCTIONS or stmt.name in CONSTANTS or stmt.name == "t":
                    self.bag.add(error("ER082", f"`{stmt.name}` is a built-in name of the language",
                                       stmt.name_span, help="give the function or table another name"))
                    continue
                if stmt.name in seen:
                    self._duplicate(stmt.name, stmt.name_span, seen[stmt.name])
                    continue
                seen[stmt.name] = stmt.name_span
                if isinstance(stmt, ast.Function):
                    functions[stmt.name] = stmt
                    continue
                table, diags = load_table(stmt, Path(key).parent)
                self.bag.extend(diags)
                if table is not None:
                    tables[stmt.name] = table
        callables = Callables(frozen(functions), frozen(tables))
        with using(callables):
            for fn in functions.values():
                self.bag.extend(check_function(fn))
        return callables

    def _run(self, root_key: str, callables: Callables) -> Program | None:
        for key, module in self.modules.items():
            self._declare_module(key, module)
        root = self.modules[root_key]
        if root.kind != "model":
            self.bag.add(error("ER010", f"`{root.name}` is a library; only a `model` can be checked or run",
                               root.name_span, help="import it from a model: `import \"…\"`"))
            return None
        scope = self.module_scopes[root_key]
        env = BodyEnv(scope, self.visible_components[root_key])
        body = self._check_body(root.body, env, top_level=True)
        for name in scope.params:
            self._eval_param(scope, name)
        from bgdsl.compiler.variants import check_interval, check_simulate, check_variants

        variants = {s.name: s for s in root.body if isinstance(s, ast.Variant)}
        program = Program(
            root=root, modules=frozen(self.modules), components=frozen(self.visible_components[root_key]),
            params=frozen(dict(scope.params) | {n: p for n, p in self._imported_params(root_key).items()
                                                 if n not in scope.params}),
            elements=frozen(body.elements), connections=tuple(body.connections),
            signals=frozen(body.signals), variants=frozen(variants),
            simulate=tuple(s for st in root.body if isinstance(st, ast.Simulate) for s in st.settings),
            component_scopes=frozen({k: frozen(v) for k, v in self.visible_components.items()}),
            module_params=frozen({k: frozen(v) for k, v in self.module_params.items()}),
            callables=callables)
        self.bag.extend(check_variants(program, self._instance_types(body, root_key)))
        sim_scope = ParamScope(dict(program.params))
        self.bag.extend(check_simulate(program.simulate, scope=sim_scope))
        self.bag.extend(check_interval(program.simulate, sim_scope))
        return program

    # ------------------------------------------------------------ modules
    def _imported_params(self, key: str) -> dict[str, ast.Param]:
        out: dict[str, ast.Param] = {}
        for imp in self.imports.get(key, ()):
            out.update(self.module_params.get(imp, {}))
        return out

    def _declare_module(self, key: str, module: ast.Module) -> None:
        seen: dict[str, Span] = {}
        params: dict[str, ast.Param] = {}
        components: dict[str, ast.Component] = {}
        for stmt in module.body:
            if module.kind == "library" and not isinstance(stmt, ast.Import | ast.Param | ast.Component
                                                           | ast.Function | ast.TableDecl):
                self.bag.add(error("ER009", f"a library holds components, parameters, functions and tables; "
                                   f"{_describe(stmt)} belongs in a model", stmt.span,
                                   help="move it into the model that imports this library"))
                continue
            name, span = _declared_name(stmt)
            if name is None:
                continue
            assert span is not None  # a declared name comes with its span
            if name in seen:
                self._duplicate(name, span, seen[name])
                continue
            seen[name] = span
            if isinstance(stmt, ast.Param):
                params[name] = stmt
            elif isinstance(stmt, ast.Component):
                components[name] = stmt
        # imported names: visible, but a clash with a local or another import is an error
        imported_params: dict[str, ast.Param] = {}
        imported_components: dict[str, ComponentType] = {}
        for imp in self.imports.get(key, ()):
            for name, p in self.module_params.get(imp, {}).items():
                self._clash(name, p.name_span, seen, imported_params, imported_components)
                imported_params.setdefault(name, p)
            for name, c in self.module_components.get(imp, {}).items():
                self._clash(name, c.decl.name_span, seen, imported_params, imported_components)
                imported_components.setdefault(name, c)
        parent = ParamScope(imported_params, what="imported parameter") if imported_params else None
        scope = ParamScope(params, parent=parent)
        self.module_scopes[key] = scope
        self.module_params[key] = params
        visible = dict(imported_components)
        self.visible_components[key] = visible
        own: dict[str, ComponentType] = {}
        for name, decl in components.items():
            ctype = self._component_type(decl, module, key)
            own[name] = ctype
            visible[name] = ctype
        self.module_components[key] = own
        for name in params:
            self._eval_param(scope, name)
        for ctype in own.values():
            self._check_component(ctype, scope, visible)

    def _clash(self, name: str, span: Span, seen: Mapping[str, Span], params: Mapping, comps: Mapping) -> None:
        if name in seen:
            self._duplicate(name, seen[name], span, "imported")
        elif name in params or name in comps:
            other = params[name].name_span if name in params else comps[name].decl.name_span
            if other != span:
                self._duplicate(name, span, other, "imported")

    def _duplicate(self, name: str, span: Span, first: Span, how: str = "declared") -> None:
        self.bag.add(error("ER002", f"duplicate name `{name}`", span, label="declared again here",
                           notes=[Note(f"`{name}` is first {how} here", first)],
                           help="rename one of them; names are unique within a model or library "
                                "and its imports"))

    def _eval_param(self, scope: ParamScope, name: str) -> Value | None:
        try:
            return scope.value(name)
        except ExprError as exc:
            self.bag.add(expr_diag(exc))
            return None

    # ------------------------------------------------------------ components
    def _component_type(self, decl: ast.Component, module: ast.Module, key: str) -> ComponentType:
        seen: dict[str, Span] = {}
        params: dict[str, ast.Param]
        ports: dict[str, ast.PortDecl]
        inputs: dict[str, ast.SignalDecl]
        outputs: dict[str, ast.SignalDecl]
        fids: dict[str, ast.Fidelity]
        params, ports, inputs, outputs, fids = {}, {}, {}, {}, {}
        target: Any  # `params` or `ports`, each paired with its own group below
        for group, target in ((decl.params, params), (decl.ports, ports)):
            for item in group:
                if item.name in seen:
                    self._duplicate(item.name, item.name_span, seen[item.name])
                    continue
                seen[item.name] = item.name_span
                target[item.name] = item
        for sig in decl.signals:
            if sig.name in seen:
                self._duplicate(sig.name, sig.name_span, seen[sig.name])
                continue
            seen[sig.name] = sig.name_span
            (inputs if sig.direction == "input" else outputs)[sig.name] = sig
        for fid in decl.fidelities:
            if fid.name in fids:
                self._duplicate(fid.name, fid.name_span, fids[fid.name].name_span)
                continue
            fids[fid.name] = fid
        if decl.default is not None:
            default = decl.default.name
        elif fids:
            default = next(iter(fids))
        else:
            default = ""
        category = decl.category.name if decl.category is not None else "other"
        return ComponentType(decl, module, frozen(params), frozen(ports), frozen(inputs), frozen(outputs),
                             frozen(fids), default, category, key)

    def _check_component(self, ctype: ComponentType, module_scope: ParamScope,
                         visible: Mapping[str, ComponentType]) -> None:
        decl = ctype.decl
        for port in decl.ports:
            if port.domain not in DOMAINS:
                self.bag.add(error("ER012", f"unknown domain `{port.domain}`", port.domain_span,
                                   help=did_you_mean(port.domain, DOMAINS)
                                   or f"the domains are {', '.join(DOMAINS)}"))
            if port.causality is not None and port.causality not in PORT_CAUSALITIES:
                self.bag.add(error("ER012", f"unknown port causality `{port.causality}`",
                                   port.causality_span,
                                   help="write `effort_in` (the port receives effort and returns flow) "
                                        "or `flow_in`, or nothing for free causality"))
        for sig in decl.signals:
            try:
                if sig.unit is not None:
                    annotation_dim(sig.unit)
                if sig.default is not None:
                    value = evaluate(sig.default, module_scope_with(ctype, module_scope).lookup)
                    check_annotation(sig, value)
            except ExprError as exc:
                self.bag.add(expr_diag(exc))
        if not ctype.fidelities:
            self.bag.add(error("ER014", f"component `{decl.name}` has no fidelity", decl.name_span,
                               help="add `fidelity NAME { … }` or `fidelity NAME : library.impl`"))
        elif decl.default is not None and decl.default.name not in ctype.fidelities:
            self.bag.add(error("ER014", f"default fidelity `{decl.default.name}` is not declared",
                               decl.default.span,
                               help=did_you_mean(decl.default.name, ctype.fidelities)
                               or f"the fidelities are {', '.join(ctype.fidelities)}"))
        scope = ParamScope(dict(ctype.params), parent=module_scope, what="component parameter")
        for p in decl.params:
            if p.value is not None:
                self._eval_param(scope, p.name)
            elif p.unit is not None:
                try:
                    annotation_dim(p.unit)
                except ExprError as exc:
                    self.bag.add(expr_diag(exc))
        for fid in ctype.fidelities.values():
            if isinstance(fid.impl, ast.BuiltinRef):
                self._check_builtin(ctype, fid, scope)
            else:
                env = BodyEnv(_placeholder_scope(scope, ctype), visible, ctype.ports, ctype.inputs,
                              ctype.outputs, where=f"fidelity `{fid.name}` of `{decl.name}`")
                self._check_fragment(ctype, fid, env)

    def _check_builtin(self, ctype: ComponentType, fid: ast.Fidelity, scope: ParamScope) -> None:
        ref = fid.impl
        assert isinstance(ref, ast.BuiltinRef)
        impl, candidates = lookup_builtin(ref.dotted)
        if impl is None:
            self.bag.add(error("ER013", f"unknown built-in implementation `{ref.dotted}`", ref.span,
                               help=did_you_mean(ref.dotted, candidates)
                               or ("the registry has " + ", ".join(sorted(candidates)) if candidates else
                                   "no built-in implementations are installed; write the fidelity "
                                   "inline as `fidelity NAME { … }`")))
            return
        for problem in impl.check_interface(ctype, fid):
            self.bag.add(problem)

    def _check_fragment(self, ctype: ComponentType, fid: ast.Fidelity, env: BodyEnv) -> None:
        frag = fid.impl
        assert isinstance(frag, ast.Fragment)
        body = self._check_body(frag.body, env, top_level=False)
        used: dict[str, list[ast.Connection]] = {}
        for conn, a, b in body.bonds:
            for end in (a, b):
                if end.kind == "port":
                    used.setdefault(end.name, []).append(conn)
        for name, port in ctype.ports.items():
            uses = used.get(name, [])
            if len(uses) != 1:
                how = "is not connected" if not uses else f"is connected {len(uses)} times"
                self.bag.add(error(
                    "ER017", f"interface port `{name}` {how} in fidelity `{fid.name}`",
                    uses[1].span if len(uses) > 1 else fid.name_span,
                    notes=[Note(f"port `{name}` is declared here", port.span)],
                    help="every fidelity keeps the interface: each port is bonded exactly once "
                         "inside it (bond it to a junction to share it)"))
        for name, out in ctype.outputs.items():
            if name not in body.signals:
                self.bag.add(error(
                    "ER017", f"output `{name}` is not defined in fidelity `{fid.name}`", fid.name_span,
                    notes=[Note(f"output `{name}` is declared here", out.span)],
                    help=f"define it in the fidelity: `signal {name} = …`"))

    # ------------------------------------------------------------ bodies
    def _check_body(self, stmts: Iterable[ast.Statement], env: BodyEnv, top_level: bool) -> Body:
        body = Body()
        errors_before = len(self.bag.errors())
        # Top-level names were checked for duplicates with the module's other declarations; a
        # fragment's names share one namespace with the component's ports, inputs and parameters.
        seen: dict[str, Span] = {n: p.name_span for n, p in env.ports.items()}
        seen.update({n: s.name_span for n, s in env.inputs.items()})
        if not top_level:
            seen.update({n: p.name_span for n, p in env.scope.params.items()})
        local_params: dict[str, ast.Param] = {}
        for stmt in stmts:
            if isinstance(stmt, ast.Connection):
                body.connections.append(stmt)
                continue
            if not isinstance(stmt, ast.Param | ast.Element | ast.Signal):
                continue
            if isinstance(stmt, ast.Param) and top_level:
                continue
            if not top_level and stmt.name in seen:
                self._duplicate(stmt.name, stmt.name_span, seen[stmt.name])
                continue
            seen[stmt.name] = stmt.name_span
            if isinstance(stmt, ast.Param):
                local_params[stmt.name] = stmt
            elif isinstance(stmt, ast.Element):
                body.elements[stmt.name] = stmt
            else:
                body.signals[stmt.name] = stmt
        scope = env.scope
        if local_params:
            scope = ParamScope(local_params, parent=env.scope, what="fragment parameter")
            for name in local_params:
                self._eval_param(scope, name)
        body.params = local_params
        for el in body.elements.values():
            self._check_element(el, scope, env, body)
        for conn in body.connections:
            self._check_connection(conn, env, body)
        for sig in body.signals.values():
            self._check_signal_expr(sig.value, scope, env, body)
        self._check_signal_sinks(body, env)
        at: dict[str, list[tuple[int, str]]] = {}
        efforts = None
        if len(self.bag.errors()) == errors_before:  # dimensions only make sense on a sound body
            mismatches, at, efforts = dimcheck.infer_body_dims(body, scope)
            self.bag.extend(mismatches)
            if mismatches:
                efforts = None  # which side of a mismatch is right is the user's call
        # names, arity and dimensions inside run-time expressions (bonds unknown if the body is unsound)
        self.bag.extend(check_runtime(body, scope, env, efforts, at))
        return body

    def _check_element(self, el: ast.Element, scope: ParamScope, env: BodyEnv, body: Body) -> None:
        spec = PRIMITIVES.get(el.kind)
        if spec is not None:
            self._check_primitive_args(el, spec, scope, env, body)
            return
        ctype = env.components.get(el.kind)
        if ctype is None:
            candidates = [k for k in PRIMITIVES if not k.isdigit()] + list(env.components)
            self.bag.add(error("ER008", f"unknown element kind or component `{el.kind}`", el.kind_span,
                               help=did_you_mean(el.kind, candidates)
                               or "the primitive elements are Se Sf I C R TF GY MSe MSf MR MTF MGY, "
                                  "the junctions 0 and 1; components must be declared or imported"))
            return
        given: dict[str, ast.Arg] = {}
        for arg in el.args or ():
            if arg.name is None:
                self.bag.add(error("ER007", f"arguments of component `{ctype.name}` must be named",
                                   arg.span, help=f"write `{el.kind}(NAME = value)`; its parameters are "
                                   + (", ".join(ctype.params) or "none")))
                continue
            if arg.name in given:
                self.bag.add(error("ER007", f"argument `{arg.name}` is given twice", arg.name_span))
                continue
            if arg.name not in ctype.params:
                self.bag.add(error("ER007", f"`{ctype.name}` has no parameter `{arg.name}`", arg.name_span,
                                   help=did_you_mean(arg.name, ctype.params)
                                   or f"its parameters are {', '.join(ctype.params) or 'none'}"))
                continue
            given[arg.name] = arg
            try:
                value = evaluate(arg.value, scope.lookup)
                check_annotation(ctype.params[arg.name], value, arg.value)
            except ExprError as exc:
                self.bag.add(expr_diag(exc))
                continue
            self._check_default_kind(ctype, arg, value)
        for name, p in ctype.params.items():
            if p.value is None and name not in given:
                self.bag.add(error("ER011", f"missing parameter `{name}` of `{ctype.name}`", el.span,
                                   notes=[Note(f"`{name}` is declared here without a default", p.span)],
                                   help=f"give it: `{el.name} : {ctype.name}({name} = …)`"))

    def _check_default_kind(self, ctype: ComponentType, arg: ast.Arg, value: Value) -> None:
        """A parameter declared without a unit takes the dimension (or the string kind) of its
        default: `Motor(P_rated = 4 kg)` against `P_rated = 4 kW` is refused at the argument."""
        assert arg.name is not None  # called for named arguments only
        p = ctype.params[arg.name]
        if p.unit is not None or p.value is None:
            return
        key = (ctype.module_key, ctype.name)
        if key not in self._default_scopes:
            self._default_scopes[key] = ParamScope(dict(ctype.params), parent=self.module_scopes.get(
                ctype.module_key), what="component parameter")
        try:
            default = self._default_scopes[key].value(arg.name)
        except ExprError:
            return  # the component's own error, reported with its declaration
        declared = Note(f"`{arg.name}` is declared here with the default `{p.value.span.text}`", p.span)
        if isinstance(default, str) != isinstance(value, str):
            self.bag.add(error("EU005", f"`{arg.name}` of `{ctype.name}` is a "
                               f"{'string' if isinstance(default, str) else 'number'} (by its default); "
                               "the argument is not", arg.value.span, notes=[declared]))
        elif isinstance(default, Quantity) and isinstance(value, Quantity) and default.dim != value.dim:
            self.bag.add(error(
                "EU002", f"dimension mismatch: `{arg.name}` of `{ctype.name}` is {default.dim.in_words()} "
                f"(by its default), the argument is {value.dim.in_words()}", arg.value.span, notes=[declared],
                help=(f"write a plain number; or, if `{arg.name}` has a dimension, declare it in the component: "
                      f"`{arg.name} : {value.dim} = …`") if default.dim.is_dimensionless
                else f"write the value with a unit of {default.dim}"))

    def _check_primitive_args(self, el: ast.Element, spec, scope: ParamScope, env: BodyEnv,
                              body: Body) -> None:
        args = el.args or ()
        if spec.n_ports == 0:
            return
        positional = [a for a in args if a.name is None]
        named: dict[str, ast.Arg] = {}
        for a in args:
            if a.name is None:
                continue
            if a.name in named:
                self.bag.add(error("ER007", f"argument `{a.name}` is given twice", a.name_span))
            elif a.name not in spec.keywords:
                self.bag.add(error("ER007", f"`{el.kind}` has no argument `{a.name}`", a.name_span,
                                   help=did_you_mean(a.name, spec.keywords)
                                   or f"`{el.kind}` takes {_signature(spec)}"))
            else:
                named[a.name] = a
        laws = [named[k] for k, _ in spec.laws if k in named]
        main_given = len(positional) + (1 if spec.linear in named else 0) + len(laws)
        if len(positional) > 1 or main_given != 1:
            self.bag.add(error("ER006", f"`{el.kind}` takes {_signature(spec)}; "
                               f"{_count(len(args))} given" if main_given != 0 or args else
                               f"`{el.kind}` needs an argument: {_signature(spec)}", el.span,
                               help=_example(spec)))
        law_vars = {k: v for k, v in spec.laws}
        for a in args:
            if a.name in law_vars:
                self._check_signal_expr(a.value, scope, env, body, law_var=law_vars[a.name])
            elif spec.modulated or (spec.time_varying and (spec.initial is None or a.name != spec.initial)):
                self._check_signal_expr(a.value, scope, env, body, allow_signals=spec.modulated)
            else:
                try:
                    evaluate(a.value, scope.lookup)
                except ExprError as exc:
                    self.bag.add(expr_diag(exc))

    def _check_signal_expr(self, expr: ast.Expr, scope: ParamScope, env: BodyEnv, body: Body,
                           law_var: str | None = None, allow_signals: bool = True) -> None:
        """Names in a run-time expression: parameters, `t`, law variables, signals, element variables."""
        for ref in references(expr):
            head = ref.parts[0]
            if len(ref.parts) == 1:
                if head == "t" or head == law_var:
                    continue
                if allow_signals and (head in body.signals or head in env.inputs):
                    continue
                if scope.has(head):
                    continue
                pool = [*scope.names(), "t", *body.signals, *env.inputs] + ([law_var] if law_var else [])
                hint: str | None
                if head in body.elements:
                    hint = f"`{head}` is an element; use one of its variables, e.g. `{head}.f`"
                elif law_var is not None:
                    hint = " ".join(filter(None, [did_you_mean(head, pool),
                                                   f"a law may use `{law_var}`, parameters and `t`"]))
                else:
                    hint = did_you_mean(head, pool)
                self.bag.add(error("ER001", f"undefined name `{head}`", ref.span, help=hint))
                continue
            if not allow_signals:
                self.bag.add(error("EU005", f"`{ref.dotted}` is a run-time value; it cannot be used here",
                                   ref.span, help="use a modulated element (MSe, MSf, MR, MTF, MGY) "
                                                  "for a modulus that depends on signals"))
                continue
            self._check_dotted(ref, env, body)

    def _check_dotted(self, ref: ast.Ref, env: BodyEnv, body: Body) -> None:
        head, rest = ref.parts[0], ref.parts[1:]
        el = body.elements.get(head)
        if el is None:
            pool = [*body.elements, *body.signals]
            hint = (f"`{head}` is a parameter (a constant); variables like `.e`, `.f` belong to elements"
                    if env.scope.has(head) else did_you_mean(head, pool))
            self.bag.add(error("ER001", f"undefined name `{head}`", ref.span, help=hint))
            return
        member = ".".join(rest)
        if el.kind in PRIMITIVES:
            allowed = ["e", "f"] + (["p"] if el.kind == "I" else []) + (["q"] if el.kind == "C" else [])
            if member not in allowed:
                self.bag.add(error("ER001", f"`{el.kind}` element `{head}` has no variable `{member}`",
                                   ref.span, help=f"its variables are {', '.join(allowed)} "
                                   f"({', '.join(ELEMENT_VARIABLES[v] for v in allowed)})"))
            return
        ctype = env.components.get(el.kind)
        if ctype is None:
            return  # reported with the element
        if member in ctype.outputs or member in ctype.inputs:
            return
        if len(rest) == 2 and rest[0] in ctype.ports and rest[1] in ("e", "f"):
            return
        pool = [*ctype.outputs, *ctype.inputs, *(f"{p}.e" for p in ctype.ports),
                *(f"{p}.f" for p in ctype.ports)]
        self.bag.add(error("ER005", f"`{ctype.name}` instance `{head}` has no signal `{member}`", ref.span,
                           help=did_you_mean(member, pool) or f"its signals are {', '.join(pool) or 'none'}"))

    # ------------------------------------------------------------ connections
    def _resolve_end(self, ref: ast.PortRef, env: BodyEnv, body: Body) -> End | None:
        head, rest = ref.parts[0], ref.parts[1:]
        el: ast.Element | None
        if not rest:
            if head in body.elements:
                el = body.elements[head]
                if el.kind in PRIMITIVES:
                    return End("element", head, None, None, ref.span)
                ctype = env.components.get(el.kind)
                if ctype is not None:
                    if len(ctype.ports) == 1:
                        (pname, pdecl), = ctype.ports.items()
                        return End("instance_port", head, pname, pdecl.domain, ref.span)
                    self.bag.add(error("ER005", f"`{head}` is a `{ctype.name}` with "
                                       f"{len(ctype.ports)} ports; name the port", ref.span,
                                       help="write `" + head + "." + (next(iter(ctype.ports), "port"))
                                       + "`; its ports are " + (", ".join(ctype.ports) or "none")))
                return None
            if head in env.ports:
                return End("port", head, None, env.ports[head].domain, ref.span)
            if head in env.inputs:
                return End("signal_out", head, None, None, ref.span)
            if head in env.outputs:
                return End("signal_in", head, None, None, ref.span)
            if head in body.signals:
                return End("signal_out", head, None, None, ref.span)
            pool = [*body.elements, *env.ports, *env.inputs, *env.outputs, *body.signals]
            self.bag.add(error("ER005", f"undefined port `{head}`", ref.span,
                               help=did_you_mean(head, pool) or "declare the element before bonding it"))
            return None
        el = body.elements.get(head)
        if el is None:
            pool = list(body.elements)
            self.bag.add(error("ER005", f"undefined port `{ref.dotted}`: no element `{head}`", ref.span,
                               help=did_you_mean(head, pool)))
            return None
        member = ".".join(rest)
        if el.kind in PRIMITIVES:
            self.bag.add(error("ER005", f"`{head}` is a primitive `{el.kind}`; it has no port `{member}`",
                               ref.span, help=f"bond to `{head}` itself; a two-port (TF, GY) takes its "
                                              "first bond pointing in and its second pointing out"))
            return None
        ctype = env.components.get(el.kind)
        if ctype is None:
            return None
        if member in ctype.ports:
            return End("instance_port", head, member, ctype.ports[member].domain, ref.span)
        if member in ctype.outputs:
            return End("signal_out", head, member, None, ref.span)
        if member in ctype.inputs:
            return End("signal_in", head, member, None, ref.span)
        pool = [*ctype.ports, *ctype.inputs, *ctype.outputs]
        self.bag.add(error("ER005", f"`{ctype.name}` instance `{head}` has no port or signal `{member}`",
                           ref.span, help=did_you_mean(member, pool)
                           or f"its ports and signals are {', '.join(pool) or 'none'}"))
        return None

    def _check_connection(self, conn: ast.Connection, env: BodyEnv, body: Body) -> None:
        a = self._resolve_end(conn.src, env, body)
        b = self._resolve_end(conn.dst, env, body)
        if a is None or b is None:
            return
        if a.is_power and b.is_power:
            if conn.via is not None:
                self.bag.add(error("ER018", "`via` breaks loops in signal connections; this is a bond",
                                   conn.via.span, help="remove `via …`; power bonds need no loop-breaker"))
            if a.domain and b.domain and a.domain != b.domain:
                self.bag.add(error("EU002", f"dimension mismatch: bond between a {a.domain} port and a "
                                   f"{b.domain} port", conn.span,
                                   help="connect them through a transformer (TF) or gyrator (GY) that "
                                        "converts between the domains"))
            body.bonds.append((conn, a, b))
            return
        if a.is_power != b.is_power:
            power, sig = (a, b) if a.is_power else (b, a)
            self.bag.add(error("ER015", f"`{power.span.text}` is a power port but `{sig.span.text}` is a "
                               "signal", conn.span,
                               help="a bond joins two power ports; use a sensor `signal` or a modulated "
                                    "element to turn one into the other"))
            return
        if conn.stroke != "none":
            self.bag.add(error("ER015", "causal strokes belong on bonds; this connects signals", conn.span,
                               help="write `->` for a signal connection"))
        if a.kind != "signal_out":
            self.bag.add(error("ER015", f"`{conn.src.dotted}` is a signal input; a signal flows from an "
                               "output to an input", conn.src.span,
                               help=f"swap the ends: `{conn.dst.dotted} -> {conn.src.dotted}`"
                               if b.kind == "signal_out" else None))
        elif b.kind != "signal_in":
            self.bag.add(error("ER015", f"`{conn.dst.dotted}` is a signal output; it cannot be driven",
                               conn.dst.span))
        if conn.via is not None:
            from bgdsl.compiler.variants import check_via

            self.bag.extend(check_via(conn.via, env.scope))

    def _check_signal_sinks(self, body: Body, env: BodyEnv) -> None:
        driven: dict[str, ast.Connection] = {}
        for conn in body.connections:
            key = conn.dst.dotted
            if key in driven and len(conn.dst.parts) > 1:
                self.bag.add(error("ER015", f"signal input `{key}` is driven twice", conn.span,
                                   notes=[Note("first driven here", driven[key].span)],
                                   help="add the signals with a `signal` expression and connect that"))
            driven.setdefault(key, conn)
        for name, el in body.elements.items():
            ctype = env.components.get(el.kind)
            if ctype is None:
                continue
            for iname, decl in ctype.inputs.items():
                if decl.default is None and f"{name}.{iname}" not in driven:
                    self.bag.add(error("ER011", f"input `{iname}` of `{name}` is not connected and has "
                                       "no default", el.span,
                                       notes=[Note(f"`{iname}` is declared here", decl.span)],
                                       help=f"connect it (`… -> {name}.{iname}`) or give the input a "
                                            "default"))

    def _instance_types(self, body: Body, root_key: str) -> dict[str, ComponentType]:
        comps = self.visible_components[root_key]
        return {n: comps[e.kind] for n, e in body.elements.items() if e.kind in comps}


def module_scope_with(ctype: ComponentType, module_scope: ParamScope) -> ParamScope:
    """The scope of a component's own declarations: its parameters, then its library's."""
    return ParamScope(dict(ctype.params), parent=module_scope)


def _placeholder_scope(scope: ParamScope, ctype: ComponentType) -> ParamScope:
    """A component's scope for checking its fidelities, with required parameters (no default)
    standing in as NaN of their annotated dimension: their values come from each instance."""
    from bgdsl.compiler.scope import Override

    values: dict[str, Value] = {}
    for name, p in ctype.params.items():
        if p.value is None:
            dim = DIMENSIONLESS
            if p.unit is not None:
                with contextlib.suppress(ExprError):
                    dim = annotation_dim(p.unit)
            values[name] = Quantity(math.nan, dim)
    overrides = {n: Override(expr=ast.Number(0.0, None, p.span), values=values) for n, p in
                 ctype.params.items() if n in values}
    return ParamScope(dict(ctype.params), parent=scope.parent, overrides=overrides)


def _declared_name(stmt) -> tuple[str | None, Span | None]:
    if isinstance(stmt, ast.Param | ast.Element | ast.Signal | ast.Component | ast.Variant | ast.Function
                  | ast.TableDecl):
        return stmt.name, stmt.name_span
    return None, None


def _describe(stmt) -> str:
    return {ast.Element: "an element", ast.Connection: "a bond or connection", ast.Signal: "a signal",
            ast.Variant: "a variant", ast.Simulate: "a `simulate` block"}.get(type(stmt), "this")


def _signature(spec) -> str:
    parts = []
    if spec.linear:
        parts.append(f"one value ({spec.linear})")
    for k, v in spec.laws:
        parts.append(f"a law `{k} = expression of {v}`")
    text = " or ".join(parts)
    if spec.initial:
        text += f", and optionally `{spec.initial} = …`"
    return text


def _count(n: int) -> str:
    return f"{n} argument{'s' if n != 1 else ''}"


def _example(spec) -> str:
    examples = {"Se": "Se(10 N)", "Sf": "Sf(1 m/s)", "R": "R(2 N*s/m) or R(e = b*f + c*f^3)",
                "C": "C(0.01 m/N, q0 = 0.1 m) or C(e = k*q)", "I": "I(1 kg, p0 = 0) or I(f = p/m)",
                "TF": "TF(3.2)", "GY": "GY(0.1 N*m/A)", "MSe": "MSe(ctrl.torque)", "MSf": "MSf(u)",
                "MR": "MR(r0*(1 + valve.x))", "MTF": "MTF(cam.ratio)", "MGY": "MGY(k*field.i)"}
    return "for example " + examples.get(spec.kind, spec.kind + "(…)")


def resolve(load_result) -> tuple[Program | None, list[Diagnostic]]:
    """Resolve a loaded model. Returns (program or None, diagnostics)."""
    if load_result.root is None:
        return None, list(load_result.diagnostics)
    root_key = next(k for k, m in load_result.modules.items() if m is load_result.root)
    with gc_paused():  # see there: the collector would rescan the whole AST again and again
        resolver = Resolver(load_result.modules, load_result.imports)
        resolver.bag.extend(load_result.diagnostics)
        program = resolver.run(root_key)
        diags = sorted(resolver.bag.items, key=Diagnostic.sort_key)
    return program, diags


__all__ = ["TIME", "End", "Resolver", "expr_diag", "resolve", "warning"]
