"""Packers for the C twins of bgdsl.library.mechanism (see bgdsl.native.registry).

Contract: each packer takes exactly the keyword parameters `rt.bind` passes to the factory (the
geometry plus `derivative` / `curve` / `joint, component`) and returns the block `p` that
bgdsl/native/kernels/mechanism.c reads: [n, h, flag, share, R, table…], the table cell-major
(see `_block`). The rows are taken from the Python side's own tables of the
geometry (`_bank` → `_Bank`, whose J row is `_Periodic`'s too), so the C kernel interpolates the
very same numbers with the same cell lookup and Hermite formula.
"""

from __future__ import annotations

import numpy as np

from bgdsl.library import mechanism as mech
from bgdsl.native.kernel import NativeKernel


def _block(flag: float, share: float, rows: list[tuple[np.ndarray, np.ndarray]], n: int, h: float) -> list[float]:
    """[n, h, flag, share, R] then, cell by cell, (y, m) of each of the R rows: one evaluation reads
    two neighbouring cells, a few cache lines, where row-major tables cost a line per number (the
    loom's 24 load kernels read 730 kB of tables)."""
    table = np.empty((n, len(rows), 2))
    for r, (y, m) in enumerate(rows):
        table[:, r, 0] = y
        table[:, r, 1] = m
    return [float(n), float(h), float(flag), float(share), float(len(rows)), *table.ravel().tolist()]


def pack_inertia(derivative: float = 0.0, **geometry: float) -> list[float]:
    """make_inertia: one row (J, dJ) — the `_Periodic` that J′ uses, whose values and slopes are
    also row 0 of the bank; flag 1 selects the derivative (Python: `if derivative`)."""
    periodic = mech._bank(mech._key(geometry)).j
    return _block(1.0 if derivative else 0.0, 1.0, [(np.array(periodic.y), np.array(periodic.m))],
                  periodic.n, periodic.h)


def pack_curve(curve: float, **geometry: float) -> list[float]:
    """make_curve: the bank row the factory picks (1 for Q_g, 1 + j for r_j)."""
    bank = mech._bank(mech._key(geometry))
    row = 1 if curve == 0 else 1 + int(curve)  # make_curve's own row choice
    return _block(0.0, 1.0, [(bank.y[row], bank.m[row])], bank.n, bank.h)


def pack_load(joint: float, component: float, **geometry: float) -> list[float]:
    """make_load: radial (component 0) → flag 1 and the x, y rows of A, B, G of the joint; axial →
    flag 0, the share and the z rows of A, B, G of the shaft's owning joint. The owner/share rule
    is make_load's (axial load of a shaft split between its two bearings by the geometry's split)."""
    t = mech._tables(mech._key(geometry))
    bank = mech._bank(mech._key(geometry))
    k = mech.JOINT_IDS.index(int(joint))
    owner, share = {1: (0, float(t["split_crank"])), 2: (0, 1.0 - float(t["split_crank"])),
                    6: (5, float(t["split_rocker"])), 5: (5, 1.0 - float(t["split_rocker"]))}.get(
        int(joint), (k, 1.0))
    radial = component == 0.0
    src = owner if component else k
    comps = (0, 1) if radial else (2,)
    # C order: radial A_x, A_y, B_x, B_y, G_x, G_y; axial A_z, B_z, G_z
    rows = [bank.load_row[(name, src, c)] for name in ("A", "B", "G") for c in comps]
    return _block(1.0 if radial else 0.0, share, [(bank.y[r], bank.m[r]) for r in rows], bank.n, bank.h)


KERNELS: dict[str, NativeKernel] = {
    "bgdsl.library.mechanism:make_inertia": NativeKernel("bgk_mech_inertia", pack_inertia),
    "bgdsl.library.mechanism:make_curve": NativeKernel("bgk_mech_curve", pack_curve),
    "bgdsl.library.mechanism:make_load": NativeKernel("bgk_mech_load", pack_load),
}
