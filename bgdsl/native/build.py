"""Compile C source to a shared library once per content and load it with ctypes.

Contract: `load_library(source)` returns a `ctypes.CDLL` or raises `NativeUnavailable` with a
message a user can act on (no compiler, compiler error). The compiler is `$CC`, else the first of
cc, gcc, clang on PATH; the library is written to the cache directory under the hash of the source
and the compiler command, through a temporary file and a rename, so concurrent processes (batch
jobs) never load a half-written file. `kernel_source()` is the C text of every library kernel
(bgdsl/native/kernels/*.c, in name order) that generated code and tests compile with.

Flags: -O3 (-O2, -funroll-loops, -fno-trapping-math: the same loom RHS time within the ±5 % noise
of this VM; -O3 vectorises the integrator's loops) without -ffast-math — fast-math would let the
compiler reorder sums and drop NaN checks, and the integrator relies on NaN tests to report a
non-finite state. No -march=native: a cache directory shared between machines (a cluster's home)
would otherwise hand one CPU's code to another.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from functools import cache
from pathlib import Path

from bgdsl.compiler.codegen import cache_dir

KERNEL_DIR = Path(__file__).resolve().parent / "kernels"
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-fno-math-errno")


class NativeUnavailable(RuntimeError):
    """The native back end cannot be used here (the message says why)."""


@cache
def compiler() -> str | None:
    """The C compiler command, or None."""
    env = os.environ.get("CC")
    candidates = [env] if env else ["cc", "gcc", "clang"]
    for name in candidates:
        path = shutil.which(name) if name else None
        if path:
            return path
    return None


@cache
def kernel_source() -> str:
    parts = []
    for path in sorted(KERNEL_DIR.glob("*.c")):
        parts.append(f"/* ---- {path.name} ---- */\n{path.read_text(encoding='utf-8')}")
    return "\n".join(parts)


def _cache_path(key: str) -> Path:
    directory = cache_dir().parent / "native"
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        directory = Path(tempfile.gettempdir()) / "bgdsl" / "native"
        directory.mkdir(parents=True, exist_ok=True)
    return directory / f"bg_{key}.so"


_LOADED: dict[str, ctypes.CDLL] = {}


def load_library(source: str) -> ctypes.CDLL:
    """Compile (unless cached) and load `source` as a shared library."""
    cc = compiler()
    if cc is None:
        raise NativeUnavailable("no C compiler found (set CC, or install cc/gcc/clang); running in Python")
    key = hashlib.sha256("\0".join([cc, *CFLAGS, source]).encode()).hexdigest()[:24]
    if key in _LOADED:
        return _LOADED[key]
    path = _cache_path(key)
    if not path.exists():
        with tempfile.TemporaryDirectory() as tmp:
            c_file = Path(tmp) / "model.c"
            c_file.write_text(source, encoding="utf-8")
            out = Path(tmp) / "model.so"
            proc = subprocess.run([cc, *CFLAGS, "-o", str(out), str(c_file), "-lm"],
                                  capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                first = "\n".join(proc.stderr.strip().splitlines()[:12])
                raise NativeUnavailable(f"C compiler {cc} failed (running in Python):\n{first}")
            fd, tmp_so = tempfile.mkstemp(dir=path.parent, suffix=".so.tmp")
            os.close(fd)
            shutil.copyfile(out, tmp_so)
            os.replace(tmp_so, path)
    lib = ctypes.CDLL(str(path))
    _LOADED[key] = lib
    return lib
