"""Packers for the C twins of bgdsl.library.bearing (see bgdsl.native.registry).

Contract: each packer takes the keyword parameters that `rt.bind` passes to the factory, builds
the Python closure with the library's own factory and returns the constants that closure
precomputed, read from its cells by name. So the C twin (bgdsl/native/kernels/bearing.c) gets
bit-identical constants and the precomputation (SKF units folded into the coefficients, one-value
table axes doubled, inverse grid spacings) exists once, in bgdsl/library/bearing.py. A factory
whose closure loses one of these names makes the packer raise KeyError (the native tests fail).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from bgdsl.library.bearing import ACBB, CRB, DGBB, map_torque, skf_torque
from bgdsl.native.kernel import NativeKernel


def closure_constants(fn: Callable) -> dict[str, Any]:
    """The free variables of the closure `fn` by name: what its factory computed once."""
    cells = fn.__closure__ or ()
    return {name: cell.cell_contents for name, cell in zip(fn.__code__.co_freevars, cells)}


# The slots of bgk_bearing_skf_torque's block after (kind, drag flag): the order of its C enums.
_SKF_COMMON = ("k_n", "inv_eps", "c_ish", "c_rs", "c_bl", "nu06", "sl_ehl", "sl_d", "sl_bl", "seal", "da", "db")
_SKF_KIND = {
    DGBB: ("g_rr", "g_sl0", "g_sl1", "s2", "inv_c0", "alpha", "five_thirds", "R2"),
    ACBB: ("g_rr", "g_sl", "fg_rr", "fg_sl", "four_thirds", "R2", "S2"),
    CRB: ("g_rr", "sa", "sr"),
}


def pack_skf(**params: float) -> list[float]:
    """Block of `skf_torque(**params)`: [kind, drag, common constants, the kind's constants]."""
    consts = closure_constants(skf_torque(**params))
    kind = int(params["kind"])
    kind = kind if kind in (DGBB, ACBB) else CRB  # the factory's `else` branch takes every other kind
    names = (*_SKF_COMMON, *_SKF_KIND[kind])
    return [float(kind), 1.0 if consts["drag"] else 0.0, *(float(consts[n]) for n in names)]


def pack_map(**params: float) -> list[float]:
    """Block of `map_torque(**params)`: [inv_eps, nw, nr, na, axes, inverse spacings, values], with
    the sizes and values after the factory doubled one-value Fr/Fa axes."""
    consts = closure_constants(map_torque(**params))
    axes = (consts["ws"], consts["rs"], consts["as_"])
    if len(axes[0]) < 2:  # load_loss_table requires two speeds; the closure would index past the end
        raise ValueError("map_torque needs at least two speeds (nw >= 2)")
    out = [float(consts["inv_eps"]), *(float(len(ax)) for ax in axes)]
    for seq in (*axes, consts["iws"], consts["irs"], consts["ias"], consts["vals"]):
        out.extend(float(x) for x in seq)
    return out


KERNELS: dict[str, NativeKernel] = {
    "bgdsl.library.bearing:skf_torque": NativeKernel("bgk_bearing_skf_torque", pack_skf),
    "bgdsl.library.bearing:map_torque": NativeKernel("bgk_bearing_map_torque", pack_map),
}
