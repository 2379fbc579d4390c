"""Structured Hex8 brick mesh with linear-elastic mass and stiffness matrices, for Exudyn's FEMinterface.

Contract
--------
Exudyn's `exudyn.FEM.FEMinterface` has no mesher (its sources are NGsolve, Abaqus/Ansys exports or a
saved file: `exudyn/FEM.py`, Exudyn 1.13.6). This module fills one from numpy/scipy alone:

* `hex8_box_matrices(dx, dy, dz, E, nu, rho)` — consistent mass and stiffness matrix (24 × 24,
  dof order x₀, y₀, z₀, x₁, …) of one rectangular box element, 2×2×2 Gauss quadrature (exact for
  the mass matrix of a box; the stiffness is the standard fully integrated trilinear element).
* `brick_mesh(L, W, T, nx, ny, nz)` — nodes (n, 3) and connectivity (e, 8) of the box
  [0, L] × [−W/2, W/2] × [−T/2, T/2]; element node order as Abaqus C3D8 (bottom face 0-1-2-3, top
  4-5-6-7), which `FEMinterface.VolumeToSurfaceElements` expects for ``'Hex8'``.
* `brick_matrices(...)` — the assembled sparse (CSR) M and K, 3 dofs per node.
* `brick_fem(...)` — an `FEMinterface` with nodes, elements, M, K and the surface; `add_boundary`
  adds a node set for `ComputeHurtyCraigBamptonModes` / `CreateFFRFReducedOrderObject`.

Only `brick_fem`/`add_boundary` import Exudyn. Material is isotropic linear elastic, Hooke's law
σ = C ε with Voigt order (xx, yy, zz, yz, xz, xy) and engineering shear strains.

Accuracy: fully integrated Hex8 elements are too stiff in bending (parasitic shear, "shear
locking"); the error falls with the element length/thickness ratio and with more elements through
the thickness. A cantilever of square section, 4 × 4 elements through the section and cubic
elements, deflects within 3–5 % of Timoshenko theory (tests/test_exudyn_mechanism.py); the mass
matrix is consistent, so mass, centre of mass and rigid-body inertia of the box are exact.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sps

__all__ = ["add_boundary", "brick_fem", "brick_matrices", "brick_mesh", "hex8_box_matrices"]

# natural coordinates of the 8 nodes (C3D8 order)
_XI = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float)


def elasticity_matrix(E: float, nu: float) -> np.ndarray:
    """Isotropic 6 × 6 Hooke matrix C (Voigt order xx, yy, zz, yz, xz, xy; engineering shear)."""
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    c = np.zeros((6, 6))
    c[:3, :3] = lam
    c[range(3), range(3)] += 2 * mu
    c[range(3, 6), range(3, 6)] = mu
    return c


def hex8_box_matrices(dx: float, dy: float, dz: float, E: float, nu: float,
                      rho: float) -> tuple[np.ndarray, np.ndarray]:
    """(M_e, K_e): consistent mass ∫ρ NᵀN dV and stiffness ∫BᵀCB dV of a dx × dy × dz box element.

    Shape functions N_i = ⅛(1 + ξ_i ξ)(1 + η_i η)(1 + ζ_i ζ); the Jacobian of a box is constant,
    diag(dx, dy, dz)/2, so 2×2×2 Gauss points integrate M exactly and K as usual."""
    c = elasticity_matrix(E, nu)
    jinv = np.diag([2.0 / dx, 2.0 / dy, 2.0 / dz])
    det_j = dx * dy * dz / 8.0
    gp = 1.0 / np.sqrt(3.0)
    ke = np.zeros((24, 24))
    me = np.zeros((24, 24))
    for xi in (-gp, gp):
        for eta in (-gp, gp):
            for zeta in (-gp, gp):
                fx, fy, fz = 1 + _XI[:, 0] * xi, 1 + _XI[:, 1] * eta, 1 + _XI[:, 2] * zeta
                n = 0.125 * fx * fy * fz
                dn = 0.125 * np.column_stack([_XI[:, 0] * fy * fz, _XI[:, 1] * fx * fz, _XI[:, 2] * fx * fy]) @ jinv
                b = np.zeros((6, 24))
                b[0, 0::3], b[1, 1::3], b[2, 2::3] = dn[:, 0], dn[:, 1], dn[:, 2]
                b[3, 1::3], b[3, 2::3] = dn[:, 2], dn[:, 1]  # γ_yz
                b[4, 0::3], b[4, 2::3] = dn[:, 2], dn[:, 0]  # γ_xz
                b[5, 0::3], b[5, 1::3] = dn[:, 1], dn[:, 0]  # γ_xy
                ke += b.T @ c @ b * det_j
                nm = np.kron(n, np.eye(3))  # 3 × 24
                me += rho * nm.T @ nm * det_j
    return me, ke


def brick_mesh(L: float, W: float, T: float, nx: int, ny: int, nz: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (n, 3) and Hex8 connectivity (nx·ny·nz, 8) of [0, L] × [−W/2, W/2] × [−T/2, T/2]."""
    if min(nx, ny, nz) < 1:
        raise ValueError(f"need at least one element per direction, got {(nx, ny, nz)}")
    xs, ys, zs = np.linspace(0, L, nx + 1), np.linspace(-W / 2, W / 2, ny + 1), np.linspace(-T / 2, T / 2, nz + 1)
    x, y, z = np.meshgrid(xs, ys, zs, indexing="ij")
    nodes = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    nid = np.arange(len(nodes)).reshape(nx + 1, ny + 1, nz + 1)
    i, j, k = (a.ravel() for a in np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"))
    conn = np.column_stack([nid[i, j, k], nid[i + 1, j, k], nid[i + 1, j + 1, k], nid[i, j + 1, k],
                            nid[i, j, k + 1], nid[i + 1, j, k + 1], nid[i + 1, j + 1, k + 1], nid[i, j + 1, k + 1]])
    return nodes, conn


def brick_matrices(L: float, W: float, T: float, nx: int, ny: int, nz: int, E: float = 2.1e11, nu: float = 0.3,
                   rho: float = 7850.0) -> tuple[np.ndarray, np.ndarray, sps.csr_matrix, sps.csr_matrix]:
    """(nodes, conn, M, K): the mesh of `brick_mesh` and its assembled CSR matrices (3n × 3n)."""
    nodes, conn = brick_mesh(L, W, T, nx, ny, nz)
    me, ke = hex8_box_matrices(L / nx, W / ny, T / nz, E, nu, rho)  # one element matrix for all
    dofs = (3 * conn[:, :, None] + np.arange(3)).reshape(len(conn), 24)
    rows = np.repeat(dofs, 24, axis=1).ravel()
    cols = np.tile(dofs, (1, 24)).ravel()
    n = 3 * len(nodes)
    k = sps.csr_matrix((np.tile(ke.ravel(), len(conn)), (rows, cols)), shape=(n, n))
    m = sps.csr_matrix((np.tile(me.ravel(), len(conn)), (rows, cols)), shape=(n, n))
    return nodes, conn, m, k


def brick_fem(L: float, W: float, T: float, nx: int, ny: int, nz: int, E: float = 2.1e11, nu: float = 0.3,
              rho: float = 7850.0) -> Any:
    """An `exudyn.FEM.FEMinterface` holding the brick mesh, its M and K and its surface."""
    from exudyn.FEM import FEMinterface

    nodes, conn, m, k = brick_matrices(L, W, T, nx, ny, nz, E, nu, rho)
    fem = FEMinterface()
    fem.nodes = {"Position": nodes}
    fem.elements = [{"Name": "brick", "Hex8": conn}]
    fem.massMatrix, fem.stiffnessMatrix = m, k
    fem.metaData = {"source": f"solvers.exudyn.brick_fem: structured Hex8 {nx}x{ny}x{nz}, "
                              f"E={E:g}, nu={nu:g}, rho={rho:g}"}
    fem.VolumeToSurfaceElements()  # fem.surface (graphics, area weights)
    return fem


def add_boundary(fem: Any, name: str, node_numbers: Any) -> None:
    """Add a ``'boundary'`` node set with uniform weights (one RBE2/RBE3 interface, one
    `MarkerSuperElementRigid` from `CreateFFRFReducedOrderObject`, named ``"<object>:<name>"``)."""
    nn = np.asarray(node_numbers, dtype=int)
    if nn.size == 0:
        raise ValueError(f"boundary {name!r} has no nodes")
    fem.nodeSets.append({"Name": name, "NodeNumbers": nn, "NodeWeights": np.full(nn.size, 1.0 / nn.size),
                         "type": "boundary"})
