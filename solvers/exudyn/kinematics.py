"""Position, velocity and acceleration analysis and rigid-body dynamics of the RSSR rapier drive, in numpy.

Contract
--------
Pure functions of a `MechanismGeometry` and the crank angle θ (scalar or 1-D array; array functions
broadcast over θ and return arrays of the same length, shape (n,) or (n, 3)). No Exudyn, no state,
no ``bgdsl``. This is what the 1-D ``kinematic`` fidelity (a configuration-dependent inertia / an
MTF modulated by θ inside the 1-D ODE) uses, and the reference the Exudyn units are tested against.

Position (closed form). With d = A(θ) − O_B, the closure |A − B(ψ)| = b becomes

    P cos ψ + Q sin ψ = R,   P = d·f₁,  Q = d·f₂,  R = (|d|² + c² − b²) / (2c)
    ψ = atan2(Q, P) + σ·acos(R / √(P² + Q²)),   σ = ``assembly_branch`` = ±1,

wrapped to (−π, π]. Velocity and acceleration follow from differentiating g(θ, ψ) = P cos ψ +
Q sin ψ − R = 0 twice:

    ψ'  = −g_θ / g_ψ
    ψ'' = −(g_θθ + 2 g_θψ ψ' + g_ψψ ψ'²) / g_ψ,     (′ = d/dθ)

g_ψ = d·y_B vanishes exactly at a dead point (transmission angle μ = asin(|g_ψ|/b) = 0).

Reduced (generalized) inertia. Every velocity is linear in θ̇ (v_G = r_G′ θ̇, ω = w′ θ̇), so

    J_red(θ) = Σ_bodies ( m |r_G′|² + w′ᵀ I_G w′ ) + J_out ψ′²
    J_red′(θ) = Σ_bodies ( 2 m r_G′·r_G″ + 2 w′ᵀ I_G w″ ) + 2 J_out ψ′ ψ″

(I_G is the inertia tensor in global axes; the rotation of I_G drops out of the derivative because
d(Rᵀw′)/dθ = Rᵀw″.) The coupler is taken spin-free, ω_c = e × ė with e its unit axis, which is the
exact motion of an axisymmetric S–S coupler started without spin. The Lagrange equation of the
one-DOF mechanism is

    J_red θ̈ + ½ J_red′ θ̇² = T_crank + ψ′ T_rocker + Q_g(θ),    Q_g = Σ m g·r_G′ = −dV/dθ,

with V = −Σ m g·r_G the gravity potential. T_crank acts on the crank about +u_a, T_rocker on the
rocker about +u_b (both from outside the mechanism). Joint friction is not part of these reference
equations (the Exudyn units take it as input; compare at zero friction).

Joint reactions (Newton–Euler inverse dynamics). For each body m a_G = ΣF and
I_G α + ω × I_G ω = ΣM_G. The unknowns are the bearing forces (3 at the locating bearings 1 and 6,
2 radial ones at the non-locating 2 and 5, 3 at each ball joint) and the drive torque: 17 unknowns
in 18 equations, one of them the identity 0 = 0 (moment on the coupler about its own axis), solved
by least squares with the residual checked. The reported force F_j is the force on the body of
marker 0 (ground for the bearings, the coupler for the ball joints), the Exudyn ``ForceLocal``
convention, in the joint frames listed in `solvers.exudyn.geometry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from solvers.exudyn.geometry import JOINTS, LinkageError, LinkageSummary, MechanismGeometry

__all__ = [
    "DEFAULT_GRAVITY",
    "BodyState",
    "InverseDynamics",
    "body_states",
    "check_linkage",
    "closure_coefficients",
    "coupler_frame",
    "crank_acceleration",
    "gravity_torque",
    "inverse_dynamics",
    "joint_speeds",
    "linkage_state",
    "potential_energy",
    "reduced_inertia",
    "rocker_angle",
    "transmission",
    "transmission_angle",
]

#: Gravity in the mechanism frame [m/s²]. Both shafts of the rapier drive are horizontal in the
#: loom (the main shaft along the weaving width, the gear-segment axis parallel to the rapier-wheel
#: axis), so gravity is normal to both; with u_a = z and u_b = x that is −y.
DEFAULT_GRAVITY: tuple[float, float, float] = (0.0, -9.81, 0.0)

_BODIES = ("crank", "coupler", "rocker")


def _wrap(x: np.ndarray) -> np.ndarray:
    return cast(np.ndarray, np.pi - np.mod(np.pi - x, 2 * np.pi))  # (−π, π]


def closure_coefficients(g: MechanismGeometry, theta: float | np.ndarray) -> tuple[np.ndarray, ...]:
    """P, Q, R of the closure P cos ψ + Q sin ψ = R at the crank angles θ (arrays of shape (n,))."""
    th = np.atleast_1d(np.asarray(theta, dtype=float))
    e1, e2, _ = g.crank_frame.T
    f1, f2, _ = g.rocker_frame.T
    a, b, c = g.crank_radius, g.coupler_length, g.rocker_length
    d = (np.asarray(g.crank_axis_point) - np.asarray(g.rocker_axis_point)
         + a * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2))
    return d @ f1, d @ f2, (np.einsum("ij,ij->i", d, d) + c * c - b * b) / (2 * c)


@dataclass(frozen=True)
class _Kin:
    """Everything kinematic at n crank angles (arrays (n,) or (n, 3)); derivatives are d/dθ."""

    theta: np.ndarray
    psi: np.ndarray
    dpsi: np.ndarray
    ddpsi: np.ndarray
    xa: np.ndarray  # crank arm unit vector (crank body x)
    ya: np.ndarray  # u_a × xa (crank body y)
    xb: np.ndarray  # rocker arm unit vector (rocker body x)
    yb: np.ndarray  # u_b × xb (rocker body y)
    A: np.ndarray
    dA: np.ndarray
    ddA: np.ndarray
    B: np.ndarray
    dB: np.ndarray
    ddB: np.ndarray
    g_psi: np.ndarray


def linkage_state(g: MechanismGeometry, theta: float | np.ndarray) -> _Kin:
    """Closed-form position, velocity and acceleration analysis at the crank angles θ.

    Raises `solvers.exudyn.geometry.LinkageError` where the linkage does not assemble."""
    th = np.atleast_1d(np.asarray(theta, dtype=float))
    e1, e2, _ = g.crank_frame.T
    f1, f2, _ = g.rocker_frame.T
    a, b, c = g.crank_radius, g.coupler_length, g.rocker_length
    ct, st = np.cos(th)[:, None], np.sin(th)[:, None]
    xa = ct * e1 + st * e2
    ya = -st * e1 + ct * e2
    A = np.asarray(g.crank_axis_point, float) + a * xa
    dA, ddA = a * ya, -a * xa
    d = A - np.asarray(g.rocker_axis_point, float)
    P, Q = d @ f1, d @ f2
    R = (np.einsum("ij,ij->i", d, d) + c * c - b * b) / (2 * c)
    dP, dQ, dR = dA @ f1, dA @ f2, np.einsum("ij,ij->i", d, dA) / c
    ddP, ddQ = ddA @ f1, ddA @ f2
    ddR = (np.einsum("ij,ij->i", dA, dA) + np.einsum("ij,ij->i", d, ddA)) / c
    rho = np.hypot(P, Q)
    arg = R / rho
    if np.any(np.abs(arg) > 1.0):
        k = int(np.argmax(np.abs(arg)))
        raise LinkageError(f"the linkage does not assemble at crank angle {np.degrees(th[k]):.2f}°")
    psi = _wrap(np.arctan2(Q, P) + g.assembly_branch * np.arccos(arg))
    cp, sp = np.cos(psi), np.sin(psi)
    g_psi = -P * sp + Q * cp
    g_th = dP * cp + dQ * sp - dR
    dpsi = -g_th / g_psi
    g_thth = ddP * cp + ddQ * sp - ddR
    g_thpsi = -dP * sp + dQ * cp
    g_psipsi = -P * cp - Q * sp
    ddpsi = -(g_thth + 2 * g_thpsi * dpsi + g_psipsi * dpsi**2) / g_psi
    xb = cp[:, None] * f1 + sp[:, None] * f2
    yb = -sp[:, None] * f1 + cp[:, None] * f2
    B = np.asarray(g.rocker_axis_point, float) + c * xb
    dB = c * dpsi[:, None] * yb
    ddB = c * (ddpsi[:, None] * yb - (dpsi**2)[:, None] * xb)
    return _Kin(th, psi, dpsi, ddpsi, xa, ya, xb, yb, A, dA, ddA, B, dB, ddB, g_psi)


def rocker_angle(g: MechanismGeometry, theta: float | np.ndarray) -> np.ndarray:
    """ψ(θ) [rad], wrapped to (−π, π]."""
    return linkage_state(g, theta).psi


def transmission(g: MechanismGeometry, theta: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ψ, dψ/dθ, d²ψ/dθ²): the MTF modulus of the 1-D model and its derivative."""
    k = linkage_state(g, theta)
    return k.psi, k.dpsi, k.ddpsi


def transmission_angle(g: MechanismGeometry, theta: float | np.ndarray) -> np.ndarray:
    """μ = asin(|e·y_B|) ∈ [0, π/2]: angle between the coupler and the rocker arm, projected (π/2 is
    ideal force transmission, 0 a dead point)."""
    k = linkage_state(g, theta)
    return cast(np.ndarray, np.arcsin(np.clip(np.abs(k.g_psi) / g.coupler_length, 0.0, 1.0)))


def coupler_frame(g: MechanismGeometry, theta: float | np.ndarray) -> np.ndarray:
    """A coupler-fixed frame (n, 3, 3), columns (x, y, z): x = e = (B − A)/b, z = the part of u_a
    normal to e (u_b if u_a ∥ e), y = z × x. The Exudyn units build the coupler in this frame at the
    initial angle; later the body frame is carried along by the (spin-free) motion, so only x = e is
    the same at other angles — use it for frame-invariant quantities (|F|, axial/radial)."""
    k = linkage_state(g, theta)
    e = (k.B - k.A) / g.coupler_length
    hint = np.broadcast_to(g.crank_frame[:, 2], e.shape).copy()
    para = np.abs(np.einsum("ij,ij->i", hint, e)) > 0.99
    hint[para] = g.rocker_frame[:, 2]
    z = hint - np.einsum("ij,ij->i", hint, e)[:, None] * e
    z /= np.linalg.norm(z, axis=1)[:, None]
    return np.stack([e, np.cross(z, e), z], axis=2)


@dataclass(frozen=True)
class _Bodies:
    """Per body (crank, coupler, rocker): mass, r_G, r_G', r_G'', w', w'' and I_G (global)."""

    m: tuple[float, float, float]
    r: tuple[np.ndarray, ...]
    dr: tuple[np.ndarray, ...]
    ddr: tuple[np.ndarray, ...]
    w: tuple[np.ndarray, ...]
    dw: tuple[np.ndarray, ...]
    inertia: tuple[np.ndarray, ...]  # (n, 3, 3)


def _bodies(g: MechanismGeometry, k: _Kin) -> _Bodies:
    n = k.theta.size
    ua, ub = g.crank_frame[:, 2], g.rocker_frame[:, 2]
    # crank: r_G = O_A + cx xa + cy ya + cz ua, with xa' = ya, ya' = −xa
    cx, cy, cz = g.crank_com
    r_c = np.asarray(g.crank_axis_point, float) + cx * k.xa + cy * k.ya + cz * ua
    dr_c = cx * k.ya - cy * k.xa
    ddr_c = -cx * k.xa - cy * k.ya
    w_c = np.broadcast_to(ua, (n, 3))
    dw_c = np.zeros((n, 3))
    rot_c = np.stack([k.xa, k.ya, np.broadcast_to(ua, (n, 3))], axis=2)
    i_c = np.einsum("nij,j,nkj->nik", rot_c, np.asarray(g.crank_inertia, float), rot_c)
    # coupler: centre of the bar, spin-free angular velocity w' = e × (B' − A')/b
    b = g.coupler_length
    r_k = 0.5 * (k.A + k.B)
    dr_k = 0.5 * (k.dA + k.dB)
    ddr_k = 0.5 * (k.ddA + k.ddB)
    e = (k.B - k.A) / b
    w_k = np.cross(e, k.dB - k.dA) / b
    dw_k = np.cross(e, k.ddB - k.ddA) / b  # (e' × (B' − A') = 0: e' ∥ B' − A')
    i_ax, i_tr = g.coupler_inertia
    i_k = i_tr * np.eye(3)[None] + (i_ax - i_tr) * np.einsum("ni,nj->nij", e, e)
    # rocker: r_G = O_B + cx xb + cy yb + cz ub, with xb' = ψ' yb, yb' = −ψ' xb
    cx, cy, cz = g.rocker_com
    t = cx * k.yb - cy * k.xb
    r_r = np.asarray(g.rocker_axis_point, float) + cx * k.xb + cy * k.yb + cz * ub
    dr_r = k.dpsi[:, None] * t
    ddr_r = k.ddpsi[:, None] * t - (k.dpsi**2)[:, None] * (cx * k.xb + cy * k.yb)
    w_r = k.dpsi[:, None] * ub
    dw_r = k.ddpsi[:, None] * ub
    rot_r = np.stack([k.xb, k.yb, np.broadcast_to(ub, (n, 3))], axis=2)
    i_r = (np.einsum("nij,j,nkj->nik", rot_r, np.asarray(g.rocker_inertia, float), rot_r)
           + g.output_inertia * np.outer(ub, ub)[None])
    return _Bodies((g.crank_mass, g.coupler_mass, g.rocker_mass), (r_c, r_k, r_r), (dr_c, dr_k, dr_r),
                   (ddr_c, ddr_k, ddr_r), (w_c, w_k, w_r), (dw_c, dw_k, dw_r), (i_c, i_k, i_r))


def reduced_inertia(g: MechanismGeometry, theta: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J_red(θ), dJ_red/dθ) [kg·m², kg·m²/rad]: kinetic energy = ½ J_red θ̇² (module docstring)."""
    bd = _bodies(g, linkage_state(g, theta))
    j = np.zeros(bd.r[0].shape[0])
    dj = np.zeros_like(j)
    for m, dr, ddr, w, dw, inertia in zip(bd.m, bd.dr, bd.ddr, bd.w, bd.dw, bd.inertia):
        iw = np.einsum("nij,nj->ni", inertia, w)
        j += m * np.einsum("ni,ni->n", dr, dr) + np.einsum("ni,ni->n", w, iw)
        dj += 2 * m * np.einsum("ni,ni->n", dr, ddr) + 2 * np.einsum("ni,ni->n", dw, iw)
    return j, dj


def potential_energy(g: MechanismGeometry, theta: float | np.ndarray,
                     gravity: tuple[float, float, float] = DEFAULT_GRAVITY) -> np.ndarray:
    """V(θ) = −Σ m g·r_G [J] (zero at the frame origin)."""
    bd = _bodies(g, linkage_state(g, theta))
    gv = np.asarray(gravity, float)
    return cast(np.ndarray, -sum(m * (r @ gv) for m, r in zip(bd.m, bd.r)))


def gravity_torque(g: MechanismGeometry, theta: float | np.ndarray,
                   gravity: tuple[float, float, float] = DEFAULT_GRAVITY) -> np.ndarray:
    """Q_g(θ) = Σ m g·r_G′ = −dV/dθ [N·m]: gravity as a torque on the crank (holding torque = −Q_g)."""
    bd = _bodies(g, linkage_state(g, theta))
    gv = np.asarray(gravity, float)
    return cast(np.ndarray, sum(m * (dr @ gv) for m, dr in zip(bd.m, bd.dr)))


def crank_acceleration(g: MechanismGeometry, theta: float | np.ndarray, omega: float | np.ndarray,
                       torque: float | np.ndarray, rocker_torque: float | np.ndarray = 0.0,
                       gravity: tuple[float, float, float] = DEFAULT_GRAVITY) -> np.ndarray:
    """θ̈ from the Lagrange equation J θ̈ + ½ J′ θ̇² = T + ψ′ T_rocker + Q_g (frictionless)."""
    j, dj = reduced_inertia(g, theta)
    _, dpsi, _ = transmission(g, theta)
    om = np.asarray(omega, float)
    return cast(np.ndarray, (np.asarray(torque, float) + dpsi * np.asarray(rocker_torque, float)
            + gravity_torque(g, theta, gravity) - 0.5 * dj * om * om) / j)


@dataclass(frozen=True)
class BodyState:
    """Pose and velocity of one body's reference point (crank: O_A, rocker: O_B, coupler: its centre)."""

    position: np.ndarray  #: reference point [m]
    rotation: np.ndarray  #: body-to-global rotation matrix (body axes as columns)
    velocity: np.ndarray  #: of the reference point [m/s]
    angular_velocity: np.ndarray  #: global [rad/s]


def body_states(g: MechanismGeometry, theta: float, omega: float) -> dict[str, BodyState]:
    """Consistent pose and velocity of crank, coupler and rocker at (θ, θ̇) (Exudyn initial conditions)."""
    k = linkage_state(g, theta)
    bd = _bodies(g, k)
    ua, ub = g.crank_frame[:, 2], g.rocker_frame[:, 2]
    return {
        "crank": BodyState(np.asarray(g.crank_axis_point, float), np.column_stack([k.xa[0], k.ya[0], ua]),
                           np.zeros(3), omega * ua),
        "coupler": BodyState(bd.r[1][0], coupler_frame(g, theta)[0], omega * bd.dr[1][0], omega * bd.w[1][0]),
        "rocker": BodyState(np.asarray(g.rocker_axis_point, float), np.column_stack([k.xb[0], k.yb[0], ub]),
                            np.zeros(3), omega * k.dpsi[0] * ub),
    }


def joint_speeds(g: MechanismGeometry, theta: float | np.ndarray, omega: float | np.ndarray) -> dict[int, np.ndarray]:
    """w_j: signed relative angular velocity about the shaft axis for the bearings (1, 2: θ̇;
    5, 6: ψ′θ̇); magnitude |ω_body1 − ω_coupler| for the ball joints 3, 4 (no single axis)."""
    k = linkage_state(g, theta)
    bd = _bodies(g, k)
    om = np.asarray(omega, float)
    ua, ub = g.crank_frame[:, 2], g.rocker_frame[:, 2]
    w3 = np.linalg.norm(ua - bd.w[1], axis=1) * np.abs(om)
    w4 = np.linalg.norm(k.dpsi[:, None] * ub - bd.w[1], axis=1) * np.abs(om)
    w56 = k.dpsi * om
    return {1: om * np.ones_like(k.psi), 2: om * np.ones_like(k.psi), 3: w3, 4: w4, 5: w56, 6: w56}


@dataclass(frozen=True)
class InverseDynamics:
    """Result of `inverse_dynamics` at one (θ, θ̇, θ̈)."""

    torque: float  #: drive torque on the crank that produces θ̈ [N·m]
    forces: dict[int, np.ndarray]  #: global force on the marker-0 body of joint j [N]
    forces_local: dict[int, np.ndarray]  #: the same in the joint frame J0 (z = joint axis) [N]
    radial: dict[int, float]  #: Fr_j = √(Fx² + Fy²) in J0 [N]
    axial: dict[int, float]  #: Fa_j = |Fz| in J0, shaft loads split by axial_split_* [N]
    residual: float  #: max |A x − b| of the Newton–Euler system (consistency check) [N or N·m]


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def inverse_dynamics(g: MechanismGeometry, theta: float, omega: float, alpha: float, rocker_torque: float = 0.0,
                     gravity: tuple[float, float, float] = DEFAULT_GRAVITY) -> InverseDynamics:
    """Newton–Euler joint reactions and drive torque at crank angle θ, speed θ̇ = ω, acceleration
    θ̈ = α, with an external torque ``rocker_torque`` on the rocker about +u_b (frictionless)."""
    k = linkage_state(g, theta)
    bd = _bodies(g, k)
    gv = np.asarray(gravity, float)
    e_c, f_c = g.crank_frame, g.rocker_frame
    ua, ub = e_c[:, 2], f_c[:, 2]
    pts = g.bearing_points()
    A, B = k.A[0], k.B[0]
    rhs = []
    for i in range(3):
        a_g = bd.ddr[i][0] * omega**2 + bd.dr[i][0] * alpha
        w = bd.w[i][0] * omega
        al = bd.dw[i][0] * omega**2 + bd.w[i][0] * alpha
        inertia = bd.inertia[i][0]
        rhs.append(np.concatenate([bd.m[i] * (a_g - gv), inertia @ al + np.cross(w, inertia @ w)]))
    b = np.concatenate(rhs)
    b[15:18] -= rocker_torque * ub  # known external torque on the rocker goes to the right-hand side
    # unknowns: F1(0:3) F2(3:5, along e1 e2) F3(5:8) F4(8:11) F5(11:13, along f1 f2) F6(13:16) T(16)
    M = np.zeros((18, 17))
    e12, f12 = e_c[:, :2], f_c[:, :2]
    gc, gk, gr = bd.r[0][0], bd.r[1][0], bd.r[2][0]
    eye = np.eye(3)
    # crank (body 1 of joints 1, 2, 3: receives −F_j)
    M[0:3, 0:3], M[0:3, 3:5], M[0:3, 5:8] = -eye, -e12, -eye
    M[3:6, 0:3] = -_skew(pts[1] - gc)
    M[3:6, 3:5] = -_skew(pts[2] - gc) @ e12
    M[3:6, 5:8] = -_skew(A - gc)
    M[3:6, 16] = ua
    # coupler (body 0 of joints 3, 4: receives +F_j)
    M[6:9, 5:8], M[6:9, 8:11] = eye, eye
    M[9:12, 5:8], M[9:12, 8:11] = _skew(A - gk), _skew(B - gk)
    # rocker (body 1 of joints 4, 5, 6)
    M[12:15, 8:11], M[12:15, 11:13], M[12:15, 13:16] = -eye, -f12, -eye
    M[15:18, 8:11] = -_skew(B - gr)
    M[15:18, 11:13] = -_skew(pts[5] - gr) @ f12
    M[15:18, 13:16] = -_skew(pts[6] - gr)
    x, *_ = np.linalg.lstsq(M, b, rcond=None)
    residual = float(np.max(np.abs(M @ x - b)))
    forces = {1: x[0:3], 2: e12 @ x[3:5], 3: x[5:8], 4: x[8:11], 5: f12 @ x[11:13], 6: x[13:16]}
    cf = coupler_frame(g, theta)[0]
    frames = {1: e_c, 2: e_c, 3: cf[:, [1, 2, 0]], 4: cf[:, [1, 2, 0]], 5: f_c, 6: f_c}
    local = {j: frames[j].T @ forces[j] for j in JOINTS}
    radial = {j: float(np.hypot(local[j][0], local[j][1])) for j in JOINTS}
    axial = {j: abs(float(local[j][2])) for j in JOINTS}
    fa_c, fa_r = axial[1] + axial[2], axial[5] + axial[6]  # all on 1 and 6 in the solution above
    axial[1], axial[2] = g.axial_split_crank * fa_c, (1 - g.axial_split_crank) * fa_c
    axial[6], axial[5] = g.axial_split_rocker * fa_r, (1 - g.axial_split_rocker) * fa_r
    return InverseDynamics(float(x[16]), forces, local, radial, axial, residual)


def check_linkage(g: MechanismGeometry, n: int = 360, min_transmission_deg: float = 1.0) -> LinkageSummary:
    """Validate the data (`MechanismGeometry.validate`), then solve the position problem at ``n``
    crank angles over 2π and return the swing, transmission and reduced-inertia summary.

    Assembly condition (the spatial analogue of Grashof's rule for a full-turning crank): with
    d = A(θ) − O_B, P = d·f₁, Q = d·f₂, R = (|d|² + c² − b²)/(2c), the closure reads
    P cos ψ + Q sin ψ = R, which has a real solution iff |R| ≤ ρ = √(P² + Q²). It must hold for
    every θ; |R| = ρ is a dead point (the transmission angle, between the coupler and the
    rocker-tip velocity, is 0 there and dψ/dθ is unbounded). Raises `LinkageError` naming the
    first crank angle where the linkage does not assemble, where the transmission angle drops
    below ``min_transmission_deg``, or where ψ jumps across ±π (rotate ``rocker_zero``).
    """
    g.validate()
    theta = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    p, q, r = closure_coefficients(g, theta)
    rho = np.hypot(p, q)
    bad = np.nonzero(np.abs(r) > rho)[0]
    if bad.size:
        k = bad[0]
        too = "long" if r[k] > rho[k] else "short"
        raise LinkageError(
            f"the linkage does not assemble at crank angle {math.degrees(theta[k]):.1f}° "
            f"(|R| = {abs(r[k]):.4g} m > ρ = {rho[k]:.4g} m: the rocker cannot reach; coupler "
            f"length {g.coupler_length} m is too {too} for this crank/rocker/offset); "
            f"{bad.size} of {n} angles fail"
        )
    mu = transmission_angle(g, theta)
    k = int(np.argmin(mu))
    if math.degrees(mu[k]) < min_transmission_deg:
        raise LinkageError(
            f"the linkage locks: transmission angle {math.degrees(mu[k]):.2f}° at crank angle "
            f"{math.degrees(theta[k]):.1f}° (dead point; dψ/dθ unbounded)"
        )
    psi = rocker_angle(g, theta)
    jumps = np.abs(np.diff(np.concatenate([psi, psi[:1]])))
    if np.any(jumps > np.pi):
        raise LinkageError("the rocker angle crosses ±π within the swing; rotate rocker_zero")
    _, dpsi, _ = transmission(g, theta)
    jr, _ = reduced_inertia(g, theta)
    return LinkageSummary(float(psi.min()), float(psi.max()), float(dpsi.min()), float(dpsi.max()),
                          float(mu.min()), float(jr.max()))
