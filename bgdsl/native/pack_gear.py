"""Packers for the C twins of bgdsl.library.gear (see bgdsl.native.registry).

Contract: each packer takes the keyword parameters that `rt.bind` passes to the factory, builds
the Python closure with the library's factory and returns the constants it precomputed, read from
its cells by name (so bgdsl/native/kernels/gear.c gets the very same floats and the
precomputation is written once, in bgdsl/library/gear.py).
"""

from __future__ import annotations

from bgdsl.library.gear import efficiency_loss, mesh_loss
from bgdsl.native.kernel import NativeKernel
from bgdsl.native.pack_bearing import closure_constants


def pack_efficiency(**params: float) -> list[float]:
    """Block of `efficiency_loss(**params)`: [half_sum, half_diff, 1/p_eps]."""
    c = closure_constants(efficiency_loss(**params))
    return [float(c[n]) for n in ("half_sum", "half_diff", "inv")]


def pack_mesh(**params: float) -> list[float]:
    """Block of `mesh_loss(**params)`: [H_V, c_mu, k_f, k_v, v_eps², 1/p_eps, T0, c0, w_eps², reads]."""
    c = closure_constants(mesh_loss(**params))
    names = ("H_V", "c_mu", "k_f", "k_v", "v_eps2", "inv_p", "T0", "c0", "w_eps2")
    return [*(float(c[n]) for n in names), 1.0 if c["reads"] else 0.0]


KERNELS: dict[str, NativeKernel] = {
    "bgdsl.library.gear:efficiency_loss": NativeKernel("bgk_gear_efficiency_loss", pack_efficiency),
    "bgdsl.library.gear:mesh_loss": NativeKernel("bgk_gear_mesh_loss", pack_mesh),
}
