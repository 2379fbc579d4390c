"""Which library run-time functions have a C twin, and how their parameters are packed.

Contract: `NATIVE[ref]` for a factory reference `module:function` (the `rt.bind` reference of
generated code) is a `NativeKernel`: the C function `c_name` in bgdsl/native/kernels/*.c, with
the signature `double c_name(const double *p, const double *a)`, and `pack(params) -> floats`,
which turns the factory's keyword parameters into the block `p` (precomputing what the Python
factory precomputes, tables included). `a` holds the run-time arguments in the order of the Python
callable. A twin must return what the Python callable returns (tests/test_native_kernels.py holds
them equal); a reference without a twin makes its model run in Python.

`kernel_callable(ref, params)` compiles one kernel behind a small wrapper, for tests.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np


@dataclass(frozen=True)
class NativeKernel:
    c_name: str
    pack: Callable[..., Sequence[float]]


@cache
def kernels() -> dict[str, NativeKernel]:
    from bgdsl.native import pack_bearing, pack_cam, pack_gear, pack_mechanism, pack_motor

    out: dict[str, NativeKernel] = {}
    for module in (pack_bearing, pack_cam, pack_gear, pack_mechanism, pack_motor):
        out.update(module.KERNELS)
    return out


def packed(ref: str, params: dict[str, float]) -> np.ndarray:
    return np.ascontiguousarray(kernels()[ref].pack(**params), dtype=float)


def kernel_callable(ref: str, params: dict[str, float]) -> Callable[..., float]:
    """The C twin of `rt.bind(ref, **params)` as a Python callable (for tests)."""
    from bgdsl.native.build import kernel_source, load_library

    kernel = kernels()[ref]
    wrapper = (f"\ndouble bg_test_call(const double *p, const double *a) "
               f"{{ return {kernel.c_name}(p, a); }}\n")
    lib = load_library(kernel_source() + wrapper)
    fn = lib.bg_test_call
    fn.restype = ctypes.c_double
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    block = packed(ref, params)
    if block.size == 0:
        block = np.zeros(1)

    def call(*args: float) -> float:
        a = np.array(args if args else (0.0,), dtype=float)
        return float(fn(block.ctypes.data, a.ctypes.data))

    call.block = block  # keep the parameter block alive with the callable
    return call
