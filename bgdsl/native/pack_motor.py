"""Packers for the C twins of bgdsl.library.motor (see bgdsl.native.registry).

Each packer takes exactly the keyword parameters `rt.bind` passes to the factory and returns the
block `p` laid out as documented at the top of bgdsl/native/kernels/motor.c. The precomputation is
the library's own (`parametric_model`, `ParametricLosses.fw_torque_coefficients`,
`LossMap.from_params`), so the two back ends cannot disagree about a constant; the loss blocks
start with the local solver's constants from bgdsl.constants, so the C iteration uses the same
limits as `solve_shaft_torque`.
"""

from __future__ import annotations

from bgdsl.constants import LOCAL_MAX_EXPAND, LOCAL_MAX_ITER, LOCAL_RTOL
from bgdsl.library.motor import LossMap, ParametricLosses, parametric_model
from bgdsl.native.kernel import NativeKernel


def _solver() -> list[float]:
    """[max_iter, rtol, max_expand]: the head of every loss block (BG_MOTOR_* offsets in motor.c)."""
    return [float(LOCAL_MAX_ITER), float(LOCAL_RTOL), float(LOCAL_MAX_EXPAND)]


def _model(model: ParametricLosses) -> list[float]:
    """The 9-entry model block [w_N, T_N, mag, tq, fe0, fe1, fw0, fw1, i0] of `bg_motor_ploss` and
    `bg_motor_current`: the constants ParametricLosses precomputes in its constructor."""
    return [model.w_N, model.T_N, model._mag, model._tq, *model._fe, *model._fw, model.i0]


def _table(table: LossMap) -> list[float]:
    """[nw, nt, abs_w, abs_t, speeds, torques, values row by speed] of `bg_motor_table`."""
    return [float(len(table.w)), float(len(table.t)), float(table.abs_w), float(table.abs_t),
            *table.w, *table.t, *(x for row in table.v for x in row)]


def pack_parametric_loss(w_eps: float, split: float, **kw: float) -> list[float]:
    """motor.parametric_loss: [solver, split flag, ε², 1/ε², c0, c2, 1/ε, model] (as _parametric_mech)."""
    model = parametric_model(**kw)
    c0, c2 = model.fw_torque_coefficients()
    flag = 1.0 if split > 0.5 else 0.0  # the factory's own test, NaN included (→ mechanical)
    return [*_solver(), flag, w_eps * w_eps, 1.0 / (w_eps * w_eps), c0, c2, 1.0 / w_eps, *_model(model)]


def pack_parametric_residual(w_eps: float, split: float, u_dc: float, P0: float, k1: float, k2: float,
                             **kw: float) -> list[float]:
    """motor.parametric_residual: [cdm flag, P0, k1, k2, model]; w_eps, split, u_dc are unused by the law."""
    cdm = 1.0 if (P0 or k1 or k2) else 0.0  # truthiness as in the factory (NaN counts as set)
    return [cdm, P0, k1, k2, *_model(parametric_model(**kw))]


def pack_map_loss(w_eps: float, **kw: float) -> list[float]:
    """motor.map_loss: [solver, 1/ε, table]."""
    return [*_solver(), 1.0 / w_eps, *_table(LossMap.from_params(kw))]


def pack_map_residual(w_eps: float, u_dc: float, P0: float, k1: float, k2: float, i0: float, T_N: float,
                      **kw: float) -> list[float]:
    """motor.map_residual: [1/ε, cdm flag, P0, k1, k2, i0, T_N, table]; the converter term needs T_N > 0."""
    cdm = 1.0 if ((P0 or k1 or k2) and T_N > 0) else 0.0
    return [1.0 / w_eps, cdm, P0, k1, k2, i0, T_N, *_table(LossMap.from_params(kw))]


KERNELS: dict[str, NativeKernel] = {
    "bgdsl.library.motor:parametric_loss": NativeKernel("bgk_motor_parametric_loss", pack_parametric_loss),
    "bgdsl.library.motor:parametric_residual": NativeKernel("bgk_motor_parametric_residual",
                                                            pack_parametric_residual),
    "bgdsl.library.motor:map_loss": NativeKernel("bgk_motor_map_loss", pack_map_loss),
    "bgdsl.library.motor:map_residual": NativeKernel("bgk_motor_map_residual", pack_map_residual),
}
