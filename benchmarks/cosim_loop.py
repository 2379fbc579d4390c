"""Two linear units in an algebraic loop (direct feedthrough in both directions), co-simulated with
an iterated macro step: global error against the monolithic solution and the observed order of
each extrapolation degree k (run by hand; tests/test_cosim_iteration.py asserts the orders).

The units (each a first-order system with feedthrough; u_A = y_B, u_B = y_A):

    A:  ẋ_A = a·x_A + b·u_A,   y_A = x_A + d_A·u_A
    B:  ẋ_B = a·x_B − b·u_B,   y_B = x_B + d_B·u_B

with a = −0.2 1/s, b = 4 1/s, d_A = 0.9, d_B = −0.9: loop gain g = d_A·d_B = −0.81. The monolithic
system solves the loop, y_A = (x_A + d_A·x_B)/(1 − g), y_B = (x_B + d_B·x_A)/(1 − g), and is
ż = M·z, z(t) = expm(M·t)·z(0), a damped oscillation (eigenvalues ≈ −2.19 ± 2.21i 1/s).

Without iteration this loop needs more than 100 fixed-point passes to initialise at 1e-12
(0.81^100 ≈ 7e-10), runs with zero-order hold, and blows up with k = 1, 2 (the extrapolated loop
has an eigenvalue of modulus ≈ 2 per step). Iterated (IQN-ILS here) it converges at every k, with
order k + 1.

    python benchmarks/cosim_loop.py [--method iqn_ils|aitken|fixed_point] [--steps 0.04 0.02 ...] [--smoke]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solvers.cosim import FixedStep, Iteration, Master, OdeUnit  # noqa: E402

A, B = -0.2, 4.0
D_A, D_B = 0.9, -0.9
GAIN = D_A * D_B
Z0 = (1.0, 0.0)  # x_A(0), x_B(0)
CONNECTIONS = ("A.y -> B.u", "B.y -> A.u")
T_END = 1.0
STEPS = (0.04, 0.02, 0.01, 0.005)
#: Iteration tolerance: three orders below the smallest error the table measures (≈ 1e-7 for k = 2 at
#: 5 ms), so that what is measured is the coupling's error, not the iteration's.
TOL = 1e-12


def loop_units() -> tuple[OdeUnit, OdeUnit]:
    """A and B of the module docstring (DOP853 at rtol 1e-12: the integration error is far below
    the coupling error)."""
    a = OdeUnit("A", lambda t, x, u: [A * x[0] + B * u[0]], [Z0[0]], inputs=("u",), outputs=("y",),
                output_map=lambda t, x, u: [x[0] + D_A * u[0]], state_names=("x",), rtol=1e-12, atol=1e-14)
    b = OdeUnit("B", lambda t, x, u: [A * x[0] - B * u[0]], [Z0[1]], inputs=("u",), outputs=("y",),
                output_map=lambda t, x, u: [x[0] + D_B * u[0]], state_names=("x",), rtol=1e-12, atol=1e-14)
    return a, b


def exact_outputs(t: np.ndarray) -> np.ndarray:
    """(y_A, y_B) of the monolithic solution at the times t, shape (2, len(t))."""
    from scipy.linalg import expm

    s = 1.0 - GAIN
    m = np.array([[A + B * D_B / s, B / s], [-B / s, A - B * D_A / s]])
    z = np.array([expm(m * ti) @ np.array(Z0) for ti in np.atleast_1d(t)]).T
    return np.array([(z[0] + D_A * z[1]) / s, (z[1] + D_B * z[0]) / s])


def global_error(k: int, h: float, method: str = "iqn_ils", scheme: str = "gauss_seidel") -> tuple[float, float]:
    """(max over the communication points of |y − y_exact| of both outputs, mean sweeps per step)."""
    r = Master(list(loop_units()), CONNECTIONS, scheme=scheme, extrapolation=k,
               iteration=Iteration(method, tol=TOL, max_iter=50, relaxation=0.5)).run(0.0, T_END, FixedStep(h))
    r.raise_for_failure()
    ref = exact_outputs(r.t)
    err = max(float(np.max(np.abs(r.signals["A.y"] - ref[0]))), float(np.max(np.abs(r.signals["B.y"] - ref[1]))))
    return err, float(np.mean(r.iterations))


def fitted_order(steps: Sequence[float], errors: Sequence[float]) -> float:
    """Least-squares slope of log(error) against log(H)."""
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


def order_table(steps: Sequence[float] = STEPS, method: str = "iqn_ils",
                scheme: str = "gauss_seidel") -> dict[int, tuple[list[float], list[float], float]]:
    """k → (errors per H, mean sweeps per step per H, fitted order)."""
    out = {}
    for k in (0, 1, 2):
        runs = [global_error(k, h, method, scheme) for h in steps]
        errors = [e for e, _ in runs]
        out[k] = (errors, [n for _, n in runs], fitted_order(steps, errors))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", default="iqn_ils", choices=("iqn_ils", "aitken", "fixed_point"))
    ap.add_argument("--scheme", default="gauss_seidel", choices=("gauss_seidel", "jacobi"))
    ap.add_argument("--steps", type=float, nargs="+", default=list(STEPS))
    ap.add_argument("--smoke", action="store_true", help="CI: two coarse steps only (it must run, it measures little)")
    args = ap.parse_args(argv)
    steps = sorted([0.04, 0.02] if args.smoke else args.steps, reverse=True)
    print(f"two linear units, loop gain {GAIN:g}, t_end = {T_END:g} s, {args.scheme}, iterate = {args.method} "
          f"(tol {TOL:g}, relaxation 0.5)")
    head = f"{'k':>2} {'H [s]':>8} {'max |y - y_exact|':>18} {'local order':>11} {'sweeps/step':>11}"
    print(head)
    print("-" * len(head))
    table = order_table(steps, args.method, args.scheme)
    for k, (errors, sweeps, order) in table.items():
        for i, h in enumerate(steps):
            local = f"{math.log(errors[i - 1] / errors[i]) / math.log(steps[i - 1] / h):11.2f}" if i else " " * 11
            print(f"{k:>2} {h:>8.4g} {errors[i]:>18.3e} {local} {sweeps[i]:>11.2f}")
        print(f"{'':>2} {'fitted':>8} {'order ' + format(order, '.2f'):>18}   (expected {k + 1})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
