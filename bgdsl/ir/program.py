"""The checked program: what the front end hands to elaboration.

Contract: immutable views over the AST of the root model and its imports, with every name
resolved and every check of the front end passed (names, imports, arguments, units, dimensions,
variants). Parameter *values* are not frozen here: a variant may `set` them, so elaboration
evaluates them again for the variant at hand with `bgdsl.compiler.scope`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TypeVar

from bgdsl.ir.callables import Callables
from bgdsl.syntax import ast


@dataclass(frozen=True)
class ComponentType:
    """A component interface and its fidelities, as declared."""

    decl: ast.Component
    module: ast.Module
    params: Mapping[str, ast.Param]
    ports: Mapping[str, ast.PortDecl]
    inputs: Mapping[str, ast.SignalDecl]
    outputs: Mapping[str, ast.SignalDecl]
    fidelities: Mapping[str, ast.Fidelity]
    default: str
    category: str
    module_key: str = ""  # the loaded file that declares it (its scope for nested components)

    @property
    def name(self) -> str:
        return self.decl.name


@dataclass(frozen=True)
class Program:
    root: ast.Module
    modules: Mapping[str, ast.Module]  # resolved path → module (root included)
    components: Mapping[str, ComponentType]
    params: Mapping[str, ast.Param]  # visible at model level: the model's own and imported ones
    elements: Mapping[str, ast.Element]  # the model's own elements and instances
    connections: tuple[ast.Connection, ...]
    signals: Mapping[str, ast.Signal]
    variants: Mapping[str, ast.Variant]
    simulate: tuple[ast.Setting, ...]
    #: per loaded file: the component types visible there (for components nested in fragments)
    component_scopes: Mapping[str, Mapping[str, ComponentType]] = field(default_factory=dict)
    #: per loaded file: its own parameters (the scope of the components it declares)
    module_params: Mapping[str, Mapping[str, ast.Param]] = field(default_factory=dict)
    #: the functions and tables of the model and every file it imports
    callables: Callables = field(default_factory=Callables)
    #: `run --set` overrides: variants applied after the chosen variant's own chain, as its last word
    cli_variants: tuple[ast.Variant, ...] = ()

    @property
    def name(self) -> str:
        return self.root.name

    def variant_chain(self, name: str) -> tuple[ast.Variant, ...]:
        """The variant and its ancestors, base first (the front end has ruled out cycles)."""
        chain: list[ast.Variant] = []
        current: str | None = name
        while current is not None:
            variant = self.variants[current]
            chain.append(variant)
            current = variant.extends
        return tuple(reversed(chain))


_K = TypeVar("_K")
_V = TypeVar("_V")


def frozen(d: Mapping[_K, _V]) -> Mapping[_K, _V]:
    return MappingProxyType(dict(d))
