"""Co-simulation master on the LIM two-mass oscillator, and the master's own overhead (run by hand;
CI runs `--smoke`).

1. Accuracy: scheme × extrapolation degree k × macro step H → error of x1(1 s) and x2(1 s) against
   the exact values (expm(A·t)·z0 of fgonzalezLIM/cosim-benchmarks' linear oscillator, case 0:
   x1 = −4.5384488641, x2 = −3.5774113388), the local
   order log2(e(2H)/e(H)), the order fitted over all H, and the energy residual δE(1 s) of the
   coupling bond. Force-displacement coupling: S1 (mass 1 + coupling spring, output fc, feedthrough
   x2 → fc) and S2 (mass 2, outputs x2, v2), both `OdeUnit`s (DOP853, rtol 1e-10), so the errors are
   the coupling errors. Expect order k + 1 (for k = 1 the error at exactly t = 1 s converges late;
   the smaller steps show it).
2. Overhead: macro steps per second of the master with two trivial units (x ← x + h·ū, no scipy),
   and the master's own time per macro step in µs (wall time minus the time inside the units), for
   each scheme and k, fixed and error-controlled steps.

   With ``--iterate METHOD`` (fixed_point, aitken, iqn_ils) every macro step of part 1 is iterated
   to convergence (tol 1e-12): the coupling becomes implicit, the orders stay k + 1.

    python benchmarks/cosim_lim.py [--smoke] [--steps 1e-2 5e-3 ...] [--overhead-steps N] [--iterate M]
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solvers.cosim import CosimUnit, FixedStep, Iteration, Master, OdeUnit, PowerBond, VariableStep  # noqa: E402

M1 = M2 = 1.0
K1, KC, K2 = 10.0, 100.0, 1000.0
EXACT_X1, EXACT_X2 = -4.5384488641, -3.5774113388
CONNECTIONS = ["S1.fc -> S2.fc", "S2.x2 -> S1.x2", "S2.v2 -> S1.v2"]
SCHEMES = {
    "Jacobi": ("jacobi", None),
    "GS S2 first": ("gauss_seidel", ("S2", "S1")),  # the side without feedthrough first
    "GS S1 first": ("gauss_seidel", ("S1", "S2")),
}


def lim_units() -> tuple[OdeUnit, OdeUnit]:
    def f1(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array([x[1], (-K1 * x[0] - KC * (x[0] - u[0])) / M1])

    def g1(t: float, x: np.ndarray, u: np.ndarray) -> list[float]:
        return [KC * (x[0] - u[0]), x[0]]

    def f2(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array([x[1], (u[0] - K2 * x[0]) / M2])

    s1 = OdeUnit("S1", f1, [0.0, 100.0], inputs=("x2", "v2"), outputs=("fc", "x1"), output_map=g1,
                 feedthrough={("x2", "fc")}, state_names=("x1", "v1"))
    s2 = OdeUnit("S2", f2, [0.0, -100.0], inputs=("fc",), outputs=("x2", "v2"), state_names=("x2", "v2"))
    return s1, s2


class Trivial(CosimUnit):
    """x' = gain·ū (the step mean of the input polynomial), y = x: the cheapest unit that still uses
    the polynomial and can roll back. Two of them, gains +1 and −1, make a bounded rotation."""

    def __init__(self, name: str, x0: float, gain: float) -> None:
        self.name, self.inputs, self.outputs = name, ("u",), ("y",)
        self.x0 = self.x = x0
        self.gain = gain

    @property
    def can_rollback(self) -> bool:
        return True

    def initialize(self, t0, inputs):
        self.x = self.x0
        return {"y": self.x}

    def do_step(self, t, h, inputs):
        self.x += self.gain * h * inputs["u"].mean(h)

    def get_outputs(self):
        return {"y": self.x}

    def get_state(self):
        return self.x

    def set_state(self, state):
        self.x = state


def accuracy(steps: list[float], iterate: str = "none") -> None:
    iteration = Iteration(iterate, tol=1e-12, max_iter=50)
    print("1. LIM two-mass oscillator, f-s coupling, t_end = 1 s, fixed H, consistent start (ramp)"
          + (f", every macro step iterated ({iterate})" if iteration.active else ""))
    head = (f"{'scheme':<12} {'k':>2} {'H [s]':>9} {'err x1 [m]':>11} {'err x2 [m]':>11} {'p1':>5} {'p2':>5} "
            f"{'dE(1s) [J]':>11} {'steps/s':>8}")
    print(head)
    print("-" * len(head))
    summary = []
    for label, (scheme, seq) in SCHEMES.items():
        for k in (0, 1, 2):
            e1s, e2s = [], []
            for i, h in enumerate(steps):
                s1, s2 = lim_units()
                m = Master([s1, s2], CONNECTIONS, scheme=scheme, sequence=seq, extrapolation=k,
                           power_bonds=[PowerBond(("S1", "fc"), ("S2", "v2"), name="bond")], iteration=iteration)
                r = m.run(0.0, 1.0, FixedStep(h))
                if not r.ok:
                    print(f"{label:<12} {k:>2} {h:>9.3g}  failed: {r.failure.message if r.failure else ''}")
                    break
                e1s.append(abs(r.final("S1.x1") - EXACT_X1))
                e2s.append(abs(r.final("S2.x2") - EXACT_X2))
                p1 = f"{math.log(e1s[-2] / e1s[-1]) / math.log(steps[i - 1] / h):5.2f}" if i else f"{'':5}"
                p2 = f"{math.log(e2s[-2] / e2s[-1]) / math.log(steps[i - 1] / h):5.2f}" if i else f"{'':5}"
                rate = r.stats.macro_steps / r.stats.wall_s
                print(f"{label:<12} {k:>2} {h:>9.3g} {e1s[-1]:>11.3e} {e2s[-1]:>11.3e} {p1} {p2} "
                      f"{r.energy['bond'].residual[-1]:>11.3e} {rate:>8.0f}")
            if len(e1s) >= 2:
                fits = [_fit(steps[: len(e1s)], e) for e in (e1s, e2s)]
                fine = [_fit(steps[: len(e1s)][-3:], e[-3:]) for e in (e1s, e2s)]
                summary.append((label, k, *fits, *fine))
                print(f"{'':<12} {'':>2} {'fitted':>9} {'(all H)':>11} {fits[0]:>11.2f} {fits[1]:>11.2f}")
    print("\nFitted orders x1 / x2, least squares; expected k + 1. For k = 1 the error at exactly t = 1 s")
    print("converges late (H² coefficient small there), so the fit over the 3 finest H is the telling one.")
    print(f"{'scheme':<12} " + " ".join(f"{'k=' + str(k) + ' all H':>13} {'3 finest':>13}" for k in (0, 1, 2)))
    for label in SCHEMES:
        cells = [f"{a:5.2f} / {b:5.2f} {c:5.2f} / {d:5.2f}" for (lab, _k, a, b, c, d) in summary if lab == label]
        print(f"{label:<12} " + " ".join(f"{c:>27}" for c in cells))


def _fit(h: list[float], err: list[float]) -> float:
    """Slope of log(err) against log(H)."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def overhead(n_steps: int) -> None:
    h = 1e-3
    print(f"\n2. Master overhead: two trivial units coupled both ways, {n_steps} macro steps of {h:g} s")
    print("   (variable: error control with rollback, h_max = H, so the step count stays the same)")
    head = f"{'scheme':<12} {'k':>2} {'step':<9} {'macro steps/s':>13} {'master µs/step':>15} {'units µs/step':>14}"
    print(head)
    print("-" * len(head))
    for label, (scheme, _) in list(SCHEMES.items())[:2]:
        for k in (0, 1, 2):
            for mode in ("fixed", "variable"):
                units = [Trivial("A", 1.0, 1.0), Trivial("B", 0.0, -1.0)]
                m = Master(units, ["A.y -> B.u", "B.y -> A.u"], scheme=scheme, extrapolation=k)
                step = FixedStep(h) if mode == "fixed" else VariableStep(rtol=1e-3, atol=1e-3, h_initial=h, h_max=h)
                t0 = time.perf_counter()
                r = m.run(0.0, n_steps * h, step)
                wall = time.perf_counter() - t0
                n = r.stats.macro_steps
                units_us = 1e6 * sum(r.stats.unit_wall_s.values()) / max(n, 1)
                print(f"{label:<12} {k:>2} {mode:<9} {n / wall:>13.0f} {r.stats.master_us_per_step:>15.1f} "
                      f"{units_us:>14.1f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--smoke", action="store_true", help="two step sizes and a short overhead run")
    ap.add_argument("--steps", type=float, nargs="+", default=None, help="macro steps H [s]")
    ap.add_argument("--overhead-steps", type=int, default=None)
    ap.add_argument("--iterate", default="none", choices=("none", "fixed_point", "aitken", "iqn_ils"),
                    help="iterate every macro step of the accuracy table")
    args = ap.parse_args(argv)
    steps = args.steps or ([1e-2, 5e-3] if args.smoke else [1e-2, 5e-3, 2.5e-3, 1.25e-3, 6.25e-4])
    n_over = args.overhead_steps or (2000 if args.smoke else 20000)
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}\n")
    accuracy(sorted(steps, reverse=True), args.iterate)
    overhead(n_over)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
