"""The co-simulation unit protocol, and `OdeUnit`, a unit that integrates an ODE with scipy.

Contract of a unit (for whoever writes one: the Exudyn mechanism, the compiled 1-D model, a test stub)
------------------------------------------------------------------------------------------------
A unit is a subsystem that the master (`solvers.cosim.master`) advances from one communication point
T_n to the next, T_{n+1} = T_n + H, exchanging scalar signals only at those points. Subclass
`CosimUnit` and provide:

Attributes
    name : str
        Unique among the units of one co-simulation; must not contain ``"."`` (ports are addressed
        as ``"unit.port"``).
    inputs, outputs : tuple[str, ...]
        Port names, unique within the unit. Every input must be connected to exactly one output of
        some unit; outputs may feed any number of inputs, or none.
    feedthrough : frozenset[tuple[str, str]]
        The pairs (input, output) for which the output depends *directly* (at the same instant) on
        the input, y = g(t, x, u) with ∂g/∂u ≠ 0. The master uses it to order the initialisation and
        to detect algebraic loops between units. Declaring a pair that is not there is safe (it may
        only report a loop that is not one); omitting a real one is not.
    input_hold : str
        How `do_step` uses the input polynomials; informational, recorded in the results:
        ``"poly"`` evaluates u(τ) at every internal time (global order k + 1), ``"mid"`` holds the
        mid-step value u(h/2) (global order 2 at most whatever k is: the held value has the right
        impulse to O(h²) but misses the curvature), ``"start"`` holds c0 = u(0) (order 1 at most).
        Whatever the hold, outputs with feedthrough must be evaluated with the *end* value
        u(t + h) = poly(h) (see `get_outputs`): evaluated with the held mid value they lag by h/2
        and the coupling drops to order 1 (measured on the LIM oscillator, tests/test_cosim.py).

Methods
    initialize(t0, inputs) -> dict[str, float]
        Reset the unit to its initial state at t0 with the input *values* ``inputs`` (a mapping with
        every input name) and return every output at t0. It may be called several times before the
        first step (the master resolves the feedthrough dependencies between units by repeated
        calls, passing 0.0 for inputs whose source is not known yet); each call starts afresh, and an
        output must not depend on an input that is not declared in `feedthrough` for it.
    do_step(t, h, inputs) -> None
        Advance from t (the unit's current time, the last communication point) to t + h. ``inputs``
        maps every input name to an `InputPoly`, the input over the step as a polynomial in the local
        time τ = t' − t ∈ [0, h]: u(t + τ) = c0 + c1·τ + c2·τ². The polynomials are immutable and
        may be kept; the mapping must not be (nor modified). Any exception means the step failed:
        the master stops and reports it with the last communication point reached (it never
        propagates). Raise `UnitStepError` with ``t_reached`` to say how far the unit's own
        integration got.
    get_outputs() -> dict[str, float]
        Every output at the unit's current time (after `initialize` or the last `do_step`). Outputs
        with feedthrough are evaluated with the input at the end of the step, u(t + h) = poly(h)
        (the FMI co-simulation convention; the master never re-evaluates them), also by a unit
        that held its inputs constant during the step.
    can_rollback : bool (property)
        True if `get_state`/`set_state` work. The variable-step master then rejects steps whose error
        estimate is too large: it saves every unit's state before a step and restores it to retry.
        An iterating master (`solvers.cosim.iteration`) needs it of every unit: it restores them
        before each sweep of a macro step after the first.
    get_state() -> object, set_state(state) -> None
        Optional (only with ``can_rollback``). `get_state` returns an opaque snapshot of everything
        that determines later results (time, state, the outputs, and what the unit's integrator
        carries from step to step, such as its next internal step); `set_state` restores it, and
        the same snapshot may be restored more than once: a step repeated from it on the same
        inputs must give the same outputs. The Exudyn unit maps them to
        ``mbs.systemData.GetSystemState/SetSystemState``.
    energy() -> dict[str, float]
        Optional: energies the unit reports at its current time, in J, e.g. ``{"stored": E_s,
        "dissipated": E_d}``. The keys must stay the same for a run; an empty dict (the default)
        means "not reported". Called after initialisation and after every accepted step.

It must not
    - call the master or other units (all exchange goes through the master);
    - change its outputs between `do_step` calls except through `initialize`/`set_state`;
    - print or warn on its own behalf for a failed step (raise, the master reports it).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from solvers.cosim.constants import TIME_RTOL
from solvers.ode import SolverSettings, integrate, state_report

if TYPE_CHECKING:
    from scipy.integrate import OdeSolver

__all__ = ["CosimUnit", "InputPoly", "OdeUnit", "UnitStepError"]


class InputPoly(NamedTuple):
    """An input over one macro step, u(t + τ) = c0 + c1·τ + c2·τ² for τ ∈ [0, h].

    A unit that can only hold its inputs constant picks one value: `start` (c0, zero-order hold) or
    `mid` (u(h/2)); `mean` is the step average, which conserves the impulse ∫u dτ of a force input.
    """

    c0: float
    c1: float = 0.0
    c2: float = 0.0

    def __call__(self, tau: float) -> float:
        # Horner form: one multiplication fewer and better round-off than c0 + c1 τ + c2 τ².
        return self.c0 + tau * (self.c1 + tau * self.c2)

    def derivative(self, tau: float) -> float:
        """du/dτ at τ."""
        return self.c1 + 2.0 * self.c2 * tau

    def start(self) -> float:
        return self.c0

    def mid(self, h: float) -> float:
        return self(0.5 * h)

    def end(self, h: float) -> float:
        return self(h)

    def mean(self, h: float) -> float:
        """(1/h)·∫₀ʰ u dτ = c0 + c1·h/2 + c2·h²/3."""
        return self.c0 + h * (0.5 * self.c1 + h * self.c2 / 3.0)


class UnitStepError(RuntimeError):
    """A unit's step failed part-way; ``t_reached`` is how far its own integration got (or None)."""

    def __init__(self, message: str, t_reached: float | None = None) -> None:
        super().__init__(message)
        self.t_reached = t_reached


class CosimUnit(abc.ABC):
    """Base class of co-simulation units; the module docstring is the contract."""

    # ``outputs`` is the tuple of port names, like ``inputs``, and the values come from
    # `get_outputs()`: one class cannot have an attribute and a method of the same name.
    name: str
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    feedthrough: frozenset[tuple[str, str]] = frozenset()
    input_hold: str = "poly"

    @property
    def can_rollback(self) -> bool:
        return False

    @abc.abstractmethod
    def initialize(self, t0: float, inputs: Mapping[str, float]) -> dict[str, float]:
        """Reset to the initial state at t0 with these input values; return the outputs at t0."""

    @abc.abstractmethod
    def do_step(self, t: float, h: float, inputs: Mapping[str, InputPoly]) -> None:
        """Advance from t to t + h with the inputs u(t + τ) = inputs[name](τ)."""

    @abc.abstractmethod
    def get_outputs(self) -> dict[str, float]:
        """Every output at the current time."""

    def get_state(self) -> Any:
        raise NotImplementedError(f"unit {self.name!r} cannot save its state (can_rollback is False)")

    def set_state(self, state: Any) -> None:
        raise NotImplementedError(f"unit {self.name!r} cannot restore a state (can_rollback is False)")

    def energy(self) -> dict[str, float]:
        return {}


def _names(values: Iterable[str], what: str, unit: str) -> tuple[str, ...]:
    out = tuple(values)
    for v in out:
        if not isinstance(v, str) or not v:
            raise ValueError(f"unit {unit!r}: {what} names must be non-empty strings, got {v!r}")
    if len(set(out)) != len(out):
        raise ValueError(f"unit {unit!r}: duplicate {what} names in {out}")
    return out


def _direct_methods() -> dict[str, type[OdeSolver]]:
    from scipy.integrate import DOP853, RK23, RK45

    return {"RK45": RK45, "RK23": RK23, "DOP853": DOP853}


_DIRECT = _direct_methods()


class OdeUnit(CosimUnit):
    """A unit with dynamics dx/dt = f(t, x, u) and outputs y = g(t, x, u), integrated by solvers.ode.

    Inside a macro step [t, t + h] the ODE is integrated with scipy (through `solvers.ode.integrate`,
    restarted at every communication point because the input is only piecewise smooth there), and the
    input polynomial is evaluated at every internal time: u(t + τ) = c0 + c1·τ + c2·τ², so
    ``input_hold = "poly"`` and the unit keeps the full order of the master's extrapolation.

    Parameters
    ----------
    name : str
    rhs : ``rhs(t, x, u) -> array_like (n,)`` with x of shape (n,) and u of shape (len(inputs),),
        ordered like ``inputs``. It must not keep or modify x or u.
    x0 : initial state, shape (n,).
    inputs : input port names.
    outputs : output port names. Without ``output_map`` they must be state names (given by
        ``state_names``) and the outputs are those states (then there is no feedthrough).
    output_map : ``g(t, x, u) -> sequence (len(outputs),)``, optional.
    feedthrough : (input, output) pairs with ∂g/∂u ≠ 0. Default: none without ``output_map``, all
        pairs with one (conservative, like FMI's default dependencies); declare ``frozenset()`` if
        ``output_map`` does not use u.
    state_names : one name per state (failure messages and default outputs).
    method, rtol, atol, max_step : passed to `solvers.ode.SolverSettings`. The defaults (DOP853,
        1e-10/1e-12) make the integration error negligible against the coupling error, which is
        what co-simulation tests measure.
    energy : ``energy(t, x, u) -> Mapping[str, float]``, optional; reported by `energy()`.
    """

    def __init__(
        self,
        name: str,
        rhs: Callable[[float, np.ndarray, np.ndarray], Any],
        x0: Sequence[float] | np.ndarray,
        *,
        inputs: Sequence[str] = (),
        outputs: Sequence[str] | None = None,
        output_map: Callable[[float, np.ndarray, np.ndarray], Sequence[float] | np.ndarray] | None = None,
        feedthrough: Iterable[tuple[str, str]] | None = None,
        state_names: Sequence[str] | None = None,
        method: str = "DOP853",
        rtol: float = 1e-10,
        atol: float | Sequence[float] = 1e-12,
        max_step: float = math.inf,
        energy: Callable[[float, np.ndarray, np.ndarray], Mapping[str, float]] | None = None,
    ) -> None:
        if not isinstance(name, str) or not name or "." in name:
            raise ValueError(f"unit name must be a non-empty string without '.', got {name!r}")
        self.name = name
        self._x0 = np.array(x0, dtype=float)
        if self._x0.ndim != 1 or not np.all(np.isfinite(self._x0)):
            raise ValueError(f"unit {name!r}: x0 must be a finite 1-D array, got {x0!r}")
        n = self._x0.size
        self.state_names = tuple(state_names) if state_names is not None else tuple(f"x{i}" for i in range(n))
        if len(self.state_names) != n:
            raise ValueError(f"unit {name!r}: {len(self.state_names)} state names for {n} states")
        self.inputs = _names(inputs, "input", name)
        if outputs is None:
            if output_map is not None:
                raise ValueError(f"unit {name!r}: output_map given without output names")
            outputs = self.state_names
        self.outputs = _names(outputs, "output", name)
        self._output_idx: np.ndarray | None = None
        if output_map is None:
            missing = [o for o in self.outputs if o not in self.state_names]
            if missing:
                raise ValueError(
                    f"unit {name!r}: outputs {missing} are not states {self.state_names}; give output_map"
                )
            self._output_idx = np.array([self.state_names.index(o) for o in self.outputs], dtype=int)
        if feedthrough is None:
            feedthrough = (
                () if output_map is None else [(i, o) for i in self.inputs for o in self.outputs]
            )
        ft = frozenset((str(i), str(o)) for i, o in feedthrough)
        for i, o in ft:
            if i not in self.inputs or o not in self.outputs:
                raise ValueError(f"unit {name!r}: feedthrough pair ({i!r}, {o!r}) names an unknown port")
        if output_map is None and ft:
            raise ValueError(f"unit {name!r}: outputs are states, they cannot have feedthrough")
        self.feedthrough = ft
        self._rhs = rhs
        self._g = output_map
        self._energy = energy
        # Validated once here; the per-step settings only differ in t_end (see _settings).
        self._settings_proto = SolverSettings(method=method, rtol=rtol, atol=atol, max_step=max_step)
        self._settings_cache: dict[tuple[float, float | None], SolverSettings] = {}
        self._h_internal: float | None = None  # largest internal step of the last macro step
        self._t = 0.0
        self._x = self._x0.copy()
        self._u = np.zeros(len(self.inputs))

    # -- protocol ----------------------------------------------------------------------------------

    @property
    def can_rollback(self) -> bool:
        return True

    @property
    def t(self) -> float:
        return self._t

    @property
    def x(self) -> np.ndarray:
        return self._x.copy()

    def initialize(self, t0: float, inputs: Mapping[str, float]) -> dict[str, float]:
        self._t = float(t0)
        self._x = self._x0.copy()
        self._h_internal = None
        self._u = np.array([float(inputs[i]) for i in self.inputs], dtype=float)
        return self.get_outputs()

    def _settings(self, h: float) -> SolverSettings:
        # The ODE is integrated in the local time τ ∈ [0, h], so the settings depend on h and the
        # first step only: with a fixed macro step they are built (and validated) once, not every step.
        # The first internal step is twice the previous macro step's largest accepted one (so that it
        # can grow back after scipy's cautious initial guess), rounded down to h/2^j so that the cache
        # still hits. It skips scipy's initial-step selection, and when the macro step is shorter than
        # what the tolerance allows, the common case in co-simulation, every macro step is one
        # internal step (DOP853: 12 rhs calls instead of 25). A first step that is too large is only
        # rejected and shrunk by the solver, so this costs no accuracy.
        first: float | None = None
        if self._h_internal is not None and self._h_internal > 0:
            target = 2.0 * self._h_internal
            first = h if target >= h else h / 2 ** math.ceil(math.log2(h / target))
        key = (h, first)
        s = self._settings_cache.get(key)
        if s is None:
            if len(self._settings_cache) > 64:  # variable steps: every h is new, keep the cache small
                self._settings_cache.clear()
            p = self._settings_proto
            s = SolverSettings(
                method=p.method, rtol=p.rtol, atol=p.atol, max_step=p.max_step, first_step=first,
                t_start=0.0, t_end=h,
            )
            self._settings_cache[key] = s
        return s

    def do_step(self, t: float, h: float, inputs: Mapping[str, InputPoly]) -> None:
        if abs(t - self._t) > TIME_RTOL * max(1.0, abs(t), h):
            raise ValueError(f"unit {self.name!r} is at t = {self._t!r}, asked to step from t = {t!r}")
        polys = [inputs[i] for i in self.inputs]
        c0 = np.array([p.c0 for p in polys], dtype=float)
        c1 = np.array([p.c1 for p in polys], dtype=float)
        c2 = np.array([p.c2 for p in polys], dtype=float)
        rhs = self._rhs

        def f(tau: float, x: np.ndarray) -> Any:
            return rhs(t + tau, x, c0 + tau * (c1 + tau * c2))

        if self._settings_proto.method.upper() in _DIRECT:
            self._direct_step(f, t, h)
            self._t = t + h
            self._u = c0 + h * (c1 + h * c2)
            return
        res = integrate(f, self._x, self._settings(h), state_names=self.state_names)
        if res.failure is not None:
            raise UnitStepError(
                f"unit {self.name!r}: {state_report(res.failure, self.state_names)} (local time from the step "
                f"start at t = {t:.9g} s): {res.failure.message}",
                t_reached=t + res.failure.t_reached,
            )
        self._x = res.y[:, -1].copy()
        if res.t.size > 1:
            self._h_internal = float(np.max(np.diff(res.t)))
        self._t = t + h
        self._u = c0 + h * (c1 + h * c2)

    def _direct_step(self, f: Callable[[float, np.ndarray], Any], t: float, h: float) -> None:
        """An explicit Runge–Kutta method stepped through scipy's solver object directly: the
        macro step is usually one internal step, and the adapter's per-call bookkeeping (output
        grid, dense output, checks) would cost several times the integration itself (measured:
        docs/performance.md). Failures still name the
        time reached; non-finite states are caught after each internal step."""
        p = self._settings_proto
        first = min(h, 2.0 * self._h_internal) if self._h_internal else h
        try:
            solver = _DIRECT[p.method.upper()](f, 0.0, self._x, h, rtol=p.rtol, atol=p.atol,
                                               max_step=p.max_step, first_step=first)
            largest = 0.0
            while solver.status == "running":
                t_prev = solver.t
                message = solver.step()
                largest = max(largest, solver.t - t_prev)
                if solver.status == "failed" or not np.all(np.isfinite(solver.y)):
                    raise UnitStepError(f"unit {self.name!r}: integration failed after t = {t + t_prev:.9g} s: "
                                        f"{message or 'non-finite state'}", t_reached=t + t_prev)
        except UnitStepError:
            raise
        except Exception as exc:  # the rhs raised: report where
            raise UnitStepError(f"unit {self.name!r}: rhs raised {type(exc).__name__}: {exc} in the step from "
                                f"t = {t:.9g} s", t_reached=t) from exc
        self._x = np.array(solver.y, dtype=float)
        self._h_internal = largest or h

    def get_outputs(self) -> dict[str, float]:
        if self._output_idx is not None:
            vals = self._x[self._output_idx]
        else:
            assert self._g is not None
            vals = np.asarray(self._g(self._t, self._x, self._u), dtype=float).reshape(-1)
            if vals.size != len(self.outputs):
                raise ValueError(
                    f"unit {self.name!r}: output_map returned {vals.size} values for {len(self.outputs)} outputs"
                )
        return {o: float(v) for o, v in zip(self.outputs, vals)}

    def get_state(self) -> tuple[float, np.ndarray, np.ndarray, float | None]:
        # The first internal step of the next macro step is part of the state: a step repeated from
        # a restored state must take the same internal steps, or an iteration of the macro step
        # would see the integrator's error change between its sweeps.
        return self._t, self._x.copy(), self._u.copy(), self._h_internal

    def set_state(self, state: tuple[float, np.ndarray, np.ndarray, float | None]) -> None:
        t, x, u, h_internal = state
        self._t, self._x, self._u = float(t), np.array(x, dtype=float), np.array(u, dtype=float)
        self._h_internal = h_internal

    def energy(self) -> dict[str, float]:
        if self._energy is None:
            return {}
        return {str(k): float(v) for k, v in self._energy(self._t, self._x, self._u).items()}
