"""The user-defined callables of a program — functions and tables — as expressions see them.

Contract: a `Callables` maps names to the program's `function` declarations and checked tables
(`LoadedTable`). The resolver collects them from the model and every file it imports (one namespace,
like component types) and makes them the active set for its pass with `using(...)`; elaboration
does the same with the program's. `bgdsl.compiler.expr.evaluate` resolves a call of a name that is
no built-in function through `active()`. Keeping it a context (not an argument of every lookup)
spares the dozen evaluation sites, which only ever see one program at a time, from passing it on.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from contextvars import ContextVar
from dataclasses import dataclass, field

from bgdsl.ir.tables import TableData
from bgdsl.syntax import ast
from bgdsl.units import Dim


@dataclass(frozen=True)
class LoadedTable:
    """A checked table and the dimensions of its axes and value (from the CSV header)."""

    data: TableData
    axis_dims: tuple[Dim, ...]
    value_dim: Dim
    decl: ast.TableDecl


@dataclass(frozen=True)
class Callables:
    functions: Mapping[str, ast.Function] = field(default_factory=dict)
    tables: Mapping[str, LoadedTable] = field(default_factory=dict)


_EMPTY = Callables()
_ACTIVE: ContextVar[Callables] = ContextVar("bgdsl_callables", default=_EMPTY)


def active() -> Callables:
    """The callables of the program being checked or elaborated (none outside such a pass)."""
    return _ACTIVE.get()


@contextlib.contextmanager
def using(callables: Callables) -> Iterator[None]:
    """Make `callables` the active set for the duration of the block."""
    token = _ACTIVE.set(callables)
    try:
        yield
    finally:
        _ACTIVE.reset(token)
