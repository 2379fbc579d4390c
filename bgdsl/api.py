"""The Python API: load a model, run a variant with overrides, read the results as DataFrames.

Contract: `load(path)` checks the model (front end) and returns a `Model`, raising `ModelError`
(its `.diagnostics` rendered in the message) when it has errors. `Model.run(variant=None,
set=None, use=None, out=None)` compiles and simulates one variant exactly as `bgdsl run` does
(the same files in `out/<model>/<variant>/`; `out` None: a new temporary directory) and returns a
`Result`. `set` maps a model parameter or `inst.param` to a value: text as on the command line
(`"650 rpm"`, `"IE4"`) or a number in SI units (model parameters only); `use` maps an instance
pattern or component type to a fidelity. `Result` reads the stored run only: `.timeseries` and
`.energy` are pandas DataFrames (`.attrs["units"]`: column → unit), `.units` the time series'
column units, `.summary` the summary.json document, `.ok` whether the run reached t_end, and
`.window(t1, t2)` the exact energies over a time window (bgdsl.energy.window). docs/api.md.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

#: energy.csv's columns and their units (docs/outputs.md)
ENERGY_UNITS = {"supplied_J": "J", "stored_J": "J", "dissipated_J": "J", "transferred_J": "J",
                "activity_J": "J", "mean_power_W": "W"}


class ModelError(Exception):
    """The model (or an override) has errors; `.diagnostics` holds them."""

    def __init__(self, diagnostics) -> None:
        from bgdsl.diagnostics import render_concise

        self.diagnostics = list(diagnostics)
        super().__init__("\n".join(render_concise(d) for d in self.diagnostics if d.is_error))


@dataclass
class Result:
    """One stored variant run (see the module contract)."""

    directory: Path
    _stored: Any = field(repr=False, default=None)  # bgdsl.energy.window.StoredRun

    def __post_init__(self) -> None:
        from bgdsl.energy.window import load_run

        self._stored = load_run(self.directory)

    @property
    def summary(self) -> dict:
        return self._stored.summary

    @property
    def ok(self) -> bool:
        return self.summary.get("status") == "ok"

    @property
    def units(self) -> dict[str, str]:
        """Column → unit of the time series (from columns.csv)."""
        cols = pd.read_csv(self.directory / "columns.csv", keep_default_na=False)
        return dict(zip(cols["column"], cols["unit"]))

    @property
    def timeseries(self) -> pd.DataFrame:
        df = self._stored.table.copy()
        df.attrs["units"] = self.units
        return df

    @property
    def energy(self) -> pd.DataFrame:
        df = self._stored.energy.copy()
        df.attrs["units"] = dict(ENERGY_UNITS)
        return df

    def window(self, t1: float, t2: float):
        """Energies over [t1, t2] s (bgdsl.energy.window.energy_window), from the stored ledger."""
        from bgdsl.energy.window import energy_window

        return energy_window(self._stored, t1, t2)


@dataclass
class Model:
    """A checked model file; `variants` are the names it declares."""

    path: Path
    name: str
    variants: tuple[str, ...]

    def run(self, variant: str | None = None, set: Mapping[str, float | str] | None = None,  # `set` as in `run --set`
            use: Mapping[str, str] | None = None, out: str | Path | None = None,
            timeout: float | None = None) -> Result:
        from bgdsl.compiler.overrides import check_sets
        from bgdsl.compiler.pipeline import compile_model
        from bgdsl.compiler.variants import check_cli_uses
        from bgdsl.diagnostics import CompileError
        from bgdsl.runner.outdir import new_run_id
        from bgdsl.runner.publish import run_and_report
        from bgdsl.runner.simulate import variant_directory

        uses = [(k, v) for k, v in (use or {}).items()]
        texts = [f"{k}={v}" for k, v in (set or {}).items() if isinstance(v, str)]
        numbers = {k: float(v) for k, v in (set or {}).items() if not isinstance(v, str)}
        try:
            cm = compile_model(self.path, variant, uses, numbers or None, set_texts=texts)
        except CompileError as exc:
            raise ModelError(exc.diagnostics) from None
        problems = check_cli_uses(cm.program, cm.graph.instances, uses)
        from bgdsl.syntax import ast

        problems += check_sets(cm.program, cm.graph, [i for v in cm.program.cli_variants
                                                 for i in v.items if isinstance(i, ast.Set)])
        if problems:
            raise ModelError(problems)
        root = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="bgdsl-"))
        directory = variant_directory(cm, root)
        run_and_report(cm, directory, new_run_id(), uses=uses, timeout=timeout)
        return Result(directory)


def load(path: str | Path) -> Model:
    """Check the model at `path`; raises ModelError when it has errors."""
    from bgdsl.compiler.check import check_file

    program, diags = check_file(str(path))
    if program is None or any(d.is_error for d in diags):
        raise ModelError(diags)
    return Model(Path(path), program.name, tuple(program.variants))


def open_run(directory: str | Path) -> Result:
    """A run stored earlier by `bgdsl run` (OUT/<model>/<variant>)."""
    return Result(Path(directory))


__all__ = ["Model", "ModelError", "Result", "load", "open_run"]
