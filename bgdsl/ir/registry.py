"""The registry of built-in component implementations (`fidelity skf : bearing.skf(…)`).

Contract: maps dotted names to `Implementation` objects. Built-in ones are registered by bgdsl's
own library modules; third-party packages add theirs through the entry-point group
`bgdsl.implementations` (each entry point names a module or callable that returns an iterable of
`Implementation`), loaded once, on first lookup, the same way as the built-ins. A name is never
silently replaced: an implementation of a plug-in whose name is already taken (a built-in, or an
earlier plug-in) is refused with a warning naming the entry point and its distribution, unless
`BGDSL_PLUGIN_OVERRIDE` lists that name (comma-separated, or `*` for all). `origins()` says
where each implementation comes from ("built-in" or the distribution's name). An implementation
declares its interface — power ports with domain and causality, signal inputs and outputs,
parameters — and `check_interface` proves that a component's fidelity that uses it keeps the
component's interface, naming the port that differs.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from typing import TYPE_CHECKING, cast

from bgdsl.cache import warn
from bgdsl.diagnostics import Diagnostic, Note, error
from bgdsl.syntax import ast

if TYPE_CHECKING:
    from bgdsl.ir.program import ComponentType

ENTRY_POINT_GROUP = "bgdsl.implementations"
#: Names (comma-separated, or `*`) that plug-ins may take over from a built-in or another plug-in.
OVERRIDE_ENV = "BGDSL_PLUGIN_OVERRIDE"
BUILTIN = "built-in"


@dataclass(frozen=True)
class PortSpec:
    domain: str
    causality: str | None = None  # "effort_in" | "flow_in" | None (free)


@dataclass(frozen=True)
class ParamSpec:
    """What a user reads about one parameter of an implementation (`bgdsl components gear.mesh`,
    docs/library.md): its unit as written in a model ("" for a number without unit or a string),
    its default as written in a model ("" when there is none: required, or computed from other
    parameters as `meaning` says) and its meaning, with the valid range where there is one."""

    name: str
    unit: str = ""
    default: str = ""
    meaning: str = ""


@dataclass(frozen=True)
class Implementation:
    """The interface of a built-in implementation; the simulation code lives with it (issue-specific
    modules subclass this and add the equations). `params` may be given as names or as `ParamSpec`s;
    it is kept as the names, in order, and `specs` holds a `ParamSpec` for each."""

    name: str
    ports: Mapping[str, PortSpec]
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    params: tuple[str, ...] | tuple[str | ParamSpec, ...] = ()
    required: tuple[str, ...] = ()
    doc: str = ""
    extra: Mapping[str, object] = field(default_factory=dict)
    #: expand(ctx) builds the implementation's flat elements through an `ExpandContext`
    #: (bgdsl.ir.expand); None for an interface-only declaration.
    expand: Callable[..., None] | None = None
    #: the power terms the implementation contributes, by element role, for `bgdsl components`
    power_terms: tuple[str, ...] = ()
    specs: Mapping[str, ParamSpec] = field(default_factory=dict, compare=False)
    #: the help of a warning about a nonlinear algebraic loop through this implementation's
    #: elements (WC001): the setting that removes the loop. A text, or a function of the
    #: instance's evaluated arguments that returns it ("" for none).
    loop_hint: str | Callable[[Mapping[str, object]], str] = field(default="", compare=False)

    def __post_init__(self) -> None:
        given = [p if isinstance(p, ParamSpec) else ParamSpec(p) for p in self.params]
        specs = {p.name: p for p in given}
        # frozen: the normalised fields are set once, here
        object.__setattr__(self, "params", tuple(specs))
        object.__setattr__(self, "specs", {**specs, **self.specs})

    def check_interface(self, ctype: ComponentType, fid: ast.Fidelity) -> list[Diagnostic]:
        """Compare with the component's declared interface: same ports, domains, causality, signals."""
        out: list[Diagnostic] = []
        decl = ctype.decl
        where = f"fidelity `{fid.name}` ({self.name})"
        for name, port in ctype.ports.items():
            mine = self.ports.get(name)
            if mine is None:
                out.append(error("ER017", f"{where} has no port `{name}`", fid.span,
                                 notes=[Note(f"`{decl.name}` declares port `{name}` here", port.span)],
                                 help=f"{self.name} has ports {', '.join(self.ports) or 'none'}"))
                continue
            if mine.domain != port.domain:
                out.append(error("ER017", f"port `{name}` is {mine.domain} in {where} but {port.domain} in "
                                 f"the interface", fid.span, notes=[Note("declared here", port.span)]))
            if mine.causality is not None and port.causality is not None and mine.causality != port.causality:
                out.append(error("ER017", f"port `{name}` has causality {mine.causality} in {where} but "
                                 f"{port.causality} in the interface", fid.span,
                                 notes=[Note("declared here", port.span)]))
            if mine.causality is not None and port.causality is None:
                out.append(error("ER017", f"{where} fixes the causality of port `{name}` to "
                                 f"{mine.causality}; declare it in the interface", fid.span,
                                 notes=[Note("declared here", port.span)],
                                 help=f"write `port {name} : {port.domain} {mine.causality}` so every "
                                      "fidelity offers the same causality"))
        for name in self.ports:
            if name not in ctype.ports:
                out.append(error("ER017", f"{where} has a port `{name}` that the interface of "
                                 f"`{decl.name}` does not declare", fid.span))
        for sig in self.outputs:
            if sig not in ctype.outputs:
                continue
        for name in ctype.outputs:
            if name not in self.outputs:
                out.append(error("ER017", f"{where} does not provide output `{name}`", fid.span))
        assert isinstance(fid.impl, ast.BuiltinRef)  # only a built-in fidelity names an implementation
        given = {a.name for a in fid.impl.args if a.name is not None}
        names = cast("tuple[str, ...]", self.params)  # __post_init__ has normalised them to names
        for a in fid.impl.args:
            if a.name is None:
                out.append(error("ER007", f"arguments of `{self.name}` must be named", a.span))
            elif a.name not in self.params:
                from bgdsl.names import did_you_mean

                out.append(error("ER007", f"`{self.name}` has no parameter `{a.name}`", a.name_span,
                                 help=did_you_mean(a.name, names)
                                 or f"its parameters are {', '.join(names) or 'none'}"))
        for name in self.required:
            if name not in given:
                out.append(error("ER011", f"`{self.name}` needs parameter `{name}`", fid.impl.span))
        return out


_BUILTIN_MODULES: tuple[str, ...] = ("bgdsl.library.gear", "bgdsl.library.bearing", "bgdsl.library.seal",
                                     "bgdsl.library.motor", "bgdsl.library.cam", "bgdsl.library.control",
                                     "bgdsl.library.shaft", "bgdsl.library.mechanism", "bgdsl.library.fmu")
_EXTERN_MODULES: set[str] = set()
_ORIGINS: dict[str, str] = {}


def register(impls: Iterable[Implementation], table: dict[str, Implementation]) -> None:
    for impl in impls:
        table[impl.name] = impl


def _override_allowed(name: str) -> bool:
    allowed = {n.strip() for n in os.environ.get(OVERRIDE_ENV, "").split(",") if n.strip()}
    return "*" in allowed or name in allowed


def _distribution(ep: metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    name = getattr(dist, "name", None) or (dist.metadata["Name"] if dist is not None else None)
    return name or f"the package of {ep.value}"


def _register_plugin(ep: metadata.EntryPoint, impls: Iterable[Implementation],
                     table: dict[str, Implementation]) -> bool:
    """Add a plug-in's implementations that take no name already given (unless the user allows
    it); warns about each refused one. True when at least one was added."""
    dist = _distribution(ep)
    added = False
    for impl in impls:
        taken = _ORIGINS.get(impl.name)
        if taken is not None and not _override_allowed(impl.name):
            owner = "is built in" if taken == BUILTIN else f"comes from `{taken}`"
            warn(f"plug-in entry point `{ep.name} = {ep.value}` of distribution `{dist}` provides "
                 f"`{impl.name}`, which {owner}; refused (set {OVERRIDE_ENV}={impl.name} to let it "
                 "replace that one)")
            continue
        table[impl.name] = impl
        _ORIGINS[impl.name] = dist
        added = True
    return added


@functools.cache
def registry() -> Mapping[str, Implementation]:
    """All implementations: bgdsl's own, then those of installed plug-ins (a plug-in that fails to
    load is skipped; one that takes a name already given is refused, see the module's contract)."""
    import importlib

    table: dict[str, Implementation] = {}
    _ORIGINS.clear()
    for mod_name in _BUILTIN_MODULES:
        impls = list(importlib.import_module(mod_name).IMPLEMENTATIONS)
        register(impls, table)
        _ORIGINS.update({impl.name: BUILTIN for impl in impls})
        _EXTERN_MODULES.add(mod_name)
    try:
        eps: Iterable[metadata.EntryPoint] = metadata.entry_points(group=ENTRY_POINT_GROUP)
    except Exception:  # a broken plug-in environment must not stop the compiler
        eps = ()
    for ep in eps:
        try:
            loaded = ep.load()
            impls = list(loaded() if callable(loaded) else loaded.IMPLEMENTATIONS)
        except Exception:
            continue
        if _register_plugin(ep, impls, table):
            _EXTERN_MODULES.add(ep.value.split(":")[0])
    return table


def origins() -> Mapping[str, str]:
    """Where each implementation comes from: "built-in" or the plug-in distribution's name."""
    registry()
    return dict(_ORIGINS)


def extern_allowed(module_name: str) -> bool:
    """Whether generated code may bind functions of this module (see bgdsl.runtime.bind)."""
    registry()
    return module_name in _EXTERN_MODULES or any(module_name.startswith(m + ".") for m in _EXTERN_MODULES)


def lookup_builtin(name: str) -> tuple[Implementation | None, list[str]]:
    """(implementation or None, the names that exist — for did-you-mean)."""
    table = registry()
    return table.get(name), sorted(table)
