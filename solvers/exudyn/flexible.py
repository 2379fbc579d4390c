"""`FlexibleMechanismUnit`: the rapier drive with an elastic coupler, reduced by Hurty–Craig–Bampton modes.

Contract
--------
Same ports, conventions, stepping and energy bookkeeping as `solvers.exudyn.rigid.RigidMechanismUnit`
(read its module docstring); only the coupler differs. It is a floating-frame body
(`ObjectFFRFreducedOrder`, created by ``mbs.CreateFFRFReducedOrderObject``) whose modal basis comes
from `FEMinterface.ComputeHurtyCraigBamptonModes` on a structured Hex8 mesh of the square bar
(`solvers.exudyn.brick_fem`, numpy/scipy only): RBE2 interfaces on the two end faces (the ball-joint
centres A at x = 0 and B at x = b are the face centres), giving 6 static interface modes plus
``n_modes`` fixed-interface eigenmodes. The mesh and the modes are computed once in the constructor
and reused by every `initialize`. No prints, no files, no ``bgdsl``.

Physics added to the rigid model
    The coupler stores strain energy U = ½ qᵀ K_r q (K_r = Ψᵀ K Ψ, q the modal coordinates) and,
    with ``stiffness_damping`` β, dissipates q̇ᵀ (β K_r) q̇ (Rayleigh, stiffness-proportional;
    ζ_i = β ω_i / 2). Both enter `energy()` ("strain", "damping_work"). The ball joints now sit on
    two different interface frames, so ω_rel of joints 3 and 4 uses the interface marker's angular
    velocity, and the joint frames J0 of 3 and 4 follow the deformed end faces.
    The coupler's gravity potential uses its deformed centre of mass.

Axial split on the shafts. The ambiguity of the rigid model (two bearings on one shaft) is *not*
removed here: the elastic body is the coupler, while crank and rocker shafts stay rigid, so the
axial load of a shaft is again reported through ``geometry.axial_split_*`` exactly as in the rigid
unit. What an elastic model does determine is a split between two axially *locating* bearings on an
elastic shaft (shaft/bearing compliance); that would need the shafts as flexible bodies, which this
unit does not model. The coupler flexibility changes the joint loads only through the (small)
elastic deformation of the coupler.

Initial state: the frame starts with the rigid-body velocities of `kinematics.body_states` (frame
origin = A), the modal coordinates undeformed and at rest; the elastic modes then start with a small
transient (the static deflection under the initial inertia loads), numerically damped by
generalized-α (ρ∞ < 1) and by β.

Cost: mesh + HCB modes ≈ 0.05–0.3 s in the constructor; the modes lie at kHz, far above the 1 ms
exchange rate, so one macro step costs a few times the rigid one (benchmarks/mechanism.py).
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np

from solvers.exudyn import kinematics
from solvers.exudyn.brick_fem import add_boundary, brick_fem
from solvers.exudyn.geometry import MechanismGeometry
from solvers.exudyn.rigid import OVT, MechanismUnitBase, _Items

__all__ = ["FlexibleMechanismUnit"]


class FlexibleMechanismUnit(MechanismUnitBase):
    """The rapier drive with an HCB-reduced elastic coupler (square steel bar, Hex8 mesh).

    Parameters (in addition to `MechanismUnitBase`)
    ----------
    youngs_modulus : E of the coupler [Pa] (steel 2.1e11; ×1000 for a "stiff" check).
    poissons_ratio : ν [-].
    n_modes : number of fixed-interface eigenmodes in the HCB basis (plus 6 static modes).
    mesh : Hex8 elements (along the coupler, across, through); the default (20, 2, 2) is coarse —
        fully integrated Hex8 is too stiff in bending on coarse meshes (see `brick_fem`), which is
        acceptable for an interface-load model, not for stresses.
    stiffness_damping : Rayleigh β [s] (D = β K_r).
    spectral_radius : as for the rigid unit, but 0.7 by default: the coupler modes (kHz) are not
        resolved at a 1 ms step, and ρ∞ = 0.9 leaves them ringing in the joint loads (1.3 % off a
        0.05 ms reference at 1 ms, 0.4 % with ρ∞ = 0.7; the speeds agree to 2e-4 either way).
    """

    _coupler_rigid = False

    def __init__(self, name: str = "rapier_drive", geometry: MechanismGeometry | None = None, *,
                 youngs_modulus: float = 2.1e11, poissons_ratio: float = 0.3, n_modes: int = 4,
                 mesh: tuple[int, int, int] = (20, 2, 2), stiffness_damping: float = 1e-5,
                 **kwargs: Any) -> None:
        kwargs.setdefault("spectral_radius", 0.7)
        super().__init__(name, geometry, **kwargs)
        from exudyn.FEM import HCBstaticModeSelection

        if not youngs_modulus > 0:
            raise ValueError(f"youngs_modulus must be positive, got {youngs_modulus!r}")
        if int(n_modes) != n_modes or n_modes < 0:
            raise ValueError(f"n_modes must be a non-negative integer, got {n_modes!r}")
        self.youngs_modulus, self.poissons_ratio = float(youngs_modulus), float(poissons_ratio)
        self.n_modes, self.mesh = int(n_modes), cast("tuple[int, int, int]", tuple(int(m) for m in mesh))
        self.stiffness_damping = float(stiffness_damping)
        g = self.geometry
        b, s = g.coupler_length, g.coupler_section
        fem = brick_fem(b, s, s, *self.mesh, E=self.youngs_modulus, nu=self.poissons_ratio, rho=g.coupler_density)
        x = fem.GetNodePositionsAsArray()
        add_boundary(fem, "jointA", np.nonzero(np.abs(x[:, 0]) < 1e-9 * b)[0])
        add_boundary(fem, "jointB", np.nonzero(np.abs(x[:, 0] - b) < 1e-9 * b)[0])
        nodes, weights = fem.GetBoundaryNodeSetsAsLists()
        fem.ComputeHurtyCraigBamptonModes(boundaryNodesList=nodes, boundaryNodesWeights=weights,
                                          nEigenModes=self.n_modes, useSparseSolver=True,
                                          computationMode=HCBstaticModeSelection.RBE2, verboseMode=False)
        self.fem = fem
        psi = np.asarray(fem.modeBasis["matrix"])  # (3n, modes)
        self.n_coordinates = psi.shape[1]
        self._k_red = psi.T @ (fem.stiffnessMatrix @ psi)
        # centre of mass of the deformed bar: c = (1/m) Σ_n w_n (X_n + u_n), w_n = Σ_m M[3n, 3m]
        m_xx = fem.massMatrix[0::3, 0::3]
        w = np.asarray(m_xx.sum(axis=1)).ravel()
        self._mass = float(w.sum())
        self._com_ref = (w @ x) / self._mass
        self._com_modes = np.stack([w @ psi[d::3, :] for d in range(3)]) / self._mass  # (3, modes)
        self.eigenfrequencies_hz = np.asarray(fem.GetEigenFrequenciesHz(), dtype=float)

    def _add_coupler(self, mbs: Any, it: _Items, state: kinematics.BodyState, A: np.ndarray,
                     B: np.ndarray) -> tuple[Any, Any]:
        # frame origin = mesh origin = A; its velocity from the rigid coupler state at the centre
        v_a = state.velocity + np.cross(state.angular_velocity, A - state.position)
        d = mbs.CreateFFRFReducedOrderObject(
            name="coupler", femInterface=self.fem, referencePosition=list(A),
            referenceRotationMatrix=state.rotation, initialVelocity=list(v_a),
            initialAngularVelocity=list(state.angular_velocity), gravity=list(self.gravity),
            stiffnessProportionalDamping=self.stiffness_damping, showMarkers=False)
        ffrf = d["FFRFReducedOrderObjectDict"]
        it.coupler_bodies = (ffrf["oFFRFreducedOrder"],)
        self._n_frame, self._n_modal = ffrf["nRigidBody"], ffrf["nGenericODE2"]
        return d["coupler:jointA"], d["coupler:jointB"]

    def _modal(self) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(self.mbs.GetNodeOutput(self._n_modal, OVT.Coordinates))
        qd = np.asarray(self.mbs.GetNodeOutput(self._n_modal, OVT.Coordinates_t))
        return q, qd

    def _coupler_energies(self) -> tuple[float, float, float]:
        mbs = self.mbs
        ke = float(mbs.GetObjectOutputBody(self.items.coupler_bodies[0], OVT.KineticEnergy))
        q, _ = self._modal()
        r = np.asarray(mbs.GetNodeOutput(self._n_frame, OVT.Position))
        rot = np.asarray(mbs.GetNodeOutput(self._n_frame, OVT.RotationMatrix)).reshape(3, 3)
        com = r + rot @ (self._com_ref + self._com_modes @ q)
        return ke, -self._mass * float(com @ self._gv), 0.5 * float(q @ self._k_red @ q)

    def _damping_power_step(self, hi: float) -> float:
        """Energy taken by the Rayleigh damping over the internal step just taken: the damping force
        of the implicit step, β K_r q̇_{n+1}, times the modal displacement increment q_{n+1} − q_n
        (the rule that matched the integrator for the ball-joint dampers, see rigid.py)."""
        if self.stiffness_damping == 0.0:
            return 0.0
        q, qd = self._modal()
        work = self.stiffness_damping * float((self._k_red @ qd) @ (q - self._q_last))
        self._q_last: np.ndarray = q
        return work

    def _reset_step_bookkeeping(self) -> None:
        self._q_last = self._modal()[0]
