"""Defaults and limits of the co-simulation master, in one place (no magic numbers in the algorithms).

The values follow the defaults of public co-simulation masters: PyFMI (``src/pyfmi/master.pyx``),
MasterSim (``MSIM_MasterSim.cpp``), OMSimulator (``SystemWC.cpp``) and libcosim.
"""

from __future__ import annotations

#: Degrees of input extrapolation the master offers (0: zero-order hold, 1: linear, 2: quadratic).
EXTRAPOLATION_ORDERS = (0, 1, 2)

#: Scaled norm of the (E2) coupling-error estimate, err = sqrt(mean((e_i / (atol + rtol·|u_i|))²)).
#: Defaults when the caller gives none; signals of very different size want a per-signal atol.
DEFAULT_RTOL = 1e-4
DEFAULT_ATOL = 1e-6

#: Step controller: H_new = H · clamp(SAFETY · err^(−α) · err_prev^(β), FACTOR_MIN, FACTOR_MAX).
#: 0.9 is the usual safety factor (PyFMI, MasterSim, OMSimulator). The growth limit 2 is MasterSim's;
#: PyFMI allows 6, libcosim 1.5. A larger limit lets one lucky small error estimate (a zero crossing
#: of the extrapolation error) blow the step up, which is then rejected or, without rollback, paid for.
SAFETY = 0.9
FACTOR_MIN = 0.2
FACTOR_MAX = 2.0
#: PI controller exponents in units of 1/p with p = k + 1, the order of the estimate (Gustafsson's
#: k_I = 0.3/p, k_P = 0.4/p, i.e. α = k_I + k_P = 0.7/p, β = k_P = 0.4/p). The elementary
#: controller is α = 1/p, β = 0.
PI_ALPHA = 0.7
PI_BETA = 0.4

#: Variable step: default smallest step and first step, relative to the length of the run.
H_MIN_REL = 1e-9
H_INITIAL_REL = 1e-3

#: Consistent start (the "ramp"): the first macro step is split into sub-steps H/2^m, H/2^m,
#: H/2^(m-1), ..., H/2 with m = ceil(k/2 · log2(span/H)), so that the reduced-order first steps put a
#: local error of at most O(H^(k+2)) into the state. m is capped here (2^-30 ≈ 1e-9 of a step).
RAMP_MAX_HALVINGS = 30

#: (The initialisation's pass limit and tolerance are settings: solvers.cosim.iteration.Initialization.)

#: Relative slack when comparing times (a grid that "divides" the interval, a unit's own clock).
TIME_RTOL = 1e-9
