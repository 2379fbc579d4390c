"""Co-simulation: the unit protocol (`unit`), input polynomials (`extrapolation`) and the master
(`master`: Jacobi / Gauss-Seidel, extrapolation order 0-2, fixed or error-controlled macro steps,
energy residual of co-simulated power bonds), the iteration of a macro step (`iteration`).
Stand-alone: imports nothing from ``bgdsl``."""

from __future__ import annotations

from solvers.cosim.extrapolation import extrapolate, fit_poly, interpolate
from solvers.cosim.iteration import (
    ITERATION_METHODS,
    CouplingConvergenceError,
    Initialization,
    Iteration,
    RollbackUnsupported,
)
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
    "ITERATION_METHODS",
    "AlgebraicLoopError",
    "BondEnergy",
    "Connection",
    "CosimFailure",
    "CosimResult",
    "CosimStats",
    "CosimUnit",
    "CouplingConvergenceError",
    "FixedStep",
    "Initialization",
    "InputPoly",
    "Iteration",
    "Master",
    "OdeUnit",
    "PowerBond",
    "RejectedStep",
    "RollbackUnsupported",
    "UnitStepError",
    "VariableStep",
    "extrapolate",
    "fit_poly",
    "interpolate",
]
