"""Jobs of a batch: one model variant at one parameter point, with a key that says when to rerun.

Contract: a `Job` is plain, JSON-serialisable data (it crosses process and machine boundaries).
Its `key()` hashes everything a result depends on — the text of the model file and of every file
it imports, the variant, the fidelity choices, the parameter values, the output format and the
bgdsl version — so a rerun skips a job whose `job.json` records the same key and status "ok".
Each job writes into its own directory; `job.json` is written last and atomically, so its
presence with status "ok" means the whole result is there.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

from bgdsl import __version__


class BatchError(Exception):
    """A batch that cannot start: the message says why and what to do. `key` names the part of the
    request at fault ("model", "variants", "sweeps[1]") so that a study file can point at its line;
    `code` is a diagnostic code when one applies (EX031: too many jobs)."""

    def __init__(self, message: str, key: str | None = None, code: str | None = None):
        super().__init__(message)
        self.key = key
        self.code = code


@dataclass(frozen=True)
class Job:
    model: str  # absolute path of the model file
    variant: str = "default"
    #: sweep point: model parameter → SI value, or NAME → the `--set` value text (a text parameter
    #: in quotes, `"6206-2RS1"`; an instance's numeric parameter with its SI unit)
    params: tuple[tuple[str, float | str], ...] = ()
    uses: tuple[tuple[str, str], ...] = ()  # --use PATTERN=FIDELITY
    out_root: str = "out"
    ts_format: str = "csv"
    model_name: str = ""  # the model's declared name (directory level)
    point: str = ""  # sweep point label ("" without sweeps)
    files_hash: str = field(default="", compare=False)
    sets: tuple[str, ...] = ()  # `--set NAME=VALUE` overrides of every job of the batch
    units: tuple[tuple[str, str], ...] = field(default=(), compare=False)  # swept name → unit typed

    def set_texts(self) -> list[str]:
        """The overrides this job compiles with: the batch's `--set`s, then its text-valued and
        instance sweep values (the numeric model parameters go in SI, `numeric_params`)."""
        return [*self.sets, *(f"{k}={v}" for k, v in self.params if isinstance(v, str))]

    def numeric_params(self) -> dict[str, float]:
        return {k: v for k, v in self.params if not isinstance(v, str)}

    @property
    def label(self) -> str:
        return self.variant + (f" [{self.point}]" if self.point else "")

    @property
    def directory(self) -> Path:
        d = Path(self.out_root) / (self.model_name or Path(self.model).stem) / self.variant
        return d / self.point if self.point else d

    def key(self) -> str:
        payload = {"files": self.files_hash, "variant": self.variant, "params": list(self.params),
                   "uses": list(self.uses), "format": self.ts_format, "version": __version__}
        if self.sets:  # only then: the keys of batches without `--set` stay as they were
            payload["sets"] = list(self.sets)
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @staticmethod
    def from_json(text: str) -> Job:
        d = json.loads(text)
        d["params"] = tuple((str(k), v if isinstance(v, str) else float(v)) for k, v in d.get("params", ()))
        d["uses"] = tuple((str(k), str(v)) for k, v in d.get("uses", ()))
        d["sets"] = tuple(str(x) for x in d.get("sets", ()))
        d["units"] = tuple((str(k), str(v)) for k, v in d.get("units", ()))
        return Job(**d)


def point_label(params: tuple[tuple[str, float | str], ...], digits: int = 6) -> str:
    """A directory-safe label of a sweep point: `wheel_J=0.8,speed=62.8319` (`digits` significant;
    a text value as written, `B1.series=6206-2RS1`, characters unsafe in a file name as `_`)."""
    def one(v: float | str) -> str:
        if isinstance(v, str):
            return re.sub(r"[^A-Za-z0-9._+-]", "_", v.strip('"'))
        return f"{v:.{digits}g}"

    return ",".join(f"{k}={one(v)}" for k, v in params)


def files_hash(model: str | Path) -> str:
    """sha256 over the text of the model file, every file it imports (in load order) and the CSV
    file of every table they declare (a changed table changes the results as a changed model does)."""
    from bgdsl.compiler.loader import load
    from bgdsl.syntax import ast

    loaded = load(model)
    h = hashlib.sha256()
    if not loaded.modules:
        h.update(Path(model).read_bytes() if Path(model).is_file() else str(model).encode())
    for key, module in loaded.modules.items():
        h.update(key.encode())
        h.update(module.source.text.encode())
        for stmt in module.body:
            if isinstance(stmt, ast.TableDecl):
                table = Path(key).parent / stmt.path
                h.update(str(table).encode())
                h.update(table.read_bytes() if table.is_file() else b"")
    return h.hexdigest()


def write_json_atomic(path: Path, data: dict) -> None:
    from bgdsl.atomic import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=str), encoding="utf-8")


def read_status(job: Job) -> dict | None:
    path = job.directory / "job.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def is_done(job: Job) -> bool:
    status = read_status(job)
    return status is not None and status.get("key") == job.key() and status.get("status") == "ok"
