"""`NativeKernel`: a library run-time function's C twin — its C name and the packer of its parameters.

Its own module so that the packers (bgdsl.native.pack_*) and the table of twins
(bgdsl.native.registry) that imports them do not import each other.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class NativeKernel:
    """`c_name(const double *p, const double *a)` in bgdsl/native/kernels/*.c; `pack(**params)` the
    parameter block `p` it reads."""

    c_name: str
    pack: Callable[..., Sequence[float]]
