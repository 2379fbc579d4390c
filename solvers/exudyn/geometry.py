"""Geometry and mass data of one rapier-drive mechanism: a spatial RSSR crank–rocker on two shafts.

Contract
--------
`MechanismGeometry` is a frozen dataclass of plain floats (SI: m, kg, kg·m², rad). It is the single
description shared by the numpy kinematics (`solvers.exudyn.kinematics`) and the Exudyn units
(`solvers.exudyn.rigid`, `solvers.exudyn.flexible`), so every model of the mechanism sees the same
numbers. `check()` validates it and proves that the linkage assembles over a full crank revolution.
This module needs numpy only (no Exudyn) and must not import from ``bgdsl``.

The mechanism (the crank–fork–cross–gear-segment drive of EP 4 008 818 A1 / EP 4 372 135 A1, as RSSR)
------------------------------------------------------------------------------------------------------
main shaft θ → crank (radius a) → coupler (length b, ball joints at both ends) → rocker (radius c,
the gear segment / cross element) → gear segment : pinion ratio k → rapier wheel φ = k·ψ → band
x = r_w·φ. The crank axis (unit vector u_a through point O_A) and the rocker axis (u_b through O_B)
are skew; by default they are perpendicular (u_a = z, u_b = x), the Picanol-type arrangement.

    crank pin   A(θ) = O_A + a (cos θ e₁ + sin θ e₂),          (e₁, e₂, u_a) right-handed
    rocker tip  B(ψ) = O_B + c (cos ψ f₁ + sin ψ f₂),          (f₁, f₂, u_b) right-handed
    closure     |A(θ) − B(ψ)|² = b²

θ is measured about +u_a from e₁ (``crank_zero``), ψ about +u_b from f₁ (``rocker_zero``).

Joints (numbered as in the paper's 6-joint mechanism; joints 1 and 6 are the ones tied to the
compliant shafts of the 1-D model: the main shaft and the rapier-wheel shaft)

====  ======================================  =========================  ==========================
 j    what                                     bodies (marker 0, 1)       local joint frame (J0)
====  ======================================  =========================  ==========================
 1    crank-shaft bearing, drive side,         ground, crank              (e₁, e₂, u_a): z = shaft
      *locating* (takes the axial load)                                   axis, ground-fixed
 2    crank-shaft bearing, outer,              ground, crank              same as 1
      *non-locating* (radial only)
 3    crank-pin ball joint                     coupler, crank             coupler-fixed, z along the
                                                                          coupler A→B
 4    rocker ball joint                        coupler, rocker            same as 3
 5    rocker-shaft bearing, *non-locating*     ground, rocker             (f₁, f₂, u_b): z = shaft
 6    rocker-shaft bearing, output side        ground, rocker             axis, ground-fixed
      (rapier wheel), *locating*
====  ======================================  =========================  ==========================

Axial load on a shaft with two bearings is statically indeterminate for rigid bodies (two axial
supports on one rigid shaft: any split satisfies equilibrium). The models make the split explicit
the way bearings are designed: a locating/non-locating pair, the locating bearing taking all of it.
``axial_split_crank`` is the fraction of the crank-shaft axial load reported on joint 1 (the rest on
joint 2) and ``axial_split_rocker`` the fraction on joint 6 (rest on joint 5); the default 1.0 is the
locating/non-locating design. A different value only re-labels the reported loads — it changes
nothing in the dynamics, because both bearings act on the same line (the shaft axis). Only a model
in which the *shaft* between its two bearings is elastic and both bearings locate axially
determines the split from stiffness (split = shaft/bearing compliance ratio); a flexible coupler
does not (see `solvers.exudyn.flexible`).

Mass data. Crank and rocker carry a mass, a centre of mass and principal moments of inertia about
the centre of mass, all in the body frame: x along the arm (towards A, resp. B), z along the shaft
axis, y = z × x. The coupler is a prismatic steel bar of square section (side ``coupler_section``):
a square section makes its inertia axisymmetric, so its idle spin about its own axis (the second,
kinematically free DOF of an S–S coupler) is not excited by the motion. The rapier wheel and band
are lumped on the rocker as the reflected inertia J_out = k²(J_w + m_band·r_w²) about the rocker
axis; set ``wheel_inertia = band_mass = 0`` if the 1-D model carries them behind joint 6.

All defaults are **engineering estimates** (docs/loom.md §2: reasoning and range of each): they give
a gear-segment swing of 83.7° (estimated 80°, 60–90°), a wheel swing k·83.7° ≈ 385° (a flexible-rapier
wheel swings more than a full turn) and a peak reduced inertia of ≈ 0.26 kg·m² at the main shaft for
one drive (≈ 0.5 kg·m² estimated for both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["JOINTS", "LinkageError", "LinkageSummary", "MechanismGeometry", "orthonormal_frame"]

Vec3 = tuple[float, float, float]

#: Joint numbers with (kind, description); "revolute" joints are the four shaft bearings.
JOINTS: dict[int, tuple[str, str]] = {
    1: ("revolute", "crank-shaft bearing, drive side, locating (ground-crank)"),
    2: ("revolute", "crank-shaft bearing, outer, non-locating (ground-crank)"),
    3: ("ball", "crank-pin ball joint (coupler-crank)"),
    4: ("ball", "rocker ball joint (coupler-rocker)"),
    5: ("revolute", "rocker-shaft bearing, non-locating (ground-rocker)"),
    6: ("revolute", "rocker-shaft bearing, output side, locating (ground-rocker)"),
}


class LinkageError(ValueError):
    """The geometry is invalid, or the linkage does not assemble / locks within one revolution."""


def orthonormal_frame(axis: Vec3 | np.ndarray, zero: Vec3 | np.ndarray) -> np.ndarray:
    """Columns (e₁, e₂, u): u = axis/|axis|, e₁ = the part of ``zero`` normal to u (normalised),
    e₂ = u × e₁. Raises `LinkageError` if ``zero`` is (nearly) parallel to ``axis``."""
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u)
    z = np.asarray(zero, dtype=float)
    e1 = z - (z @ u) * u
    n = np.linalg.norm(e1)
    if n < 1e-9 * max(1.0, float(np.linalg.norm(z))):
        raise LinkageError(f"zero direction {tuple(z)} is parallel to the axis {tuple(u)}")
    e1 = e1 / n
    return np.column_stack([e1, np.cross(u, e1), u])


@dataclass(frozen=True)
class LinkageSummary:
    """What `MechanismGeometry.check` found over one crank revolution."""

    psi_min: float  #: smallest rocker angle ψ [rad]
    psi_max: float  #: largest rocker angle ψ [rad]
    ratio_min: float  #: min dψ/dθ [-]
    ratio_max: float  #: max dψ/dθ [-]
    transmission_min: float  #: worst transmission angle [rad] (π/2 ideal, 0 = dead point)
    j_red_max: float  #: largest reduced inertia at the crank [kg·m²]

    @property
    def swing(self) -> float:
        """Rocker (gear-segment) swing ψ_max − ψ_min [rad]."""
        return self.psi_max - self.psi_min


@dataclass(frozen=True)
class MechanismGeometry:
    """One rapier-drive mechanism (see the module docstring for frames, joints and conventions)."""

    # --- linkage, estimates (chosen for an ~80° gear-segment swing with a transmission angle ≥ 43°)
    crank_radius: float = 0.06  #: a, crank pin eccentricity [m] (estimate)
    coupler_length: float = 0.18  #: b, ball-joint centre distance [m] (estimate)
    rocker_length: float = 0.09  #: c, rocker (gear segment) arm to the ball joint [m] (estimate)
    crank_axis_point: Vec3 = (0.0, 0.0, 0.0)  #: O_A, crank axis ∩ crank-pin plane [m]
    crank_axis: Vec3 = (0.0, 0.0, 1.0)  #: u_a, main-shaft axis (θ positive about it)
    crank_zero: Vec3 = (1.0, 0.0, 0.0)  #: e₁, crank arm direction at θ = 0
    rocker_axis_point: Vec3 = (0.0, 0.18, 0.08)  #: O_B, rocker axis ∩ rocker-tip plane [m] (estimate)
    rocker_axis: Vec3 = (1.0, 0.0, 0.0)  #: u_b, gear-segment axis (ψ positive about it)
    rocker_zero: Vec3 = (0.0, 1.0, 0.0)  #: f₁, rocker arm direction at ψ = 0
    assembly_branch: int = 1  #: ±1, which of the two closures ψ = atan2(Q, P) ± acos(R/ρ)

    # --- bearings: positions along the shaft axes, measured from O_A (crank) / O_B (rocker) (estimate)
    crank_bearing_offsets: tuple[float, float] = (-0.05, -0.20)  #: joints 1, 2 along u_a [m]
    rocker_bearing_offsets: tuple[float, float] = (0.05, -0.05)  #: joints 5, 6 along u_b [m]
    axial_split_crank: float = 1.0  #: fraction of crank-shaft axial load on joint 1 (rest: 2)
    axial_split_rocker: float = 1.0  #: fraction of rocker-shaft axial load on joint 6 (rest: 5)

    # --- crank: the eccentric disc on the main shaft, estimate (steel disc r = 80 mm, 20 mm thick)
    crank_mass: float = 3.2  #: [kg]
    crank_com: Vec3 = (0.01, 0.0, 0.0)  #: centre of mass in the crank frame [m]
    crank_inertia: Vec3 = (0.0052, 0.0052, 0.0102)  #: principal moments at the COM [kg·m²]

    # --- coupler ("fork element"): square steel bar (estimate)
    coupler_section: float = 0.02  #: side of the square section [m]
    coupler_density: float = 7850.0  #: [kg/m³] (steel)

    # --- rocker (cross element + gear segment) (estimate)
    rocker_mass: float = 2.0  #: [kg]
    rocker_com: Vec3 = (0.03, 0.0, 0.0)  #: centre of mass in the rocker frame [m]
    rocker_inertia: Vec3 = (0.003, 0.006, 0.007)  #: principal moments at the COM [kg·m²]

    # --- rapier wheel and band, reflected onto the rocker axis (estimates, docs/loom.md §2)
    gear_ratio: float = 4.6  #: k, wheel angle φ = k·ψ [-]
    wheel_inertia: float = 0.017  #: J_w about the wheel axis [kg·m²]
    wheel_radius: float = 0.17  #: r_w, pitch radius of the band on the wheel [m]
    band_mass: float = 0.23  #: band (0.15) + gripper head (0.08) [kg]

    _frames: dict[str, np.ndarray] = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    # ------------------------------------------------------------------ derived data
    @property
    def crank_frame(self) -> np.ndarray:
        """3×3, columns (e₁, e₂, u_a)."""
        if "crank" not in self._frames:
            self._frames["crank"] = orthonormal_frame(self.crank_axis, self.crank_zero)
        return self._frames["crank"]

    @property
    def rocker_frame(self) -> np.ndarray:
        """3×3, columns (f₁, f₂, u_b)."""
        if "rocker" not in self._frames:
            self._frames["rocker"] = orthonormal_frame(self.rocker_axis, self.rocker_zero)
        return self._frames["rocker"]

    @property
    def coupler_mass(self) -> float:
        """m_c = ρ·s²·b [kg]."""
        return self.coupler_density * self.coupler_section**2 * self.coupler_length

    @property
    def coupler_inertia(self) -> tuple[float, float]:
        """(axial, transverse) moments at the COM of the square bar: m s²/6 and m (b² + s²)/12."""
        m, s, b = self.coupler_mass, self.coupler_section, self.coupler_length
        return m * s * s / 6.0, m * (b * b + s * s) / 12.0

    @property
    def output_inertia(self) -> float:
        """J_out = k²·(J_w + m_band·r_w²), wheel + band reflected onto the rocker axis [kg·m²]."""
        return self.gear_ratio**2 * (self.wheel_inertia + self.band_mass * self.wheel_radius**2)

    def bearing_points(self) -> dict[int, np.ndarray]:
        """Global position of the four shaft bearings (joints 1, 2, 5, 6) [m]."""
        oa, ob = np.asarray(self.crank_axis_point, float), np.asarray(self.rocker_axis_point, float)
        ua, ub = self.crank_frame[:, 2], self.rocker_frame[:, 2]
        s1, s2 = self.crank_bearing_offsets
        s5, s6 = self.rocker_bearing_offsets
        return {1: oa + s1 * ua, 2: oa + s2 * ua, 5: ob + s5 * ub, 6: ob + s6 * ub}

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Check the data alone (positive sizes and masses, fractions, physical inertias, axes that
        are not parallel); raises `LinkageError` naming the first bad field. Whether the linkage
        assembles over a revolution is `solvers.exudyn.kinematics.check_linkage`."""
        for name in ("crank_radius", "coupler_length", "rocker_length", "crank_mass", "rocker_mass",
                     "coupler_section", "coupler_density"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise LinkageError(f"{name} must be a positive finite number, got {v!r}")
        for name in ("gear_ratio", "wheel_inertia", "wheel_radius", "band_mass"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise LinkageError(f"{name} must be a non-negative finite number, got {v!r}")
        for name in ("axial_split_crank", "axial_split_rocker"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise LinkageError(f"{name} is a fraction in [0, 1], got {v!r}")
        if self.assembly_branch not in (1, -1):
            raise LinkageError(f"assembly_branch must be +1 or -1, got {self.assembly_branch!r}")
        for name in ("crank_inertia", "rocker_inertia"):
            i1, i2, i3 = getattr(self, name)
            if min(i1, i2, i3) <= 0 or i1 + i2 < i3 or i2 + i3 < i1 or i1 + i3 < i2:
                raise LinkageError(f"{name} {(i1, i2, i3)} is not a physical inertia (positive, triangle rule)")
        self.crank_frame  # noqa: B018  (raises for a zero direction parallel to the axis)
        self.rocker_frame  # noqa: B018
        if abs(self.crank_frame[:, 2] @ self.rocker_frame[:, 2]) > 1 - 1e-12:
            raise LinkageError("crank and rocker axes are parallel: use a planar four-bar model")

