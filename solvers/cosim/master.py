"""Non-iterative co-simulation master: Jacobi and Gauss-Seidel coupling of `CosimUnit`s, input
extrapolation of degree k ∈ {0, 1, 2} with a consistent start, fixed or error-controlled macro steps,
and the ECCO energy residual of every co-simulated power bond.

Contract
--------
``Master(units, connections, ...)`` checks the coupling graph when built (usage errors raise
``ValueError``: unknown or unconnected ports, an input driven twice, an algebraic loop between units
unless allowed); ``Master.run(t0, t_end, step)`` re-initialises every unit, runs to ``t_end`` and
always returns a `CosimResult`. A unit that raises (in ``initialize``, ``do_step``, ``get_outputs``,
...) or returns non-finite outputs ends the run: the result holds everything up to the last accepted
communication point and ``failure`` says which unit, where, and why. The master never prints.

Notation: communication points T_0 < T_1 < ..., H_n = T_{n+1} − T_n, τ = t − T_n ∈ [0, H_n]; unit i
has inputs u_i and outputs y_i; the connections are u = L·y; k is the extrapolation degree.

Schemes (as in PyFMI's ``Master``, FMPy's SSP loop, MasterSim and libcosim)
    Jacobi:        every unit steps over [T_n, T_{n+1}] with inputs extrapolated from the history
                   of received outputs, ũ(τ) = Σ_j c_j τ^j; then the outputs are exchanged.
    Gauss-Seidel:  units step in the order ``sequence``. An input whose source unit has already
                   stepped in this macro step is *interpolated* through the fresh value y(T_{n+1})
                   and the last k history points; inputs from units later in the order (for the
                   first unit: all inputs) are extrapolated. "The 1-D model as master" is the
                   sequence that puts the 1-D unit first. The recommended default is the side
                   without direct feedthrough first.

Extrapolation and the consistent start
    Degree-k extrapolation through the last k + 1 points (`solvers.cosim.extrapolation`, Lagrange
    form on the actual times, so variable steps are exact too). While the history is short the
    degree is lowered (0 on the first step, 1 on the second, ...). A zero-order-hold step of size h
    puts a local error O(h²) into the states, which caps the global order at 2, so for k = 2 the
    naive start loses an order. ``startup="ramp"`` (default) therefore splits the first macro step H
    into the sub-steps

        H/2^m, H/2^m, H/2^(m−1), ..., H/4, H/2        (sum = H),   m = ceil(k/2 · log2(L/H)),

    L = t_end − t0, so that the first (ZOH) sub-step's local error h₁² = H²·(H/L)^k ≤ H^(k+2)/L^k
    stays within the order of a regular step (taking the run length as the time scale is
    conservative whenever the dynamics are faster than the run). The ramp costs ≈ m + 1 extra
    communication steps (11 for k = 2, H = 1 ms, L = 1 s); for k = 0 it is empty. ``startup="naive"``
    skips it (then expect order 2 at most for k = 2).

Error estimate (E2: predicted against received input, as OMSimulator's ``wc_mav``) and macro-step control
    After a step, for every *extrapolated* input: e_i = |ũ_i(H) − y_i(T_{n+1})|, the prediction at the
    end of the step against the value actually received (interpolated GS inputs end exactly on it).
    It scales as O(H^(k+1)). Scaled norm:  err = sqrt( (1/N) Σ_i ( e_i / (atol_i + rtol·|y_i|) )² ).
    ``atol`` may be given per source signal ("unit.port"), which signals of different size need.
    Controller, p = k_eff + 1 (k_eff the degree actually used):

        elementary:  H_new = H · clamp(s · err_n^(−1/p),                 f_min, f_max)
        PI:          H_new = H · clamp(s · err_n^(−α/p) · err_{n−1}^(β/p), f_min, f_max)

    (α = 0.7, β = 0.4, s = 0.9 by default, `solvers.cosim.constants`), then H_new is clamped to
    [h_min, h_max] and the last step is shortened to land on t_end. err = 0 gives the growth f_max.
    Rejection: when every unit ``can_rollback`` (or ``reject=True``), a step with err > 1 is undone
    (all units ``set_state`` to T_n) and retried with H · clamp(s·err^(−1/p), f_min, 1); the step
    after a rejection may not grow, and a step at h_min is accepted anyway (counted as forced).
    Without rollback the master is non-rejecting (like ECCO/libcosim): every step is accepted and
    the estimate only chooses the next H. No rejection happens inside the start-up ramp.
    With a fixed step the same estimate is computed and reported, but controls nothing.

Energy residual of power bonds (E3, ECCO)
    A `PowerBond(effort=(A, e), flow=(B, f))` pairs the effort output e of unit A (which receives
    B's flow f through some input) with the flow output f of unit B (which receives e). Each side's
    view of the power, P_A = e_sent·f_received (A's output times A's input) and
    P_B = e_received·f_sent, is integrated with the trapezoidal rule over each macro step, using
    the outputs at T_n and T_{n+1} and the input polynomial the unit was given, at τ = 0 and τ = H:

        E_A += H/2 · (e_A(T_n)·f̃_A(0) + e_A(T_{n+1})·f̃_A(H)),   E_B likewise,   δE = E_A − E_B.

    Both converge to ∫e·f dt (the sign follows the signals' own convention); δE is the energy the
    coupling created or destroyed, O(H^(k+1)) over a fixed interval, and is what the energy ledger
    shows as the co-simulation residual.

Results
    `CosimResult`: the accepted communication points ``t``, the steps ``h``, every output of every
    unit at ``t`` (``signals["unit.port"]``), the predicted end-of-step value of every connection,
    the error estimate and raw defect per step, the degree used, the rejected steps, the bond
    energies, the units' own energies, and counters (`CosimStats`: macro steps, ramp steps,
    rejections, do_step calls and wall time per unit, master overhead).

It must not
    - import from ``bgdsl`` (``solvers`` is a stand-alone numerical back end);
    - iterate a macro step (waveform relaxation is not implemented; algebraic loops are detected and
      refused unless ``allow_algebraic_loops=True``, then run non-iteratively: stable only if the
      loop gain ρ(D·L) < 1: Kübler & Schiehlen 2000, "Two methods of simulator coupling");
    - let an exception from a unit escape ``run`` (KeyboardInterrupt included: partial result).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from solvers.cosim import constants as C
from solvers.cosim.extrapolation import extrapolate, interpolate
from solvers.cosim.unit import CosimUnit, InputPoly, UnitStepError

__all__ = [
    "AlgebraicLoopError",
    "BondEnergy",
    "Connection",
    "CosimFailure",
    "CosimResult",
    "CosimStats",
    "FixedStep",
    "Master",
    "PowerBond",
    "RejectedStep",
    "VariableStep",
]

Port = tuple[str, str]  # (unit name, port name)


def _parse_port(spec: Any, what: str) -> Port:
    if isinstance(spec, str):
        unit, dot, port = spec.strip().partition(".")
        if not dot or not unit or not port:
            raise ValueError(f"{what} {spec!r} is not of the form 'unit.port'")
        return unit, port
    if isinstance(spec, tuple) and len(spec) == 2 and all(isinstance(p, str) for p in spec):
        return spec[0], spec[1]
    raise ValueError(f"{what} must be 'unit.port' or a (unit, port) tuple, got {spec!r}")


def _key(port: Port) -> str:
    return f"{port[0]}.{port[1]}"


@dataclass(frozen=True)
class Connection:
    """Output ``source`` = (unit, output) drives input ``target`` = (unit, input)."""

    source: Port
    target: Port

    @classmethod
    def parse(cls, spec: Connection | str | tuple[Any, Any]) -> Connection:
        """Accepts a Connection, ``"A.y -> B.u"``, ``("A.y", "B.u")`` or ``(("A", "y"), ("B", "u"))``."""
        if isinstance(spec, Connection):
            return spec
        if isinstance(spec, str):
            src, arrow, dst = spec.partition("->")
            if not arrow:
                raise ValueError(f"connection {spec!r} is not of the form 'unit.output -> unit.input'")
            return cls(_parse_port(src, "connection source"), _parse_port(dst, "connection target"))
        if isinstance(spec, tuple) and len(spec) == 2:
            return cls(_parse_port(spec[0], "connection source"), _parse_port(spec[1], "connection target"))
        raise ValueError(f"cannot read a connection from {spec!r}")

    @property
    def label(self) -> str:
        return f"{_key(self.source)}->{_key(self.target)}"


@dataclass(frozen=True)
class PowerBond:
    """A co-simulated power bond: ``effort`` = (unit A, effort output), ``flow`` = (unit B, flow output).

    A must receive B's flow through one of its inputs and B A's effort; see the module docstring.
    """

    effort: Port
    flow: Port
    name: str | None = None

    @property
    def label(self) -> str:
        return self.name or f"{_key(self.effort)}/{_key(self.flow)}"


@dataclass(frozen=True)
class FixedStep:
    """Fixed macro step ``h`` (the last one is shortened to land on t_end). ``rtol``/``atol`` only
    scale the reported error estimate."""

    h: float
    rtol: float = C.DEFAULT_RTOL
    atol: float | Mapping[str, float] = C.DEFAULT_ATOL

    def __post_init__(self) -> None:
        if not (isinstance(self.h, (int, float)) and math.isfinite(self.h) and self.h > 0):
            raise ValueError(f"macro step h must be a finite number > 0, got {self.h!r}")
        _check_tol(self.rtol, self.atol)


@dataclass(frozen=True)
class VariableStep:
    """Error-controlled macro step; see the module docstring for the estimate and the controller.

    ``h_initial`` defaults to H_INITIAL_REL·(t_end − t0) and ``h_min`` to H_MIN_REL·(t_end − t0);
    ``reject=None`` rejects exactly when every unit can roll back (True demands it, False never).
    """

    rtol: float = C.DEFAULT_RTOL
    atol: float | Mapping[str, float] = C.DEFAULT_ATOL
    h_initial: float | None = None
    h_min: float | None = None
    h_max: float = math.inf
    controller: Literal["pi", "elementary"] = "pi"
    safety: float = C.SAFETY
    f_min: float = C.FACTOR_MIN
    f_max: float = C.FACTOR_MAX
    alpha: float = C.PI_ALPHA
    beta: float = C.PI_BETA
    reject: bool | None = None

    def __post_init__(self) -> None:
        _check_tol(self.rtol, self.atol)
        for name in ("h_initial", "h_min"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not self.h_max > 0:
            raise ValueError(f"h_max must be > 0, got {self.h_max!r}")
        if self.controller not in ("pi", "elementary"):
            raise ValueError(f"controller must be 'pi' or 'elementary', got {self.controller!r}")
        if not (0 < self.f_min < 1 < self.f_max and 0 < self.safety <= 1):
            raise ValueError("need 0 < f_min < 1 < f_max and 0 < safety <= 1")


def _check_tol(rtol: float, atol: float | Mapping[str, float]) -> None:
    if not rtol >= 0:
        raise ValueError(f"rtol must be >= 0, got {rtol!r}")
    values = atol.values() if isinstance(atol, Mapping) else [atol]
    for a in values:
        if not (a >= 0 and math.isfinite(a)):
            raise ValueError(f"atol must be finite and >= 0, got {a!r}")
    if rtol == 0 and not isinstance(atol, Mapping) and atol == 0:
        raise ValueError("rtol and atol cannot both be 0")


class AlgebraicLoopError(ValueError):
    """The feedthrough of the units closes a loop over the connections (see `Master`)."""


@dataclass(frozen=True)
class RejectedStep:
    t: float  # start of the rejected step
    h: float
    error: float  # the scaled estimate that rejected it


@dataclass(frozen=True)
class CosimFailure:
    """Why and where a co-simulation stopped before t_end."""

    unit: str | None  # the unit that failed (None: the master itself, e.g. an interrupt)
    phase: str  # "initialize", "do_step", "get_outputs", "get_state", "set_state", "energy", "interrupted"
    t_reached: float  # last accepted communication point (all results hold up to here)
    t_failed: float | None  # how far the unit got inside the failed step, if it said so
    reason: str  # short class: "raised RuntimeError", "non-finite output", "missing output", ...
    message: str


@dataclass(frozen=True)
class BondEnergy:
    """Energies of one power bond at the communication points, as seen by each side (J)."""

    name: str
    e_a: np.ndarray  # ∫ e_sent·f_received dt on the effort side
    e_b: np.ndarray  # ∫ e_received·f_sent dt on the flow side

    @property
    def residual(self) -> np.ndarray:
        """δE = E_A − E_B, the energy created (> 0: A sent more than B got) by the coupling."""
        return self.e_a - self.e_b


@dataclass(frozen=True)
class CosimStats:
    macro_steps: int  # accepted communication steps, start-up ramp included
    startup_steps: int  # of which in the start-up ramp
    rejected_steps: int
    forced_accepts: int  # steps accepted at h_min with err > 1
    unit_steps: dict[str, int]  # do_step calls per unit (rejected attempts included)
    unit_wall_s: dict[str, float]  # wall time inside each unit's methods
    wall_s: float  # whole run
    master_wall_s: float  # wall_s minus the time in the units: the master's overhead

    @property
    def master_us_per_step(self) -> float:
        n = self.macro_steps + self.rejected_steps
        return 1e6 * self.master_wall_s / n if n else math.nan


@dataclass(frozen=True)
class CosimResult:
    scheme: str
    sequence: tuple[str, ...]
    extrapolation: int
    t: np.ndarray  # communication points, len N + 1
    h: np.ndarray  # accepted macro steps, len N
    signals: dict[str, np.ndarray]  # "unit.port" → output at t (len N + 1)
    predicted: dict[str, np.ndarray]  # connection label → ũ(T_{n+1}) the target used (len N)
    error: np.ndarray  # scaled (E2) estimate per step (len N); 0 if nothing was extrapolated
    defect: np.ndarray  # max_i |ũ_i(H) − y_i(T_{n+1})| per step (len N)
    degree: np.ndarray  # extrapolation degree used per step (lowest over inputs; −1: none)
    rejected: tuple[RejectedStep, ...]
    energy: dict[str, BondEnergy]
    unit_energy: dict[str, dict[str, np.ndarray]]  # unit → key → energy at t
    input_hold: dict[str, str]
    stats: CosimStats
    failure: CosimFailure | None = field(default=None)

    @property
    def ok(self) -> bool:
        return self.failure is None

    def final(self, key: str) -> float:
        """Value of output ``"unit.port"`` at the last communication point reached."""
        return float(self.signals[key][-1])


class _UnitFailure(Exception):
    def __init__(self, failure: CosimFailure) -> None:
        super().__init__(failure.message)
        self.failure = failure


@dataclass
class _Input:
    """One connection as seen by its target: where the value comes from and whether it is fresh."""

    index: int  # connection index
    port: str  # target input name
    source: str  # "unit.port" of the source output
    source_pos: int  # position of the source unit in the sequence


@dataclass(frozen=True)
class _Bond:
    label: str
    flow_to_a: int  # index of the connection that brings B's flow to A
    effort_to_b: int  # index of the connection that brings A's effort to B
    effort: str  # "unit.port" of the effort output (on A)
    flow: str  # "unit.port" of the flow output (on B)


def _strongly_connected(nodes: Sequence[str], edges: Mapping[str, Sequence[str]]) -> list[list[str]]:
    """The strongly connected components that contain a cycle (scipy's csgraph; sorted names)."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import connected_components

    names = list(dict.fromkeys([*nodes, *edges, *(w for ws in edges.values() for w in ws)]))
    pos = {n: i for i, n in enumerate(names)}
    rows = [pos[v] for v, ws in edges.items() for _ in ws]
    cols = [pos[w] for ws in edges.values() for w in ws]
    graph = csr_array(([1] * len(rows), (rows, cols)), shape=(len(names), len(names)))
    _, labels = connected_components(graph, directed=True, connection="strong")
    groups: dict[int, list[str]] = {}
    for name, label in zip(names, labels):
        groups.setdefault(int(label), []).append(name)
    return [sorted(g) for g in groups.values() if len(g) > 1 or g[0] in edges.get(g[0], ())]


class Master:
    """Couples `CosimUnit`s; see the module docstring.

    Parameters
    ----------
    units : the units; names must be unique.
    connections : `Connection`s, or ``"A.y -> B.u"`` strings, or (source, target) pairs.
    scheme : ``"gauss_seidel"`` (default) or ``"jacobi"``.
    sequence : unit names in Gauss-Seidel stepping order (default: the order of ``units``); with
        Jacobi it only fixes the order of the (sequential) calls.
    extrapolation : degree k ∈ {0, 1, 2} of the input polynomials.
    startup : ``"ramp"`` (consistent start, default) or ``"naive"`` (degree lowered on the first
        steps, no smaller steps).
    power_bonds : bonds whose energy residual is reported.
    allow_algebraic_loops : run even if the feedthrough closes a loop (non-iteratively).
    """

    def __init__(
        self,
        units: Sequence[CosimUnit],
        connections: Iterable[Connection | str | tuple[Any, Any]],
        *,
        scheme: Literal["gauss_seidel", "jacobi"] = "gauss_seidel",
        sequence: Sequence[str] | None = None,
        extrapolation: int = 1,
        startup: Literal["ramp", "naive"] = "ramp",
        power_bonds: Iterable[PowerBond] = (),
        allow_algebraic_loops: bool = False,
    ) -> None:
        if scheme not in ("gauss_seidel", "jacobi"):
            raise ValueError(f"scheme must be 'gauss_seidel' or 'jacobi', got {scheme!r}")
        if extrapolation not in C.EXTRAPOLATION_ORDERS:
            raise ValueError(f"extrapolation must be one of {C.EXTRAPOLATION_ORDERS}, got {extrapolation!r}")
        if startup not in ("ramp", "naive"):
            raise ValueError(f"startup must be 'ramp' or 'naive', got {startup!r}")
        by_name: dict[str, CosimUnit] = {}
        for u in units:
            name = getattr(u, "name", None)
            if not isinstance(name, str) or not name or "." in name:
                raise ValueError(f"unit name must be a non-empty string without '.', got {name!r}")
            if name in by_name:
                raise ValueError(f"two units are named {name!r}")
            for what in ("inputs", "outputs"):
                ports = tuple(getattr(u, what, ()))
                if len(set(ports)) != len(ports):
                    raise ValueError(f"unit {name!r} has duplicate {what}: {ports}")
            for i, o in getattr(u, "feedthrough", frozenset()):
                if i not in u.inputs or o not in u.outputs:
                    raise ValueError(f"unit {name!r}: feedthrough ({i!r}, {o!r}) names an unknown port")
            by_name[name] = u
        if not by_name:
            raise ValueError("no units to co-simulate")
        seq = tuple(sequence) if sequence is not None else tuple(by_name)
        if sorted(seq) != sorted(by_name):
            raise ValueError(f"sequence {seq} must name every unit exactly once: {tuple(by_name)}")
        self.scheme = scheme
        self.sequence = seq
        self.extrapolation = int(extrapolation)
        self.startup = startup
        self._units: list[CosimUnit] = [by_name[n] for n in seq]
        pos = {n: i for i, n in enumerate(seq)}

        conns = [Connection.parse(c) for c in connections]
        driven: dict[Port, Connection] = {}
        for c in conns:
            su, sp = c.source
            tu, tp = c.target
            if su not in by_name or sp not in by_name[su].outputs:
                raise ValueError(f"connection {c.label}: {_key(c.source)} is not an output of any unit")
            if tu not in by_name or tp not in by_name[tu].inputs:
                raise ValueError(f"connection {c.label}: {_key(c.target)} is not an input of any unit")
            if c.target in driven:
                raise ValueError(f"input {_key(c.target)} is driven twice: {driven[c.target].label} and {c.label}")
            driven[c.target] = c
        for u in self._units:
            missing = [i for i in u.inputs if (u.name, i) not in driven]
            if missing:
                raise ValueError(f"inputs of unit {u.name!r} are not connected: {missing}")
        self.connections = tuple(conns)
        # Per unit (in sequence order), its inputs with their sources.
        self._incoming: list[list[_Input]] = [[] for _ in self._units]
        for idx, c in enumerate(conns):
            self._incoming[pos[c.target[0]]].append(_Input(idx, c.target[1], _key(c.source), pos[c.source[0]]))

        # Algebraic loops: port graph with edges input → output (feedthrough) and output → input
        # (connections); a strongly connected component with a cycle is a loop.
        edges: dict[str, list[str]] = {}
        nodes: list[str] = []
        for u in self._units:
            nodes += [f"{u.name}.{p}" for p in (*u.inputs, *u.outputs)]
            for i, o in getattr(u, "feedthrough", frozenset()):
                edges.setdefault(f"{u.name}.{i}", []).append(f"{u.name}.{o}")
        for c in conns:
            edges.setdefault(_key(c.source), []).append(_key(c.target))
        self.algebraic_loops: tuple[tuple[str, ...], ...] = tuple(
            tuple(loop) for loop in _strongly_connected(nodes, edges)
        )
        if self.algebraic_loops and not allow_algebraic_loops:
            loops = "; ".join(", ".join(loop) for loop in self.algebraic_loops)
            raise AlgebraicLoopError(
                f"algebraic loop between units through {loops}: direct feedthrough on both sides of a "
                "coupling. Change the causality so that one side has no feedthrough (e.g. pressure-"
                "displacement instead of force-displacement coupling), or pass allow_algebraic_loops=True "
                "to run it non-iteratively (stable only if the loop gain rho(D*L) < 1)"
            )

        # Power bonds: find the connection that carries each side's signal to the other side.
        self.power_bonds = tuple(power_bonds)
        self._bonds: list[_Bond] = []
        for b in self.power_bonds:
            (ua, ea), (ub, fb) = b.effort, b.flow
            if ua not in pos or ea not in by_name[ua].outputs:
                raise ValueError(f"power bond {b.label}: effort {_key(b.effort)} is not an output")
            if ub not in pos or fb not in by_name[ub].outputs:
                raise ValueError(f"power bond {b.label}: flow {_key(b.flow)} is not an output")
            to_b = [i for i, c in enumerate(conns) if c.source == b.effort and c.target[0] == ub]
            to_a = [i for i, c in enumerate(conns) if c.source == b.flow and c.target[0] == ua]
            if len(to_b) != 1 or len(to_a) != 1:
                raise ValueError(
                    f"power bond {b.label}: needs exactly one connection {_key(b.effort)} -> {ub}.* "
                    f"and one {_key(b.flow)} -> {ua}.* (found {len(to_b)} and {len(to_a)})"
                )
            self._bonds.append(_Bond(b.label, to_a[0], to_b[0], _key(b.effort), _key(b.flow)))
        labels = [b.label for b in self._bonds]
        if len(set(labels)) != len(labels):
            raise ValueError(f"power bond names are not unique: {labels}")

    # ------------------------------------------------------------------------------------------

    @property
    def units(self) -> tuple[CosimUnit, ...]:
        return tuple(self._units)

    @property
    def can_rollback(self) -> bool:
        return all(bool(getattr(u, "can_rollback", False)) for u in self._units)

    def startup_steps(self, h: float, span: float) -> list[float]:
        """Sub-steps of the first macro step h for the consistent start (see the module docstring)."""
        k = self.extrapolation
        if self.startup == "naive" or k == 0 or not h < span * (1 + C.TIME_RTOL) or h <= 0:
            return [h]
        m = math.ceil(0.5 * k * math.log2(span / h)) if span > h else 1
        m = min(max(m, 1), C.RAMP_MAX_HALVINGS)
        return [h / 2**m] + [h / 2**j for j in range(m, 0, -1)]

    def _call(self, ui: int, phase: str, t: float, fn: Any, *args: Any) -> Any:
        """Call a unit method, timing it and turning any exception into a reported failure."""
        unit = self._units[ui]
        t_start = time.perf_counter()
        try:
            return fn(*args)
        except Exception as exc:
            t_failed = exc.t_reached if isinstance(exc, UnitStepError) else None
            raise _UnitFailure(
                CosimFailure(
                    unit.name,
                    phase,
                    t,
                    t_failed,
                    f"raised {type(exc).__name__}",
                    f"unit {unit.name!r} raised in {phase} after t = {t:.9g} s: {type(exc).__name__}: {exc}",
                )
            ) from exc
        finally:
            self._wall[ui] += time.perf_counter() - t_start

    def _checked_outputs(self, ui: int, out: Any, phase: str, t: float) -> dict[str, float]:
        unit = self._units[ui]
        if isinstance(out, dict):  # the common case, checked in one pass: every output a finite float
            try:
                vals = [float(out[o]) for o in unit.outputs]
            except (KeyError, TypeError, ValueError):
                vals = None
            if vals is not None and math.isfinite(sum(vals)):  # a NaN or an infinity makes the sum non-finite
                return dict(zip(unit.outputs, vals))
        # otherwise find what is wrong, output by output (finite values that sum to inf land here
        # too, and pass)

        def fail(reason: str, message: str) -> _UnitFailure:
            return _UnitFailure(CosimFailure(unit.name, phase, t, None, reason, message))

        if not isinstance(out, Mapping):
            raise fail("bad outputs", f"unit {unit.name!r}: {phase} returned {type(out).__name__}, not a mapping")
        values: dict[str, float] = {}
        for o in unit.outputs:
            if o not in out:
                raise fail("missing output", f"unit {unit.name!r}: {phase} returned no value for output {o!r}")
            try:
                v = float(out[o])
            except (TypeError, ValueError) as exc:
                raise fail("bad outputs", f"unit {unit.name!r}: output {o!r} is not a number: {exc}") from exc
            if not math.isfinite(v):
                raise fail(
                    "non-finite output", f"unit {unit.name!r}: output {o!r} = {v} after {phase} from t = {t:.9g} s"
                )
            values[o] = v
        return values

    def _energies(self, unit_energy: Mapping[str, Mapping[str, Any]], t: float) -> dict[str, dict[str, float]]:
        """Energies of the units that report them, with the keys they reported at t0 (NaN if gone)."""
        out: dict[str, dict[str, float]] = {}
        for ui, u in enumerate(self._units):
            if u.name in unit_energy:
                e = self._call(ui, "energy", t, u.energy)
                e = e if isinstance(e, Mapping) else {}
                out[u.name] = {key: float(e.get(key, math.nan)) for key in unit_energy[u.name]}
        return out

    def _init_unit(self, ui: int, t0: float, inputs: dict[str, float]) -> dict[str, float]:
        out = self._call(ui, "initialize", t0, self._units[ui].initialize, t0, inputs)
        return self._checked_outputs(ui, out, "initialize", t0)

    def _initialize(self, t0: float) -> dict[str, float]:
        """Consistent outputs at t0: repeated initialize() passes (see the unit contract)."""
        units = self._units
        values: dict[str, float] = {}
        settled: set[str] = set()
        n_out = sum(len(u.outputs) for u in units)
        ft_inputs = [
            {o: [inp.source for inp in self._incoming[ui] if (inp.port, o) in getattr(u, "feedthrough", ())]
             for o in u.outputs}
            for ui, u in enumerate(units)
        ]
        last_inputs: list[dict[str, float]] = [{} for _ in units]
        looped = bool(self.algebraic_loops)
        max_passes = C.INIT_MAX_PASSES if looped else n_out + 2
        for p in range(max_passes):
            changed = False
            for ui, u in enumerate(units):
                inp = {i.port: values.get(i.source, 0.0) for i in self._incoming[ui]}
                out = self._init_unit(ui, t0, inp)
                last_inputs[ui] = inp
                for o, v in out.items():
                    key = f"{u.name}.{o}"
                    old = values.get(key)
                    if old is None or abs(v - old) > C.INIT_LOOP_RTOL * (1.0 + abs(v)):
                        changed = True
                    values[key] = v
                    if all(s in settled for s in ft_inputs[ui][o]):
                        settled.add(key)
            if (not looped and len(settled) == n_out) or (looped and p > 0 and not changed):
                break
        else:
            raise _UnitFailure(
                CosimFailure(None, "initialize", t0, None, "initialisation did not converge",
                             f"the outputs at t0 did not converge in {max_passes} passes over the algebraic loop(s)")
            )
        # A unit called before all its inputs were known is called once more with the final values
        # (its outputs cannot change: they depend only on inputs that had settled).
        for ui, u in enumerate(units):
            inp = {i.port: values[i.source] for i in self._incoming[ui]}
            if inp != last_inputs[ui]:
                out = self._init_unit(ui, t0, inp)
                values.update({f"{u.name}.{o}": v for o, v in out.items()})
        return values

    def run(self, t0: float, t_end: float, step: FixedStep | VariableStep | float) -> CosimResult:
        """Co-simulate from t0 to t_end; see the module docstring. Always returns a result."""
        if isinstance(step, (int, float)):
            step = FixedStep(float(step))
        if not (math.isfinite(t0) and math.isfinite(t_end) and t_end > t0):
            raise ValueError(f"need finite t0 < t_end, got {t0!r}, {t_end!r}")
        span = t_end - t0
        variable = isinstance(step, VariableStep)
        if variable:
            assert isinstance(step, VariableStep)
            reject = self.can_rollback if step.reject is None else step.reject
            if reject and not self.can_rollback:
                cannot = [u.name for u in self._units if not getattr(u, "can_rollback", False)]
                raise ValueError(f"reject=True needs rollback, which units {cannot} do not support")
            h_min = step.h_min if step.h_min is not None else C.H_MIN_REL * span
            h_max = min(step.h_max, span)
            h_first = step.h_initial if step.h_initial is not None else C.H_INITIAL_REL * span
            h_first = min(max(h_first, h_min), h_max)
        else:
            reject = False
            h_min, h_max = 0.0, span
            h_first = min(step.h, span)
        rtol = step.rtol
        atol = step.atol
        k = self.extrapolation
        gs = self.scheme == "gauss_seidel"
        units = self._units
        n_units = len(units)
        self._wall = [0.0] * n_units
        unit_steps = [0] * n_units
        wall_start = time.perf_counter()

        out_names = [[f"{u.name}.{o}" for o in u.outputs] for u in units]
        out_keys = [key for names in out_names for key in names]
        signals: dict[str, list[float]] = {key: [] for key in out_keys}
        predicted: dict[int, list[float]] = {i: [] for i in range(len(self.connections))}
        t_list: list[float] = []
        h_list: list[float] = []
        err_list: list[float] = []
        defect_list: list[float] = []
        degree_list: list[int] = []
        rejected: list[RejectedStep] = []
        forced = 0
        bond_a = [[0.0] for _ in self._bonds]
        bond_b = [[0.0] for _ in self._bonds]
        unit_energy: dict[str, dict[str, list[float]]] = {}
        failure: CosimFailure | None = None
        atol_of = (lambda key: float(atol.get(key, C.DEFAULT_ATOL))) if isinstance(atol, Mapping) else (
            lambda key, a=float(atol): a
        )

        tn = t0
        ramp: list[float] = []
        n_startup = 0
        try:
            values = self._initialize(t0)
            for ui, u in enumerate(units):
                e = self._call(ui, "energy", t0, u.energy) if hasattr(u, "energy") else {}
                if isinstance(e, Mapping) and e:  # an empty dict: the unit reports no energies
                    unit_energy[u.name] = {str(key): [float(v)] for key, v in e.items()}
            t_list.append(t0)
            for key in out_keys:
                signals[key].append(values[key])
            hist_t: list[float] = [t0]  # most recent first, at most k + 1 points
            # the outputs at those points (one dict per point); a signal's history is gathered only
            # when an input needs it, instead of shifting every output's list every step
            hist_v: list[dict[str, float]] = [values]

            ramp = self.startup_steps(h_first, span)
            n_startup = len(ramp) - 1 if len(ramp) > 1 else 0
            ramp_end = t0 + h_first
            ramp_times = list(np.cumsum(ramp) + t0)
            ramp_times[-1] = ramp_end  # exactly, so that the fixed grid continues on t0 + n·H
            ramp_i = 0
            n_fixed = 1  # fixed grid: next regular point is t0 + (n_fixed + 1)·H
            hn = h_first
            err_prev: float | None = None
            after_reject = False
            while tn < t_end:
                in_ramp = ramp_i < len(ramp)
                if in_ramp:
                    tn1 = ramp_times[ramp_i]
                elif not variable:
                    n_fixed += 1
                    tn1 = t0 + n_fixed * step.h  # multiply, not accumulate: no drift over many steps
                    if tn1 >= t_end - C.TIME_RTOL * step.h:
                        tn1 = t_end
                else:
                    hn = min(max(hn, h_min), h_max)
                    # Land on t_end; stretch the last step by up to 1 % rather than leave a sliver.
                    tn1 = t_end if tn + 1.01 * hn >= t_end else tn + hn
                # The nominal step, not tn1 − tn, which differs from it in the last bits: units may
                # cache per-step-size work (OdeUnit caches its solver settings), and the unit clock's
                # t + h then differs from tn1 only by round-off, which the contract tolerates.
                hn = step.h if (not variable and not in_ramp and tn1 != t_end) else tn1 - tn
                saved = [self._call(ui, "get_state", tn, u.get_state) for ui, u in enumerate(units)] if (
                    reject and not in_ramp
                ) else None

                while True:  # attempts of this step (more than one only with rejection)
                    fresh: dict[str, float] = {}
                    polys: list[InputPoly | None] = [None] * len(self.connections)
                    extrap: dict[str, tuple[InputPoly, int]] = {}
                    interp: dict[str, InputPoly] = {}
                    n_hist = len(hist_t)
                    for ui, u in enumerate(units):
                        inputs: dict[str, InputPoly] = {}
                        for inp in self._incoming[ui]:
                            src = inp.source
                            if gs and inp.source_pos < ui:
                                poly = interp.get(src)
                                if poly is None:
                                    d = min(k, n_hist)
                                    poly = interpolate(hist_t, [hv[src] for hv in hist_v[:d]], hn, fresh[src], d)
                                    interp[src] = poly
                            else:
                                cached = extrap.get(src)
                                if cached is None:
                                    d = min(k, n_hist - 1)
                                    cached = (extrapolate(hist_t, [hv[src] for hv in hist_v[: d + 1]], d), d)
                                    extrap[src] = cached
                                poly = cached[0]
                            inputs[inp.port] = poly
                            polys[inp.index] = poly
                        unit_steps[ui] += 1
                        self._call(ui, "do_step", tn, u.do_step, tn, hn, inputs)
                        out = self._checked_outputs(ui, self._call(ui, "get_outputs", tn, u.get_outputs), "do_step", tn)
                        fresh.update(zip(out_names[ui], out.values()))  # out is in u.outputs order

                    # (E2): prediction at the end of the step against the value received.
                    sq, defect, degree = 0.0, 0.0, (k if extrap else -1)
                    for src, (poly, d) in extrap.items():
                        y = fresh[src]
                        e = abs(poly(hn) - y)
                        defect = max(defect, e)
                        w = atol_of(src) + rtol * abs(y)
                        sq += (e / w) ** 2 if w > 0 else (math.inf if e > 0 else 0.0)
                        degree = min(degree, d)
                    err = math.sqrt(sq / len(extrap)) if extrap else 0.0
                    p = degree + 1 if degree >= 0 else k + 1

                    if saved is not None and err > 1.0 and hn > h_min * (1 + C.TIME_RTOL):
                        assert isinstance(step, VariableStep)
                        rejected.append(RejectedStep(tn, hn, err))
                        for ui, u in enumerate(units):
                            self._call(ui, "set_state", tn, u.set_state, saved[ui])
                        fac = step.safety * err ** (-1.0 / p) if math.isfinite(err) else step.f_min
                        hn = max(h_min, hn * min(1.0, max(step.f_min, fac)))
                        tn1 = tn + hn  # hn only shrank, so this stays short of t_end
                        after_reject = True
                        continue
                    if err > 1.0 and saved is not None:
                        forced += 1
                    break

                # Accept: energies of the power bonds (trapezoid with each side's own view).
                # The units' own energies are read first: if that fails, nothing of this step is
                # recorded and the result ends consistently at tn.
                energies = self._energies(unit_energy, tn1)
                for bi, bond in enumerate(self._bonds):
                    fa, eb = polys[bond.flow_to_a], polys[bond.effort_to_b]
                    assert fa is not None and eb is not None
                    e0, e1 = values[bond.effort], fresh[bond.effort]
                    f0, f1 = values[bond.flow], fresh[bond.flow]
                    bond_a[bi].append(bond_a[bi][-1] + 0.5 * hn * (e0 * fa(0.0) + e1 * fa(hn)))
                    bond_b[bi].append(bond_b[bi][-1] + 0.5 * hn * (eb(0.0) * f0 + eb(hn) * f1))
                for ci, poly in enumerate(polys):
                    predicted[ci].append(poly(hn) if poly is not None else math.nan)
                tn = tn1
                values = fresh
                t_list.append(tn)
                h_list.append(hn)
                err_list.append(err)
                defect_list.append(defect)
                degree_list.append(degree)
                for key in out_keys:
                    signals[key].append(fresh[key])
                hist_t.insert(0, tn)
                del hist_t[k + 1 :]
                hist_v.insert(0, fresh)
                del hist_v[k + 1 :]
                for name, e in energies.items():
                    for key, series in unit_energy[name].items():
                        series.append(e[key])

                if in_ramp:
                    ramp_i += 1
                if variable:
                    assert isinstance(step, VariableStep)
                    if err == 0.0:
                        fac = step.f_max
                    elif not math.isfinite(err):
                        fac = step.f_min
                    elif step.controller == "pi" and err_prev is not None and not after_reject:
                        fac = step.safety * err ** (-step.alpha / p) * max(err_prev, 1e-10) ** (step.beta / p)
                    else:
                        fac = step.safety * err ** (-1.0 / p)
                    fac = min(step.f_max if not after_reject else 1.0, max(step.f_min, fac))
                    if ramp_i < len(ramp):
                        pass  # inside the ramp the sub-steps are fixed
                    else:
                        hn = min(max(hn * fac, h_min), h_max)
                    err_prev = err if err > 0 else None
                    after_reject = False
        except _UnitFailure as exc:
            failure = exc.failure
            if failure.phase != "initialize":
                failure = CosimFailure(
                    failure.unit, failure.phase, tn, failure.t_failed, failure.reason, failure.message
                )
        except KeyboardInterrupt:
            failure = CosimFailure(None, "interrupted", tn, None, "interrupted", f"interrupted after t = {tn:.9g} s")

        wall = time.perf_counter() - wall_start
        # Everything is cut to the last point that was recorded completely (an interrupt may land
        # between two appends of the accept block).
        lengths = [len(t_list), len(h_list) + 1, len(err_list) + 1, len(defect_list) + 1, len(degree_list) + 1]
        lengths += [len(v) for v in signals.values()] + [len(v) + 1 for v in predicted.values()]
        lengths += [len(v) for v in (*bond_a, *bond_b)]
        lengths += [len(s) for d in unit_energy.values() for s in d.values()]
        n_pts = min(lengths)
        n_acc = max(n_pts - 1, 0)
        stats = CosimStats(
            macro_steps=n_acc,
            startup_steps=min(n_startup, n_acc),
            rejected_steps=len(rejected),
            forced_accepts=forced,
            unit_steps={u.name: unit_steps[i] for i, u in enumerate(units)},
            unit_wall_s={u.name: self._wall[i] for i, u in enumerate(units)},
            wall_s=wall,
            master_wall_s=max(0.0, wall - sum(self._wall)),
        )
        return CosimResult(
            scheme=self.scheme,
            sequence=self.sequence,
            extrapolation=k,
            t=np.array(t_list[:n_pts]),
            h=np.array(h_list[:n_acc]),
            signals={key: np.array(v[:n_pts]) for key, v in signals.items()},
            predicted={self.connections[i].label: np.array(v[:n_acc]) for i, v in predicted.items()},
            error=np.array(err_list[:n_acc]),
            defect=np.array(defect_list[:n_acc]),
            degree=np.array(degree_list[:n_acc], dtype=int),
            rejected=tuple(rejected),
            energy={
                b.label: BondEnergy(b.label, np.array(bond_a[bi][:n_pts]), np.array(bond_b[bi][:n_pts]))
                for bi, b in enumerate(self._bonds)
            },
            unit_energy={u: {key: np.array(s[:n_pts]) for key, s in d.items()} for u, d in unit_energy.items()},
            input_hold={u.name: str(getattr(u, "input_hold", "poly")) for u in units},
            stats=stats,
            failure=failure,
        )
