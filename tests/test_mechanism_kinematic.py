"""The rapier drive's `kinematic` fidelity (1D, model exchange) against the numpy reference
mechanics of solvers/exudyn/kinematics.py: crank motion, joint loads, stored energy. The crank is
driven at a constant speed w0 through its lossless shaft end (k = 2e4 N·m/rad): the shaft torque
T = k(w0·t − θ) is the reference's drive torque."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bgdsl.compiler.pipeline import compile_model
from bgdsl.energy.ledger import build_ledger
from bgdsl.runner.simulate import run_variant
from solvers.exudyn import kinematics as kin
from solvers.exudyn.geometry import MechanismGeometry

MODEL = Path(__file__).parent / "models" / "mechanism" / "spin_up.bg"
OMEGA0, K_SHAFT = 10.0, 2e4


def shaft_torque(t, theta):
    return K_SHAFT * (OMEGA0 * t - theta)


@pytest.fixture(scope="module")
def run():
    cm = compile_model(MODEL)
    r = run_variant(cm, None)
    assert r.ok
    return cm, r


def reference(t_eval):
    g = MechanismGeometry()

    def rhs(t, y):
        return [y[1], float(kin.crank_acceleration(g, y[0], y[1], shaft_torque(t, y[0]))[0])]
    return g, solve_ivp(rhs, (0, t_eval[-1]), [0.0, OMEGA0], t_eval=t_eval, rtol=1e-10, atol=1e-10, method="DOP853")


@pytest.fixture(scope="module")
def ref(run):
    """The reference solution on the run's output grid, solved once for the module (a few seconds:
    a Python right-hand side at rtol 1e-10)."""
    _cm, r = run
    return reference(r.table["time"].to_numpy())


def test_crank_speed_matches_the_lagrange_equation(run, ref):
    _cm, r = run
    _g, ref = ref
    omega = r.table["mech.crank_speed"].to_numpy()
    # J(θ) is interpolated from 720 points per revolution (cubic Hermite): the speed differs from the
    # exact-kinematics reference by the interpolation error, ~1e-6 relative; 1e-5 leaves margin
    assert np.max(np.abs(omega - ref.y[1])) <= 1e-5 * np.max(np.abs(ref.y[1]))


def test_joint_loads_match_inverse_dynamics(run, ref):
    _cm, r = run
    t = r.table["time"].to_numpy()
    g, ref = ref
    for i in (50, 200, 400):
        theta, omega = ref.y[0][i], ref.y[1][i]
        alpha = float(kin.crank_acceleration(g, theta, omega, shaft_torque(t[i], theta))[0])
        exact = kin.inverse_dynamics(g, theta, omega, alpha)
        for j in (1, 3, 4, 6):
            got = r.table[f"mech.joint{j}.Fr"].to_numpy()[i]
            # loads combine three tabulated curves each interpolated to ~1e-6 of their scale
            assert got == pytest.approx(exact.radial[j], rel=1e-4, abs=1e-3)
        assert r.table["mech.joint1.Fa"].to_numpy()[i] == pytest.approx(exact.axial[1], rel=1e-4, abs=1e-3)


def test_stored_energy_is_kinetic_plus_potential(run, ref):
    cm, r = run
    ledger = build_ledger(cm, r.ode, r.table)
    t = r.table["time"].to_numpy()
    g, ref = ref
    j, _ = kin.reduced_inertia(g, np.array([ref.y[0][0], ref.y[0][-1]]))
    v = kin.potential_energy(g, np.array([ref.y[0][0], ref.y[0][-1]]))
    spring = 0.5 * np.array([shaft_torque(t[0], ref.y[0][0]), shaft_torque(t[-1], ref.y[0][-1])]) ** 2 / K_SHAFT
    energy = 0.5 * j * np.array([ref.y[1][0], ref.y[1][-1]]) ** 2 + v + spring
    mech = next(c for c in ledger.components if c.name == "mech")
    assert mech.stored_J == pytest.approx(energy[1] - energy[0], rel=1e-5)
    # frictionless: the drive's work all ends in kinetic, potential and spring energy (exact ledger, rtol 1e-9)
    assert ledger.balance.relative < 1e-6
    assert mech.dissipated_J == 0.0
