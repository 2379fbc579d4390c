"""What the energy layer reads of a compiled model, stated as Protocols.

Contract: `bgdsl.energy` sits below `bgdsl.compiler` (docs/architecture.md), so it cannot name the
compiler's `CompiledModel` and `EquationSystem`, not even for annotations (the layer contract
counts those imports too). These Protocols list the attributes the energy code reads; the
compiler's classes satisfy them structurally, and mypy checks that at every call.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Protocol

from bgdsl.ir import bondgraph as bg


class CausalView(Protocol):
    """The causality assignment: which storage elements are in derivative causality."""

    @property
    def derivative(self) -> Sequence[str]: ...


class StateView(Protocol):
    """One state of the equation system: the storage element it belongs to."""

    @property
    def element(self) -> str: ...


class SystemView(Protocol):
    """The equation system: its flat bond graph, its causality and its states in vector order."""

    @property
    def graph(self) -> bg.BondGraph: ...

    @property
    def causal(self) -> CausalView: ...

    @property
    def states(self) -> Sequence[StateView]: ...


class CodeView(Protocol):
    """The loaded generated code: its module holds `LEDGER` (state index, kind, term key)."""

    @property
    def module(self) -> ModuleType: ...


class CompiledView(Protocol):
    """A compiled model: the bond graph, the equation system and the loaded code."""

    @property
    def graph(self) -> bg.BondGraph: ...

    @property
    def system(self) -> SystemView: ...

    @property
    def code(self) -> CodeView: ...
