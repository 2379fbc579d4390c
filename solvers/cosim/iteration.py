"""Iteration of the coupling signals within a macro step (and at t0): settings, the three update
rules and the convergence test.

Contract
--------
The master states an algebraic loop between units as a fixed-point problem on the *unknown*
coupling signals x (the outputs a unit needs before their source has stepped in this macro step:
with Gauss-Seidel the signals sent backwards in the sequence, with Jacobi every coupling signal).
One sweep over the units with the guess x gives their fresh values F(x); the residual is
r = F(x) − x. An `Accelerator` turns the history of (x, F(x)) into the next guess; `converged`
tests r against the tolerance. Pure numerics on numpy vectors: no units, no master.

Update rules (``Iteration.method``)
    ``fixed_point``  x ← x + ω·r, constant relaxation ω (ω = 1: plain Gauss-Seidel/Jacobi
                     iteration). Converges when the loop gain ρ(∂F/∂x) is small enough:
                     |1 − ω(1 − λ)| < 1 for every eigenvalue λ of ∂F/∂x.
    ``aitken``       the same with Aitken's dynamic relaxation (Irons & Tuck 1969, in the vector
                     form of Küttler & Wall 2008, "Fixed-point fluid-structure interaction solvers
                     with dynamic relaxation", Comput. Mech. 43:61-72, eq. 44):
                     ω_k = −ω_{k−1} · r_{k−1}ᵀ(r_k − r_{k−1}) / |r_k − r_{k−1}|², ω_0 = ``relaxation``.
                     Exact in two updates for a scalar linear loop, whatever its gain.
    ``iqn_ils``      the interface quasi-Newton method with an inverse Jacobian from a least-
                     squares model (Degroote, Bathe & Vierendeels 2009, "Performance of a new
                     partitioned procedure versus a monolithic procedure in fluid-structure
                     interaction", Comput. Struct. 87:793-801): with V = [Δr_i], W = [ΔF_i] the
                     differences over the iterations of this step, solve min_c |V·c + r_k|, then
                     x_{k+1} = F(x_k) + W·c (the first update is x + ω_0·r). For a linear loop of n
                     signals it is exact after at most n + 1 sweeps.

Convergence: every unknown i within |r_i| ≤ tol·max(|F_i(x)|, s_i) + atol_i, s_i the largest
magnitude the signal has had so far in the run (so that a signal passing through zero is still
measured against its size, without a unit-dependent absolute tolerance).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, cast

import numpy as np

__all__ = [
    "ITERATION_METHODS",
    "Accelerator",
    "CouplingConvergenceError",
    "Initialization",
    "Iteration",
    "RollbackUnsupported",
    "accelerator",
    "converged",
]

#: The names of `Iteration.method`; ``none`` is the non-iterative coupling.
ITERATION_METHODS = ("none", "fixed_point", "aitken", "iqn_ils")

#: Defaults. tol: far below the coupling error of any macro step a user would choose (the
#: error of a converged iteration adds to the coupling error, so it must not dominate it), far above
#: round-off. max_iter: a quasi-Newton or Aitken iteration on a smooth loop needs 3-6 sweeps; 30
#: leaves room for a slowly converging constant relaxation without hiding a divergent one.
DEFAULT_TOL = 1e-10
DEFAULT_MAX_ITER = 30
#: Initialisation (t0): fixed-point passes over the units' initialize() until every output changes
#: by less than tol·(1 + |y|) (the non-iterative master), or the loop solve with these limits.
DEFAULT_INIT_MAX_ITER = 100
DEFAULT_INIT_TOL = 1e-12
#: Least-squares columns whose singular value is below this fraction of the largest are dropped
#: (numpy's rcond): near-dependent secant differences would amplify round-off.
IQN_RCOND = 1e-12


@dataclass(frozen=True)
class Iteration:
    """How the master iterates a macro step with an algebraic loop between units (module docstring).

    ``method = "none"`` (default) is the non-iterative coupling. ``relaxation`` is ω for
    ``fixed_point``, ω_0 for ``aitken`` and the first update of ``iqn_ils``; 0 < ω ≤ 1.
    ``atol`` is an absolute floor per source signal ("unit.port") or for all, ≥ 0.
    Any other method needs every unit to roll back (`CosimUnit.can_rollback`).
    """

    method: Literal["none", "fixed_point", "aitken", "iqn_ils"] = "none"
    tol: float = DEFAULT_TOL
    max_iter: int = DEFAULT_MAX_ITER
    relaxation: float = 1.0
    atol: float | Mapping[str, float] = 0.0

    def __post_init__(self) -> None:
        if self.method not in ITERATION_METHODS:
            raise ValueError(f"iteration method must be one of {ITERATION_METHODS}, got {self.method!r}")
        if not (isinstance(self.tol, (int, float)) and 0 < self.tol < 1):
            raise ValueError(f"iteration tol must be a number in (0, 1), got {self.tol!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValueError(f"max_iter must be an integer >= 1, got {self.max_iter!r}")
        if not (isinstance(self.relaxation, (int, float)) and 0 < self.relaxation <= 1):
            raise ValueError(f"relaxation must be a number in (0, 1], got {self.relaxation!r}")
        values = self.atol.values() if isinstance(self.atol, Mapping) else [self.atol]
        if not all(isinstance(a, (int, float)) and math.isfinite(a) and a >= 0 for a in values):
            raise ValueError(f"iteration atol must be finite and >= 0, got {self.atol!r}")

    @property
    def active(self) -> bool:
        return self.method != "none"

    def atol_of(self, key: str) -> float:
        return float(self.atol.get(key, 0.0)) if isinstance(self.atol, Mapping) else float(self.atol)


@dataclass(frozen=True)
class Initialization:
    """Limits of the consistent initialisation at t0: at most ``max_iter`` passes, converged when
    every output changes by less than ``tol``·(1 + |y|) (with an iterating master: the loop solve
    of `Iteration` with this tolerance and limit)."""

    max_iter: int = DEFAULT_INIT_MAX_ITER
    tol: float = DEFAULT_INIT_TOL

    def __post_init__(self) -> None:
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValueError(f"init max_iter must be an integer >= 1, got {self.max_iter!r}")
        if not (isinstance(self.tol, (int, float)) and 0 < self.tol < 1):
            raise ValueError(f"init tol must be a number in (0, 1), got {self.tol!r}")


class CouplingConvergenceError(RuntimeError):
    """The coupling iteration (or the initialisation) did not converge.

    ``unit``/``signal``: the source unit and "unit.port" of the signal with the largest scaled
    residual; ``t``: start of the macro step (t0 for the initialisation); ``residual`` its last
    |r_i|, ``bound`` what it should have been below; ``iterations``: sweeps done.
    """

    def __init__(self, message: str, *, unit: str, signal: str, t: float, iterations: int,
                 residual: float, bound: float, phase: str) -> None:
        super().__init__(message)
        self.unit, self.signal, self.t = unit, signal, t
        self.iterations, self.residual, self.bound, self.phase = iterations, residual, bound, phase


class RollbackUnsupported(ValueError):
    """Iteration needs every unit to restore its state; ``units`` are those that cannot."""

    def __init__(self, message: str, units: Sequence[str]) -> None:
        super().__init__(message)
        self.units = tuple(units)


def converged(r: np.ndarray, fx: np.ndarray, scale: np.ndarray, tol: float,
              atol: np.ndarray) -> tuple[bool, int, float]:
    """(all within the bound, index of the worst signal, its bound) — see the module docstring."""
    bound = tol * np.maximum(np.abs(fx), scale) + atol
    ratio = np.abs(r) / np.where(bound > 0, bound, np.inf)
    ratio = np.where((bound == 0) & (r != 0), np.inf, ratio)
    worst = int(np.argmax(ratio)) if ratio.size else 0
    return bool(np.all(ratio <= 1.0)), worst, float(bound[worst]) if bound.size else 0.0


class Accelerator:
    """One macro step's (or the initialisation's) sequence of guesses; `reset` before each."""

    def __init__(self, method: str, relaxation: float) -> None:
        if method not in ITERATION_METHODS[1:]:
            raise ValueError(f"no accelerator for method {method!r}")
        self.method = method
        self.relaxation = float(relaxation)
        self.reset()

    def reset(self) -> None:
        self._omega = self.relaxation
        self._r_prev: np.ndarray | None = None
        self._f_prev: np.ndarray | None = None
        self._dr: list[np.ndarray] = []
        self._df: list[np.ndarray] = []

    def update(self, x: np.ndarray, fx: np.ndarray) -> np.ndarray:
        """The next guess from the current guess x and its sweep F(x)."""
        r = fx - x
        if self.method == "iqn_ils":
            new = self._iqn(r, fx)
        else:
            if self.method == "aitken" and self._r_prev is not None:
                dr = r - self._r_prev
                denom = float(dr @ dr)
                if denom > 0:  # dr = 0: the residual did not move, keep ω
                    self._omega = -self._omega * float(self._r_prev @ dr) / denom
            new = x + self._omega * r
        self._r_prev, self._f_prev = r, fx
        return new

    def _iqn(self, r: np.ndarray, fx: np.ndarray) -> np.ndarray:
        if self._r_prev is not None:
            self._dr.append(r - self._r_prev)
            assert self._f_prev is not None
            self._df.append(fx - self._f_prev)
        if not self._dr:
            return cast(np.ndarray, fx - r + self.relaxation * r)
        v = np.column_stack(self._dr)
        w = np.column_stack(self._df)
        c, *_ = np.linalg.lstsq(v, -r, rcond=IQN_RCOND)
        return cast(np.ndarray, fx + w @ c)


def accelerator(settings: Iteration) -> Accelerator | None:
    """The update rule of ``settings``, or None for the non-iterative coupling."""
    return Accelerator(settings.method, settings.relaxation) if settings.active else None
