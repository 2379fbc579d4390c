"""Shared test infrastructure: compiled models shared within a session, and the grouping that keeps
module-scoped fixtures computed once when the suite runs on parallel workers (pytest-xdist).

The README's command runs the suite as `pytest -q -n auto --dist loadgroup`: tests are spread over
workers one by one, except that every test using a module-scoped fixture of its module is kept on
one worker with the others using it (an `xdist_group` mark added here), so that an expensive
fixture (a dask cluster, a batch of CLI runs, a simulation) is built once, not once per worker.
Without `-n` the marks do nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from bgdsl.compiler.pipeline import CompiledModel


@pytest.fixture(scope="session")
def compiled() -> Callable[..., CompiledModel]:
    """`compile_model(path, variant, uses)`, memoised for the session (per worker process): tests
    that only read a compiled model, or simulate it, share one. A test that changes what a
    compilation reads from the environment (BGDSL_NATIVE, CC, BGDSL_CACHE) compiles its own."""
    from bgdsl.compiler.pipeline import compile_model

    cache: dict[tuple[str, str | None, tuple[tuple[str, str], ...]], CompiledModel] = {}

    def get(path: str | Path, variant: str | None = None, uses: Sequence[tuple[str, str]] = ()) -> CompiledModel:
        key = (str(Path(path).resolve()), variant, tuple(uses))
        if key not in cache:
            cache[key] = compile_model(path, variant, uses)
        return cache[key]

    return get


def _module_fixture(item: pytest.Item) -> str | None:
    """The first module-scoped fixture of the test's own module that the test uses, as a group name."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    for name in item.fixturenames:
        defs = info.name2fixturedefs.get(name) or ()
        for fd in defs:
            if fd.scope == "module" and str(fd.baseid).endswith(".py"):
                return f"{fd.baseid}::{name}"
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        group = _module_fixture(item)
        if group is not None and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(group))
