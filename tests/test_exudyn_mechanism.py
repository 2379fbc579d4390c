"""The rapier-drive mechanism: numpy kinematics, the Hex8 brick mesher, and the Exudyn units.

What is checked, and against what
---------------------------------
* kinematics: derivatives against finite differences; Newton–Euler drive torque against the
  Lagrange equation; a locking geometry is refused.
* brick_fem: exact mass and rigid-body inertia, stress-free rigid-body modes, exact uniaxial
  stretch, cantilever deflection against Timoshenko beam theory.
* conventions of the Exudyn units (not assumed — measured): DOF, joint frames and the sign of every
  input (drive torque, rocker torque, each joint's friction torque), static reactions against the
  weight, initial loads against Newton–Euler.
* rigid Exudyn model against the numpy model over a driven run; a very stiff flexible coupler
  against the rigid one; energy balance with friction fed back from a Coulomb–viscous law.

The tests use a geometry with 0.5 kg·m² of main-shaft inertia lumped on the crank (the default
crank alone is 0.01 kg·m²; in the co-simulation the main shaft sits behind joint 1), which keeps
the crank speed within ±30 % over a revolution. Simulated times are 0.1–0.2 s, meshes coarse.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

exu = pytest.importorskip("exudyn")

from solvers.cosim.unit import InputPoly  # noqa: E402
from solvers.exudyn import kinematics as K  # noqa: E402
from solvers.exudyn.brick_fem import brick_matrices, hex8_box_matrices  # noqa: E402
from solvers.exudyn.flexible import FlexibleMechanismUnit  # noqa: E402
from solvers.exudyn.geometry import JOINTS, LinkageError, MechanismGeometry  # noqa: E402
from solvers.exudyn.rigid import ENERGY_KEYS, RigidMechanismUnit  # noqa: E402

GEOM = dataclasses.replace(MechanismGeometry(), crank_inertia=(0.25, 0.25, 0.5))
NOGRAV = (0.0, 0.0, 0.0)


def zero_inputs(unit, **values: float) -> dict[str, float]:
    u = dict.fromkeys(unit.inputs, 0.0)
    u.update(values)
    return u


def run(unit, inputs: dict[str, float], t_end: float, h: float, each=None) -> dict[str, float]:
    """initialize with ``inputs`` and step to t_end with them held; ``each(out)`` after every step."""
    out = unit.initialize(0.0, inputs)
    t = 0.0
    for _ in range(round(t_end / h)):
        unit.do_step(t, h, inputs)
        t += h
        out = unit.get_outputs()
        if each is not None:
            each(out)
    return out


# ---------------------------------------------------------------------------------------- kinematics
def test_default_geometry_assembles_with_the_estimated_swing() -> None:
    s = K.check_linkage(MechanismGeometry())
    assert math.degrees(s.swing) == pytest.approx(83.7, abs=0.1)  # estimated 80° (60–90°): docs/loom.md §2
    assert math.degrees(s.transmission_min) > 40.0
    assert s.ratio_max == pytest.approx(-s.ratio_min, rel=1e-3)


def test_a_linkage_that_cannot_turn_round_is_refused() -> None:
    with pytest.raises(LinkageError, match="does not assemble at crank angle"):
        K.check_linkage(dataclasses.replace(MechanismGeometry(), coupler_length=0.10))
    with pytest.raises(LinkageError, match="triangle"):
        K.check_linkage(dataclasses.replace(MechanismGeometry(), rocker_inertia=(0.001, 0.001, 0.01)))


def test_kinematic_derivatives_match_finite_differences() -> None:
    g = MechanismGeometry()
    th = np.linspace(0.0, 2 * np.pi, 73)
    d = 1e-5
    _, dpsi, ddpsi = K.transmission(g, th)
    psi_p, dpsi_p, _ = K.transmission(g, th + d)
    psi_m, dpsi_m, _ = K.transmission(g, th - d)
    np.testing.assert_allclose((psi_p - psi_m) / (2 * d), dpsi, atol=1e-7)
    np.testing.assert_allclose((dpsi_p - dpsi_m) / (2 * d), ddpsi, atol=1e-6)
    j, dj = K.reduced_inertia(g, th)
    np.testing.assert_allclose((K.reduced_inertia(g, th + d)[0] - K.reduced_inertia(g, th - d)[0]) / (2 * d), dj,
                               atol=1e-8)
    v_p, v_m = K.potential_energy(g, th + d), K.potential_energy(g, th - d)
    np.testing.assert_allclose(-(v_p - v_m) / (2 * d), K.gravity_torque(g, th), atol=1e-8)
    assert j.min() > 0


def test_newton_euler_drive_torque_is_the_lagrange_torque() -> None:
    g = MechanismGeometry()
    for th, om, al, tr in [(0.3, 62.8, 150.0, 5.0), (1.7, -20.0, -400.0, 0.0), (4.0, 62.8, 0.0, -30.0)]:
        r = K.inverse_dynamics(g, th, om, al, rocker_torque=tr)
        j, dj = K.reduced_inertia(g, th)
        _, dpsi, _ = K.transmission(g, th)
        t_lagrange = j[0] * al + 0.5 * dj[0] * om**2 - K.gravity_torque(g, th)[0] - dpsi[0] * tr
        assert r.torque == pytest.approx(t_lagrange, rel=1e-9, abs=1e-9)
        assert r.residual < 1e-8 * max(1.0, max(r.radial.values()))
        assert r.axial[2] == 0.0 and r.axial[5] == 0.0  # locating/non-locating: all on 1 and 6


# ---------------------------------------------------------------------------------------- brick FEM
L_B, S_B, E_B, NU_B, RHO_B = 0.2, 0.02, 2.1e11, 0.3, 7850.0


def test_brick_mass_matrix_gives_the_exact_mass_and_inertia() -> None:
    nodes, _, m, _ = brick_matrices(L_B, S_B, S_B, 6, 2, 2, E_B, NU_B, RHO_B)
    mass = RHO_B * L_B * S_B * S_B
    ones_x = np.zeros(m.shape[0])
    ones_x[0::3] = 1.0
    assert ones_x @ m @ ones_x == pytest.approx(mass, rel=1e-12)
    # rigid rotation about the bar axis (x) through the centre line: u = e_x × r = (0, −z, y)
    u = np.zeros(m.shape[0])
    u[1::3], u[2::3] = -nodes[:, 2], nodes[:, 1]
    assert u @ m @ u == pytest.approx(mass * (S_B**2 + S_B**2) / 12, rel=1e-12)


def test_brick_rigid_body_motions_are_stress_free() -> None:
    nodes, _, _, k = brick_matrices(L_B, S_B, S_B, 4, 2, 2, E_B, NU_B, RHO_B)
    for w in np.eye(3):  # three rotations (and translations, trivially)
        u = np.cross(w, nodes).ravel()
        assert np.abs(k @ u).max() < 1e-6 * np.abs(k).max() * np.abs(u).max()
    me, ke = hex8_box_matrices(0.01, 0.01, 0.01, E_B, NU_B, RHO_B)
    assert np.allclose(ke, ke.T) and np.allclose(me, me.T)
    assert np.linalg.matrix_rank(ke) == 24 - 6


def _solve(k, f, fixed):
    import scipy.sparse.linalg as spl

    free = np.setdiff1d(np.arange(k.shape[0]), fixed)
    u = np.zeros(k.shape[0])
    u[free] = spl.spsolve(k[free][:, free].tocsc(), f[free])
    return u


def test_brick_uniaxial_stretch_is_exact() -> None:
    nodes, _, _, k = brick_matrices(L_B, S_B, S_B, 10, 2, 2, E_B, NU_B, RHO_B)
    x, y, z = nodes.T
    tip = np.nonzero(np.isclose(x, L_B))[0]
    fixed = np.concatenate([3 * np.nonzero(np.isclose(x, 0))[0], 3 * np.nonzero(np.isclose(y, 0))[0] + 1,
                            3 * np.nonzero(np.isclose(z, 0))[0] + 2])  # symmetry planes: free contraction
    p = 1000.0
    # consistent nodal loads of a uniform traction on the 2×2 end face: corner 1/16, edge 1/8, centre 1/4
    edge_y = np.isclose(np.abs(y[tip]), S_B / 2)
    edge_z = np.isclose(np.abs(z[tip]), S_B / 2)
    f = np.zeros(k.shape[0])
    f[3 * tip] = p / 4 * np.where(edge_y, 0.5, 1.0) * np.where(edge_z, 0.5, 1.0)
    assert f.sum() == pytest.approx(p)
    u = _solve(k, f, fixed)
    assert u[3 * tip].mean() == pytest.approx(p * L_B / (E_B * S_B * S_B), rel=1e-9)


def test_brick_cantilever_deflection_within_a_few_percent_of_timoshenko() -> None:
    """Tip load P on a clamped square bar: δ = PL³/(3EI) + PL/(κGA), κ = 10(1+ν)/(12+11ν). Fully
    integrated Hex8 is too stiff in bending (shear locking); with 60×4×4 elements it is 2.9 % stiff,
    and the error falls with refinement."""
    p = 100.0
    inertia, g_mod, area = S_B**4 / 12, E_B / (2 * (1 + NU_B)), S_B * S_B
    kappa = 10 * (1 + NU_B) / (12 + 11 * NU_B)
    exact = p * L_B**3 / (3 * E_B * inertia) + p * L_B / (kappa * g_mod * area)
    ratios = []
    for mesh in [(20, 2, 2), (60, 4, 4)]:
        nodes, _, _, k = brick_matrices(L_B, S_B, S_B, *mesh, E_B, NU_B, RHO_B)
        clamp = np.nonzero(np.isclose(nodes[:, 0], 0))[0]
        tip = np.nonzero(np.isclose(nodes[:, 0], L_B))[0]
        f = np.zeros(k.shape[0])
        f[3 * tip + 2] = -p / len(tip)
        u = _solve(k, f, np.concatenate([3 * clamp, 3 * clamp + 1, 3 * clamp + 2]))
        ratios.append(-u[3 * tip + 2].mean() / exact)
    assert 0.96 < ratios[1] < 1.0
    assert ratios[0] < ratios[1]


# ---------------------------------------------------------------------------------------- conventions
def test_model_has_two_dof_and_starts_on_the_newton_euler_solution() -> None:
    """DOF = crank + idle coupler spin, no redundant constraint; at t0 the loads, speeds and energies
    are those of the numpy model (this also fixes the force convention: on the marker-0 body)."""
    th0, om0, t_in, tr_in = 0.3, 20.0, 15.0, -4.0
    unit = RigidMechanismUnit(geometry=GEOM, theta0=th0, omega0=om0)
    dof = unit.degrees_of_freedom()
    assert dof["degreeOfFreedom"] == 2 and dof["redundantConstraints"] == 0
    out = unit.initialize(0.0, zero_inputs(unit, T_crank=t_in, T_rocker=tr_in))
    al = K.crank_acceleration(GEOM, th0, om0, t_in, tr_in)[0]
    ref = K.inverse_dynamics(GEOM, th0, om0, al, rocker_torque=tr_in)
    scale = max(ref.radial.values())  # Exudyn solves to a relative Newton tolerance of 1e-8
    for j in JOINTS:
        assert out[f"Fr_{j}"] == pytest.approx(ref.radial[j], abs=1e-6 * scale)
        assert out[f"Fa_{j}"] == pytest.approx(ref.axial[j], abs=1e-6 * scale)
    w = K.joint_speeds(GEOM, th0, om0)
    for j in JOINTS:
        assert out[f"w_{j}"] == pytest.approx(float(w[j][0]), rel=1e-9)
    assert out["KE"] == pytest.approx(0.5 * K.reduced_inertia(GEOM, th0)[0][0] * om0**2, rel=1e-10)
    assert out["PE"] == pytest.approx(K.potential_energy(GEOM, th0)[0], rel=1e-10)
    assert out["psi_rocker"] == pytest.approx(K.rocker_angle(GEOM, th0)[0], abs=1e-12)
    assert set(ENERGY_KEYS) == set(unit.energy())


def test_positive_torques_accelerate_in_the_positive_sense() -> None:
    """T_crank > 0 turns the crank about +u_a; T_rocker > 0 about +u_b, i.e. like ψ′·T_rocker on the
    crank. Gravity off, from rest, 5 ms: θ̇ ≈ T_eff t / J_red."""
    h, n = 1e-3, 5
    for kw, t_eff in [({"T_crank": 10.0}, 10.0),
                      ({"T_rocker": 10.0}, 10.0 * K.transmission(GEOM, 0.3)[1][0])]:
        unit = RigidMechanismUnit(geometry=GEOM, theta0=0.3, omega0=0.0, gravity=NOGRAV)
        out = run(unit, zero_inputs(unit, **kw), n * h, h)
        expected = t_eff * n * h / K.reduced_inertia(GEOM, 0.3)[0][0]
        assert out["omega_crank"] == pytest.approx(expected, rel=2e-3)
        assert (out["theta_crank"] - 0.3) * expected > 0


@pytest.mark.parametrize("j", list(JOINTS))
def test_positive_friction_torque_decelerates_the_relative_rotation(j: int) -> None:
    """Tf_j > 0 must oppose the relative rotation of joint j: on the 1-DOF mechanism it acts as the
    generalized force −Tf_j·∂w_j/∂θ̇ on the crank, and the energy it takes (against the frictionless
    run) is the friction work the unit books. Measured over 2 ms from θ̇ = 20 rad/s, gravity off.

    Bearings: ∂w/∂θ̇ = 1 (joints 1, 2) or ψ′ (5, 6; here ψ̇ < 0, so Tf > 0 *accelerates* the crank
    and the booked work is negative — the sign follows w_j). Ball joints: the coupler's idle spin has
    almost no inertia, so within ~0.3 ms it settles where the friction torque has no component along
    the coupler; only ω_⊥ (the part of ω_rel normal to the coupler) then slips, and the effect lies
    between Tf|ω_⊥|²/|ω_rel| (settled spin) and Tf|ω_rel| (spin not yet moving), per unit θ̇."""
    th0, om0, tf, h, n = 0.3, 20.0, 2.0, 1e-3, 2
    base = RigidMechanismUnit(geometry=GEOM, theta0=th0, omega0=om0, gravity=NOGRAV)
    b = run(base, zero_inputs(base), n * h, h)
    unit = RigidMechanismUnit(geometry=GEOM, theta0=th0, omega0=om0, gravity=NOGRAV)
    out = run(unit, zero_inputs(unit, **{f"Tf_{j}": tf}), n * h, h)
    j_red = K.reduced_inertia(GEOM, th0)[0][0]
    dw = out["omega_crank"] - b["omega_crank"]
    w_j = float(K.joint_speeds(GEOM, th0, om0)[j][0])
    if j in (3, 4):
        st, k = K.body_states(GEOM, th0, om0), K.linkage_state(GEOM, th0)
        e = (k.B[0] - k.A[0]) / GEOM.coupler_length
        w_rel = st["crank" if j == 3 else "rocker"].angular_velocity - st["coupler"].angular_velocity
        w_perp = w_rel - (w_rel @ e) * e
        no_spin = -tf * w_j / om0 / j_red * n * h
        settled = -tf * (w_perp @ w_perp) / w_j / om0 / j_red * n * h
        assert no_spin * 1.01 < dw < settled * 0.97
    else:
        assert dw == pytest.approx(-tf * (w_j / om0) / j_red * n * h, rel=0.01)
    work = unit.energy()[f"friction_work_{j}"]
    assert work * w_j > 0
    energy_taken = (b["KE"] + b["PE"]) - (out["KE"] + out["PE"])
    assert work == pytest.approx(energy_taken, rel=0.02)


def test_static_reactions_sum_to_the_weight() -> None:
    """Held by the static torque −Q_g(θ0), the mechanism stays at rest and the four bearings carry
    its weight: Σ_j R_j F_j = m_total·g (forces on the ground, N), equal to Newton–Euler per joint."""
    th0 = 1.1
    unit = RigidMechanismUnit(geometry=GEOM, theta0=th0, omega0=0.0)
    hold = -K.gravity_torque(GEOM, th0)[0]
    out = run(unit, zero_inputs(unit, T_crank=hold), 0.02, 1e-3)
    assert abs(out["omega_crank"]) < 1e-8
    f = unit.joint_forces()
    ef, ff = GEOM.crank_frame, GEOM.rocker_frame
    total = ef @ (f[1] + f[2]) + ff @ (f[5] + f[6])
    weight = (GEOM.crank_mass + GEOM.coupler_mass + GEOM.rocker_mass) * np.asarray(K.DEFAULT_GRAVITY)
    np.testing.assert_allclose(total, weight, atol=1e-6 * np.linalg.norm(weight))  # Newton tolerance
    ref = K.inverse_dynamics(GEOM, th0, 0.0, 0.0)
    for j in JOINTS:
        assert out[f"Fr_{j}"] == pytest.approx(ref.radial[j], abs=1e-5 * np.linalg.norm(weight))
        assert out[f"Fa_{j}"] == pytest.approx(ref.axial[j], abs=1e-5 * np.linalg.norm(weight))


def test_axial_split_only_relabels_the_shaft_load() -> None:
    g2 = dataclasses.replace(GEOM, axial_split_crank=0.3, axial_split_rocker=0.6)
    outs = []
    for g in (GEOM, g2):
        unit = RigidMechanismUnit(geometry=g, theta0=0.3, omega0=30.0)
        outs.append(run(unit, zero_inputs(unit, T_crank=20.0), 0.01, 1e-3))
    a, b = outs
    assert b["omega_crank"] == a["omega_crank"]
    assert b["Fa_1"] == pytest.approx(0.3 * a["Fa_1"]) and b["Fa_2"] == pytest.approx(0.7 * a["Fa_1"])
    assert b["Fa_6"] == pytest.approx(0.6 * a["Fa_6"]) and b["Fa_5"] == pytest.approx(0.4 * a["Fa_6"])
    assert a["Fa_2"] == 0.0 and a["Fa_5"] == 0.0


def test_unit_protocol_details() -> None:
    unit = RigidMechanismUnit(geometry=GEOM, theta0=0.3, omega0=30.0)
    assert unit.inputs[:2] == ("T_crank", "T_rocker") and "Tf_6" in unit.inputs
    assert {"omega_crank", "theta_crank", "Fr_1", "Fa_6", "w_3", "KE"} <= set(unit.outputs)
    assert all(o.startswith(("Fr_", "Fa_")) for _, o in unit.feedthrough)
    assert not unit.can_rollback
    with pytest.raises(NotImplementedError):
        unit.get_state()
    u0 = zero_inputs(unit, T_crank=5.0)
    assert unit.initialize(0.0, u0) == unit.initialize(0.0, u0)  # every initialize starts afresh
    with pytest.raises(ValueError, match="asked to step"):
        unit.do_step(0.5, 1e-3, u0)
    # a linear input is held at its end-of-step value (applied ≈ at mid-step by generalized-α)
    unit.do_step(0.0, 1e-3, {k: InputPoly(v, 2000.0 if k == "T_crank" else 0.0) for k, v in u0.items()})
    other = RigidMechanismUnit(geometry=GEOM, theta0=0.3, omega0=30.0)
    other.initialize(0.0, u0)
    other.do_step(0.0, 1e-3, {**u0, "T_crank": 5.0 + 2000.0 * 1e-3})
    assert unit.get_outputs() == other.get_outputs()


def test_trapezoidal_integrator_repeats_a_step_bit_identically() -> None:
    unit = RigidMechanismUnit(geometry=GEOM, theta0=0.3, omega0=30.0, integrator="trapezoidal")
    assert unit.can_rollback
    u = zero_inputs(unit, T_crank=20.0, Tf_1=1.0, Tf_3=0.5)
    run(unit, u, 0.005, 1e-3)
    state = unit.get_state()
    t = 0.005
    unit.do_step(t, 1e-3, {**u, "T_crank": 50.0})  # a trial step, rejected
    unit.set_state(state)
    unit.do_step(t, 1e-3, u)
    first = (unit.get_outputs(), unit.energy())
    unit.set_state(state)
    unit.do_step(t, 1e-3, u)
    assert (unit.get_outputs(), unit.energy()) == first


# ---------------------------------------------------------------------------------------- rigid vs numpy
def test_rigid_exudyn_agrees_with_the_numpy_model() -> None:
    """Constant drive T = 20 N·m on the crank, T_rocker = −5 N·m, gravity on, θ0 = 0.3, θ̇0 = 30 rad/s,
    0.1 s, no friction. References from the numpy model at Exudyn's own (θ, θ̇):
      speed: the energy integral ½J(θ)θ̇² + V(θ) − Tθ − T_rψ = const;
      loads: Newton–Euler with θ̈ from the Lagrange equation.
    Tolerances are generalized-α (ρ∞ = 0.9) time-integration errors at the step h: the speed error
    is second order (3.4e-4 at 1 ms, 8.6e-5 at 0.5 ms); the loads carry the index-3 start-up
    transient (sign-alternating, ~1 % of the peak load at 1 ms, decaying like 0.9ⁿ), so they are
    compared after 50 steps, where the error is < 0.5 % of the peak load at 1 ms."""
    t_drive, t_rocker, th0, om0 = 20.0, -5.0, 0.3, 30.0
    psi0 = K.rocker_angle(GEOM, th0)[0]

    def energy_integral(th: float, om: float, psi: float) -> float:
        return (0.5 * K.reduced_inertia(GEOM, th)[0][0] * om**2 + K.potential_energy(GEOM, th)[0]
                - t_drive * th - t_rocker * psi)

    e0 = energy_integral(th0, om0, psi0)
    def compare(out: dict[str, float], speed: list, loads: list, peaks: list) -> None:
        th, om, psi = out["theta_crank"], out["omega_crank"], out["psi_rocker"]
        j_red = K.reduced_inertia(GEOM, th)[0][0]
        v = K.potential_energy(GEOM, th)[0]
        om_ref = math.sqrt(2 * (e0 - v + t_drive * th + t_rocker * psi) / j_red)
        speed.append(abs(om - om_ref) / om_ref)
        al = K.crank_acceleration(GEOM, th, om, t_drive, t_rocker)[0]
        ref = K.inverse_dynamics(GEOM, th, om, al, rocker_torque=t_rocker)
        loads.append([out[f"Fr_{j}"] - ref.radial[j] for j in JOINTS]
                     + [out[f"Fa_{j}"] - ref.axial[j] for j in JOINTS])
        peaks.append(max(ref.radial.values()))

    errs = {}
    for h in (1e-3, 0.5e-3):
        unit = RigidMechanismUnit(geometry=GEOM, theta0=th0, omega0=om0)
        speed, loads, peaks = [], [], []
        run(unit, zero_inputs(unit, T_crank=t_drive, T_rocker=t_rocker), 0.1, h,
            lambda o, s=speed, f=loads, p=peaks: compare(o, s, f, p))
        n = len(loads)
        errs[h] = (max(speed), np.abs(np.array(loads[n // 2:])).max() / max(peaks))
    assert errs[1e-3][0] < 1e-3
    assert errs[0.5e-3][0] < errs[1e-3][0] / 3  # second order
    assert errs[1e-3][1] < 5e-3
    assert errs[0.5e-3][1] < errs[1e-3][1]


# ---------------------------------------------------------------------------------------- shaft drive
def shaft_reference(g, th0: float, w_d: float, k: float, d: float, t_eval: np.ndarray):
    """The crank driven at the constant speed w_d through a shaft end (k, d) that starts untwisted:
    J(θ)θ̈ + ½J′θ̇² = T + Q_g, T = k(θ₀ + w_d·t − θ) + d(w_d − θ̇) (numpy Lagrange model, DOP853)."""
    from scipy.integrate import solve_ivp

    def torque(t, th, om):
        return k * (th0 + w_d * t - th) + d * (w_d - om)

    def rhs(t, y):
        return [y[1], float(K.crank_acceleration(g, y[0], y[1], torque(t, y[0], y[1]))[0])]
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), [th0, w_d], t_eval=t_eval, rtol=1e-10, atol=1e-10, method="DOP853")
    return sol, torque


def test_shaft_drive_ports_and_bad_parameters() -> None:
    unit = RigidMechanismUnit(geometry=GEOM, omega0=30.0, shaft_stiffness=2e4, shaft_damping=5.0)
    assert unit.inputs[:2] == ("omega_shaft", "T_rocker") and "T_crank" not in unit.inputs
    assert "T_shaft" in unit.outputs and ("omega_shaft", "T_shaft") in unit.feedthrough
    for bad in ({"shaft_stiffness": -1.0}, {"shaft_stiffness": 1e4, "shaft_damping": -1.0},
                {"shaft_stiffness": float("nan")}):
        with pytest.raises(ValueError, match="shaft_stiffness"):
            RigidMechanismUnit(geometry=GEOM, **bad)


def test_shaft_driven_crank_agrees_with_the_lagrange_model() -> None:
    """Drive speed 62.8 rad/s through k = 2e4 N·m/rad, d = 50 N·m·s/rad (GEOM: crank 0.5 kg·m², the
    shaft mode at ~200 rad/s, ζ ≈ 0.25; the crank speed swings by ±15 %), gravity on, two
    revolutions over 0.2 s — past θ − θ₀ = ±π, where a connector without its data node would jump
    by 2πk. The speed error is generalized-α's, second order: measured 2.0e-3 of the drive speed at
    1 ms and 4.9e-4 at 0.5 ms (at d = 5, ζ ≈ 0.03, the resonant swing makes it 3.0e-2 and 7.6e-3);
    bounds 2× the 1 ms value and the convergence. T_shaft is k·x + d·ẋ of the unit's own state
    exactly (x = φ_d − θ, φ_d = θ₀ + w_d·t)."""
    th0, w_d, k, d = 0.3, 62.8, 2e4, 50.0
    errs = {}
    for h in (1e-3, 0.5e-3):
        unit = RigidMechanismUnit(geometry=GEOM, theta0=th0, omega0=w_d, shaft_stiffness=k, shaft_damping=d)
        u = zero_inputs(unit, omega_shaft=w_d)
        t_eval = h * np.arange(1, round(0.2 / h) + 1)
        ref, torque = shaft_reference(GEOM, th0, w_d, k, d, t_eval)
        outs = []
        run(unit, u, 0.2, h, outs.append)
        om = np.array([o["omega_crank"] for o in outs])
        errs[h] = float(np.max(np.abs(om - ref.y[1]))) / w_d
        for o, t in zip(outs[::50], t_eval[::50]):
            assert o["T_shaft"] == pytest.approx(torque(t, o["theta_crank"], o["omega_crank"]), rel=1e-9, abs=1e-9)
        assert outs[-1]["theta_crank"] - th0 > 3 * math.pi  # past +π and +3π
    assert errs[1e-3] < 4e-3
    assert errs[0.5e-3] < errs[1e-3] / 3


def test_shaft_drive_energy_balance_books_spring_and_damper() -> None:
    """Drive work at the shaft end = Δ(KE + PE + ½k x²) + damper work + friction + residual, with
    the Coulomb–viscous joint friction fed back as in the torque-driven test, 1 ms steps, 0.2 s:
    |residual| < 0.5 % of the drive work (as the torque-driven bound) for GEOM with k = 2e4,
    d = 50 (a resolved 0.2 kHz mode; measured 0.14 %) and for the loom's stiff shaft end, 3e5 N·m/rad
    on the bare crank (a 0.8 kHz mode that 1 ms steps do not resolve, stable because Exudyn
    integrates the connector implicitly; measured 0.025 %)."""
    def balance(unit, t_end: float) -> tuple[float, float]:
        stored0 = unit.initialize(0.0, zero_inputs(unit, omega_shaft=62.8))
        e = energy_run(unit, 1e-3, t_end=t_end, drive={"omega_shaft": 62.8})
        fric = sum(e[f"friction_work_{j}"] for j in JOINTS)
        assert e["strain"] > 0 and e["damping_work"] > 0 and fric > 0
        d_stored = e["_KE+PE"] + e["strain"] - (stored0["KE"] + stored0["PE"])
        assert e["drive_work"] - d_stored - fric - e["damping_work"] == pytest.approx(
            e["residual"], abs=1e-9 * e["drive_work"])
        return e["residual"], e["drive_work"]

    def unit(geometry, k: float, d: float) -> RigidMechanismUnit:
        return RigidMechanismUnit(geometry=geometry, theta0=0.3, omega0=62.8, shaft_stiffness=k, shaft_damping=d)

    for geometry, k, d in ((GEOM, 2e4, 50.0), (MechanismGeometry(), 3e5, 40.0)):
        residual, work = balance(unit(geometry, k, d), 0.2)
        assert abs(residual) < 5e-3 * work


def test_shaft_drive_repeats_a_step_bit_identically_with_the_trapezoidal_rule() -> None:
    unit = RigidMechanismUnit(geometry=GEOM, theta0=0.3, omega0=30.0, integrator="trapezoidal",
                              shaft_stiffness=2e4, shaft_damping=5.0)
    u = zero_inputs(unit, omega_shaft=30.0, Tf_1=1.0)
    run(unit, u, 0.005, 1e-3)
    state = unit.get_state()
    unit.do_step(0.005, 1e-3, {**u, "omega_shaft": 40.0})  # a trial step, rejected
    unit.set_state(state)
    unit.do_step(0.005, 1e-3, u)
    first = (unit.get_outputs(), unit.energy())
    unit.set_state(state)
    unit.do_step(0.005, 1e-3, u)
    assert (unit.get_outputs(), unit.energy()) == first


# ---------------------------------------------------------------------------------------- flexible
def test_a_very_stiff_flexible_coupler_reproduces_the_rigid_one() -> None:
    """E ×100 (modes at ≈ 30 kHz), coarse 10×2×2 mesh, 2 eigenmodes, no Rayleigh damping; same run as
    the rigid one (T = 20 N·m, θ̇0 = 30 rad/s, 0.1 s at 1 ms). The flexible model starts undeformed,
    so its loads begin with an elastic transient, damped by generalized-α (ρ∞ = 0.7): the loads are
    compared over the second half. Tolerances: speed 1e-4 relative (measured 6e-5), loads 1 % of the
    peak (measured 0.39 %: residual elastic ringing at 1 ms plus the rigid model's own transient)."""
    kw = {"geometry": GEOM, "theta0": 0.3, "omega0": 30.0}
    rigid = RigidMechanismUnit(**kw)
    flex = FlexibleMechanismUnit(youngs_modulus=2.1e13, mesh=(10, 2, 2), n_modes=2, stiffness_damping=0.0, **kw)
    assert flex.n_coordinates == 6 + 2
    dof = flex.degrees_of_freedom()
    assert dof["degreeOfFreedom"] == 2 + flex.n_coordinates and dof["redundantConstraints"] == 0
    hist = {}
    for name, unit in (("rigid", rigid), ("flex", flex)):
        rows = []
        run(unit, zero_inputs(unit, T_crank=20.0), 0.1, 1e-3,
            lambda o, rows=rows: rows.append([o["omega_crank"]] + [o[f"F{c}_{j}"] for c in "ra" for j in JOINTS]))
        hist[name] = np.array(rows)
    r, f = hist["rigid"], hist["flex"]
    assert np.abs(f[:, 0] - r[:, 0]).max() / np.abs(r[:, 0]).max() < 1e-4
    n = len(r)
    assert np.abs(f[n // 2:, 1:] - r[n // 2:, 1:]).max() / np.abs(r[:, 1:]).max() < 1e-2
    e = flex.energy()
    assert 0 <= e["strain"] < 1e-6 * e["kinetic"]


# ---------------------------------------------------------------------------------------- energy balance
def coulomb_viscous(out: dict[str, float], mu: float = 0.05, r_bearing: float = 0.02, r_thrust: float = 0.03,
                    r_ball: float = 0.012, c: float = 0.01, w_eps: float = 0.5) -> dict[str, float]:
    """Tf_j = M_j·tanh(w_j/w_eps) + c·w_j, M = μ (r F_r + r_a F_a) (bearings), μ r_ball |F| (balls)."""
    tf = {}
    for j in JOINTS:
        fr, fa, w = out[f"Fr_{j}"], out[f"Fa_{j}"], out[f"w_{j}"]
        m = mu * r_ball * math.hypot(fr, fa) if j in (3, 4) else mu * (r_bearing * fr + r_thrust * fa)
        tf[f"Tf_{j}"] = m * math.tanh(w / w_eps) + c * w
    return tf


def energy_run(unit, h: float, t_end: float = 0.2, drive: dict | None = None) -> dict[str, float]:
    """Motor T = 300(1 − ω/70) N·m (or the fixed inputs ``drive``) and Coulomb–viscous friction,
    both from the last outputs (ZOH)."""
    def inputs(out: dict) -> dict:
        d = drive if drive is not None else {"T_crank": 300.0 * (1 - out["omega_crank"] / 70.0)}
        return {**d, "T_rocker": 0.0, **coulomb_viscous(out)}

    out = unit.initialize(0.0, {**dict.fromkeys(unit.inputs, 0.0), **(drive or {})})
    out = unit.initialize(0.0, inputs(out))  # start with the first step's inputs
    t = 0.0
    for _ in range(round(t_end / h)):
        u = inputs(out)
        unit.do_step(t, h, u)
        t += h
        out = unit.get_outputs()
    e = unit.energy()
    e["_KE+PE"] = out["KE"] + out["PE"]
    return e


def test_energy_balance_closes_with_friction_feedback() -> None:
    """drive work = ΔKE + ΔPE + Σ friction work (+ residual): |residual| < 0.5 % of the drive work at a
    1 ms macro step (measured 0.07 %), and smaller at 0.5 ms (0.017 %: second order)."""
    res = {}
    for h in (1e-3, 0.5e-3):
        unit = RigidMechanismUnit(geometry=GEOM, theta0=0.3, omega0=60.0)
        stored0 = unit.initialize(0.0, dict.fromkeys(unit.inputs, 0.0))
        e = energy_run(unit, h)
        d_stored = e["_KE+PE"] - (stored0["KE"] + stored0["PE"])
        fric = sum(e[f"friction_work_{j}"] for j in JOINTS)
        assert all(e[f"friction_work_{j}"] > 0 for j in JOINTS)
        assert e["drive_work"] > 0 and fric > 0.5 * e["drive_work"]  # a real test: friction matters
        assert e["drive_work"] - d_stored - fric == pytest.approx(e["residual"], abs=1e-9 * e["drive_work"])
        res[h] = abs(e["residual"]) / e["drive_work"]
    assert res[1e-3] < 5e-3
    assert res[0.5e-3] < res[1e-3] / 2


def test_work_is_booked_with_the_load_the_integrator_applied() -> None:
    """Alternating ±200 N·m on the crank every 1 ms step: generalized-α applies ~9 % of each jump one
    step late. Booked with the held values the drive work would even have the wrong sign here; the
    unit books the filtered load (residual small) and reports the difference as hold_defect."""
    unit = RigidMechanismUnit(geometry=GEOM, theta0=0.3, omega0=60.0)
    u = zero_inputs(unit)
    unit.initialize(0.0, u)
    t, held = 0.0, 0.0
    for i in range(50):
        torque = 200.0 * (-1) ** i
        theta = unit.get_outputs()["theta_crank"]
        unit.do_step(t, 1e-3, {**u, "T_crank": torque})
        t += 1e-3
        held += torque * (unit.get_outputs()["theta_crank"] - theta)
    e = unit.energy()
    d_stored = e["supplied"] - e["dissipated"] - e["residual"]
    assert abs(e["residual"]) < 0.05 * abs(d_stored)
    assert abs(held - d_stored) > 10 * abs(e["residual"])
    assert e["hold_defect"] == pytest.approx(held - e["drive_work"], rel=1e-9)


def test_flexible_energy_balance_includes_strain_and_damping() -> None:
    unit = FlexibleMechanismUnit(geometry=GEOM, theta0=0.3, omega0=60.0, mesh=(10, 2, 2), n_modes=2)
    e = energy_run(unit, 1e-3, t_end=0.1)
    assert e["damping_work"] > 0 and e["strain"] > 0
    assert abs(e["residual"]) < 5e-3 * e["drive_work"]


def test_runs_under_the_cosim_master_and_its_bond_energy_matches() -> None:
    """A 1-D main shaft (J = 2 kg·m², motor line, torsion spring 2e4 N·m/rad + damper to the crank)
    as an `OdeUnit`, co-simulated with the rigid unit by `solvers.cosim.master.Master` (Gauss–Seidel,
    mechanism first: it has no feedthrough to θ, ω). The master's mechanism-side view of the shaft
    bond, ∫T·ω from the polynomials it sent, must equal what the unit booked as delivered:
    drive_work + hold_defect (the latter is what generalized-α did not apply of the held input; it
    is large at k = 0 for this stiff shaft and small at k = 1), and the unit's own balance closes."""
    from solvers.cosim.master import Master, PowerBond
    from solvers.cosim.unit import OdeUnit

    jm, ks, cs = 2.0, 2e4, 5.0

    def rhs(t, x, u):
        return [x[1], (300 * (1 - x[1] / 70) - ks * (x[0] - u[0]) - cs * (x[1] - u[1])) / jm]

    def out(t, x, u):
        return [ks * (x[0] - u[0]) + cs * (x[1] - u[1]), 0.0]

    defects = {}
    for k in (0, 1):
        mech = RigidMechanismUnit("mech", geometry=GEOM, omega0=62.8)
        shaft = OdeUnit("shaft", rhs, [0.0, 62.8], inputs=["theta", "omega"], outputs=["T", "zero"],
                        output_map=out, feedthrough=[("theta", "T"), ("omega", "T")])
        conns = ["mech.theta_crank -> shaft.theta", "mech.omega_crank -> shaft.omega", "shaft.T -> mech.T_crank",
                 "shaft.zero -> mech.T_rocker", *(f"shaft.zero -> mech.Tf_{j}" for j in JOINTS)]
        bond = PowerBond(effort=("shaft", "T"), flow=("mech", "omega_crank"))
        res = Master([mech, shaft], conns, sequence=["mech", "shaft"], extrapolation=k, power_bonds=[bond]).run(
            0.0, 0.05, 1e-3)
        assert res.ok, res.failure
        e = mech.energy()
        e_b = float(np.asarray(res.energy[bond.label].e_b)[-1])
        delivered = e["drive_work"] + e["hold_defect"]
        assert e_b == pytest.approx(delivered, abs=0.01 * max(abs(e_b), abs(e["drive_work"])))
        assert abs(e["residual"]) < 5e-3 * abs(e["drive_work"]) + 0.5
        defects[k] = abs(e["hold_defect"])
    assert defects[1] < 0.2 * defects[0]


# ---------------------------------------------------------------------------------------- benchmark
def test_mechanism_benchmark_smoke() -> None:
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "mechanism.py"
    proc = subprocess.run([sys.executable, str(script), "--smoke"], capture_output=True, text=True, timeout=300,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "macro steps/s" in proc.stdout
