"""Co-simulation: the unit protocol (`unit`), input polynomials (`extrapolation`) and the master
(`master`: Jacobi / Gauss-Seidel, extrapolation order 0-2, fixed or error-controlled macro steps,
energy residual of co-simulated power bonds). Stand-alone: imports nothing from ``bgdsl``."""

from __future__ import annotations

from solvers.cosim.extrapolation import extrapolate, fit_poly, interpolate
from solvers.cosim.master import (
    AlgebraicLoopError,
    BondEnergy,
    Connection,
    CosimFailure,
    CosimResult,
    CosimStats,
    FixedStep,
    Master,
    PowerBond,
    RejectedStep,
    VariableStep,
)
from solvers.cosim.unit import CosimUnit, InputPoly, OdeUnit, UnitStepError

__all__ = [
    "AlgebraicLoopError",
    "BondEnergy",
    "Connection",
    "CosimFailure",
    "CosimResult",
    "CosimStats",
    "CosimUnit",
    "FixedStep",
    "InputPoly",
    "Master",
    "OdeUnit",
    "PowerBond",
    "RejectedStep",
    "UnitStepError",
    "VariableStep",
    "extrapolate",
    "fit_poly",
    "interpolate",
]
