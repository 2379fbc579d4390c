"""The loom's spatial rapier-drive mechanism (RSSR crank–rocker → gear segment → rapier wheel) in 3-D.

Modules
    `geometry`    `MechanismGeometry`: plain-float geometry and mass data (SI), joint numbering and
                  frames, `validate()` of the data alone (numpy only).
    `kinematics`  closed-form ψ(θ), ψ′, ψ″, reduced inertia J_red(θ) and J_red′, gravity torque,
                  Lagrange equation, Newton–Euler joint reactions, `check_linkage` that the linkage
                  turns round (numpy only) — the 1-D ``kinematic`` fidelity and the reference for
                  the Exudyn models.
    `rigid`       `RigidMechanismUnit`: the mechanism in Exudyn as a `solvers.cosim.unit.CosimUnit`.
    `flexible`    `FlexibleMechanismUnit`: the same with an HCB-reduced elastic coupler (FFRF).
    `brick_fem`   structured Hex8 mesh + M, K for Exudyn's FEMinterface (numpy/scipy).

Importing this package imports nothing heavy; `rigid`, `flexible` (and `brick_fem.brick_fem`) need
the ``exudyn`` package. Stand-alone: nothing here imports from ``bgdsl``.
"""
