"""Progress of a batch: a rich live display on a terminal, plain log lines otherwise.

Contract: `BatchProgress` is the `on_event` callback of the executors (thread-safe): counts done,
failed, skipped and running jobs and estimates the time left from the mean duration of finished
jobs and the number of parallel workers. It prints nothing but progress (to stderr).
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

from bgdsl.runner.jobs import Job

#: The simulated time reached by the run in progress in this process (None: no run, or one in C,
#: which reports no intermediate time); the Python integrator and the co-simulation master set it.
SIMULATED: dict[str, float | None] = {"t": None}


def set_simulated_time(t: float) -> None:
    SIMULATED["t"] = t


class BatchProgress:
    def __init__(self, total: int, workers: int, stream=None, live: bool | None = None):
        self.total, self.workers = total, max(1, workers)
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self.done = self.failed = self.skipped = self.running = 0
        self.durations: list[float] = []
        self._lock = threading.Lock()
        self._t0 = time.time()
        self._progress: Any = None  # rich.progress.Progress on a terminal
        self._task: Any = None

    def __enter__(self) -> BatchProgress:
        if self.live:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                      TextColumn("{task.completed}/{task.total}"),
                                      TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
                                      TextColumn("ETA {task.fields[eta]}"),
                                      console=Console(file=self.stream), transient=False)
            self._progress.start()
            self._task = self._progress.add_task("jobs", total=self.total, status="", eta="?")
        return self

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._refresh()
            self._progress.stop()

    def eta(self) -> str:
        left = self.total - self.done - self.failed - self.skipped
        if not self.durations or left <= 0:
            return "?" if left > 0 else "0 s"
        mean = sum(self.durations) / len(self.durations)
        return f"{mean * left / min(self.workers, left):.0f} s"

    def _status(self) -> str:
        return (f"ok {self.done}  failed {self.failed}  skipped {self.skipped}  running {self.running}")

    def _refresh(self) -> None:
        if self._progress is not None:
            self._progress.update(self._task, completed=self.done + self.failed + self.skipped,
                                  status=self._status(), eta=self.eta())

    def __call__(self, kind: str, job: Job, record: dict | None) -> None:
        with self._lock:
            if kind == "start":
                self.running += 1
            elif kind == "skip":
                self.skipped += 1
                self._line(f"skip   {job.label} (unchanged, done before)")
            elif kind == "done":
                self.running = max(0, self.running - 1)
                ok = record is not None and record.get("status") == "ok"
                self.done += ok
                self.failed += not ok
                wall = float(record.get("wall_s", 0.0)) if record else 0.0
                self.durations.append(wall)
                what = "ok    " if ok else "FAILED"
                extra = "" if ok else f": {str((record or {}).get('error', '')).splitlines()[0][:160]}"
                self._line(f"{what} {job.label} ({wall:.1f} s){extra}")
            self._refresh()

    def _line(self, text: str) -> None:
        n = self.done + self.failed + self.skipped
        msg = f"[{n}/{self.total}] {text}"
        if self._progress is not None:
            self._progress.console.print(msg, highlight=False, markup=False)
        else:
            print(msg, file=self.stream, flush=True)
