"""Stopping a run from outside: Ctrl-C, SIGTERM and the wall-time budget.

Contract: while `stop_on_signals()` is active (the `run` command), SIGINT and SIGTERM record a
pending `Stop` and raise `RunStopped`, a KeyboardInterrupt: the integrators already turn that into
a partial result with reason "interrupted" (solvers/ode.py, solvers/cosim/master.py, and the native
integrator, which traps the signals itself while it runs and re-raises them on return,
bgdsl/native/model.py). `wall_budget(seconds)` arms SIGALRM around one variant's integration; when
it fires the pending stop is a timeout. The caller asks `take_timeout()` after an integration (a
timeout ends that variant as failed) and `pending_signal()` (a signal ends the whole run; exit
code `Stop.exit_code`, 130 for SIGINT, 143 for SIGTERM).

Handlers can only be installed from the main thread; elsewhere both context managers do nothing.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

#: The signals that end a run.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass(frozen=True)
class Stop:
    """What stopped an integration: a signal from outside, or the wall-time budget."""

    kind: str  # "signal" | "timeout"
    signum: int
    budget_s: float | None = None  # the wall-time budget (kind "timeout")

    @property
    def exit_code(self) -> int:
        """The shell's convention for a process ended by a signal: 128 + its number."""
        return 128 + self.signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


class RunStopped(KeyboardInterrupt):
    """Raised by the handlers; a KeyboardInterrupt so that every integrator's interrupt path applies."""

    def __init__(self, stop: Stop) -> None:
        super().__init__(f"stopped by {stop.name}")
        self.stop = stop


_state: dict[str, Stop | float | None] = {"signal": None, "timeout": None, "budget": None}


def _on_stop_signal(signum: int, _frame) -> None:
    stop = Stop("signal", signum)
    if _state["signal"] is None:  # the first one counts; a second Ctrl-C only hurries the exit
        _state["signal"] = stop
    raise RunStopped(stop)


def _on_alarm(signum: int, _frame) -> None:
    budget = _state["budget"]
    stop = Stop("timeout", signum, budget if isinstance(budget, float) else None)
    _state["timeout"] = stop
    raise RunStopped(stop)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def pending_signal() -> Stop | None:
    """The signal that asked the run to stop, if one arrived (it stays pending: the run ends)."""
    stop = _state["signal"]
    return stop if isinstance(stop, Stop) else None


def take_timeout() -> Stop | None:
    """The wall-time budget's stop if it fired since the last call, and clear it."""
    stop, _state["timeout"] = _state["timeout"], None
    return stop if isinstance(stop, Stop) else None


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """SIGINT and SIGTERM stop the run (see the module contract); the previous handlers come back
    afterwards. A signal that the parent set to be ignored (nohup) stays ignored."""
    if not _main_thread():
        yield
        return
    _state["signal"] = None
    saved = {}
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            saved[sig] = signal.signal(sig, _on_stop_signal)
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


@contextmanager
def wall_budget(seconds: float | None) -> Iterator[None]:
    """Raise `RunStopped` (kind "timeout") in the main thread `seconds` after entering, unless the
    block ends first. None: no budget."""
    if seconds is None or not _main_thread():
        yield
        return
    _state["timeout"], _state["budget"] = None, float(seconds)
    saved = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, saved)
        _state["budget"] = None
