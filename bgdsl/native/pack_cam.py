"""Packers for the C twins of bgdsl.library.cam (see bgdsl.native.registry).

Contract: each packer takes exactly the keyword parameters `rt.bind` passes to the factory and
returns the block `p` that bgdsl/native/kernels/cam.c reads: the law block (`_law_block`, layout
in the C file's header) and, for `cam_loss`, the loss constants the Python closure precomputes.
"""

from __future__ import annotations

from bgdsl.library.cam import CamLaw
from bgdsl.native.kernel import NativeKernel


def _law_block(law: float, stroke: float, rise: float, dwell: float, ret: float, phase: float) -> list[float]:
    """[code, h, rise, t_ret, t_end, ret, phase, h/rise, h/rise², −h/ret, −h/ret²]: CamLaw's own
    t_ret / t_end, and the factors of CamLaw._eval in its evaluation order (h/rise·F′ is
    (h/rise)·F′ there), so the C law multiplies by the very same doubles."""
    cam = CamLaw(law, stroke, rise, dwell, ret, phase)
    h = cam.h
    return [float(int(law)), h, cam.rise, cam.t_ret, cam.t_end, cam.ret, cam.phase,
            h / cam.rise, h / cam.rise ** 2, -h / cam.ret, -h / cam.ret ** 2]


def pack_law(law: float, stroke: float, rise: float, dwell: float, ret: float, phase: float) -> list[float]:
    """Block of `cam_lift` / `cam_ratio`: the law block alone."""
    return _law_block(law, stroke, rise, dwell, ret, phase)


def pack_loss(law: float, stroke: float, rise: float, dwell: float, ret: float, phase: float, R_p: float,
              R_r: float, length: float, f_roll: float, ehl: float, eta0: float, alpha_pv: float, E_red: float,
              mu_b: float, d_b: float, M0: float, mu_s: float, slip: float, mu_guide: float, F_pre: float,
              w_eps: float) -> list[float]:
    """Block of `cam_loss`: law block + [R_p, R_r, length, F_pre, mu_guide, use_ehl, w_eps², k_rs,
    k_bear, m_bear, c1], the constants computed as in cam_loss (same expressions, same order)."""
    use_ehl = ehl > 0.5
    k_rs = (0.0 if use_ehl else f_roll) + mu_s * slip
    k_bear = 0.5 * mu_b * d_b / R_r
    m_bear = M0 / R_r
    c1 = 4.318 / alpha_pv * (alpha_pv * eta0) ** 0.658 * E_red ** -0.0126
    return [*_law_block(law, stroke, rise, dwell, ret, phase), R_p, R_r, length, F_pre, mu_guide,
            1.0 if use_ehl else 0.0, w_eps * w_eps, k_rs, k_bear, m_bear, c1]


KERNELS: dict[str, NativeKernel] = {
    "bgdsl.library.cam:cam_lift": NativeKernel("bgk_cam_lift", pack_law),
    "bgdsl.library.cam:cam_ratio": NativeKernel("bgk_cam_ratio", pack_law),
    "bgdsl.library.cam:cam_loss": NativeKernel("bgk_cam_loss", pack_loss),
}
