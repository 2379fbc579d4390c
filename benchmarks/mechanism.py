"""Speed of the rapier-drive mechanism in Exudyn: the solver alone against the co-simulation unit.

For the rigid and the flexible (HCB-reduced coupler) mechanism, three loops over the same model,
1 ms macro steps, 1 internal step each:

1. ``exudyn alone``: the model the unit built, stepped directly — per step one `SetLoadParameter`
   (the drive torque from a motor line T = T0(1 − ω/ω0)), `SolveSteps`, and the crank speed read
   back (the minimal exchange of a chunked co-simulation);
2. ``unit, drive only``: `do_step` + `get_outputs` of the unit with the same motor line (all 24
   outputs read, friction inputs zero): the overhead of the wrapper;
3. ``unit, full exchange``: as 2 with Coulomb–viscous friction of all six joints fed back from the
   joint loads (the co-simulation use case).

and the real-time factor (wall time / simulated time) of a 1 s run of loop 3. The geometry is the
reference estimate with 0.5 kg·m² of main-shaft inertia on the crank, starting at 600 rpm. Timings
on a shared 2-vCPU VM vary by about ±30 %; the median of ``--repeat`` runs is reported.

    python benchmarks/mechanism.py [--repeat 3] [--smoke]

``--smoke`` runs 50 steps of each loop once and skips the 1 s run (CI: it must only work).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import exudyn as exu  # noqa: E402

from solvers.exudyn.flexible import FlexibleMechanismUnit  # noqa: E402
from solvers.exudyn.geometry import JOINTS, MechanismGeometry  # noqa: E402
from solvers.exudyn.rigid import OVT, RigidMechanismUnit  # noqa: E402

H = 1e-3
GEOM = dataclasses.replace(MechanismGeometry(), crank_inertia=(0.25, 0.25, 0.5))
OMEGA0 = 2 * math.pi * 10  # 600 rpm


def motor(omega: float) -> float:
    return 300.0 * (1.0 - omega / 70.0)


def friction(out: dict[str, float]) -> dict[str, float]:
    tf = {}
    for j in JOINTS:
        fr, fa, w = out[f"Fr_{j}"], out[f"Fa_{j}"], out[f"w_{j}"]
        m = 0.05 * 0.012 * math.hypot(fr, fa) if j in (3, 4) else 0.05 * (0.02 * fr + 0.03 * fa)
        tf[f"Tf_{j}"] = m * math.tanh(w / 0.5) + 0.01 * w
    return tf


def make(kind: str):
    if kind == "rigid":
        return RigidMechanismUnit(geometry=GEOM, omega0=OMEGA0)
    return FlexibleMechanismUnit(geometry=GEOM, omega0=OMEGA0)


def loop_exudyn(unit, n: int) -> float:
    out = unit.initialize(0.0, {k: 0.0 for k in unit.inputs})
    mbs, solver, settings, it = unit.mbs, unit.solver, unit.settings, unit.items
    load, ua = it.loads["crank"], unit.geometry.crank_frame[:, 2]
    w, t = out["omega_crank"], 0.0
    t0 = time.perf_counter()
    for _ in range(n):
        mbs.SetLoadParameter(load, "loadVector", list(motor(w) * ua))
        solver.it.endTime = t + H
        if not solver.SolveSteps(mbs, settings):
            raise RuntimeError(solver.GetErrorString())
        t += H
        w = float(mbs.GetObjectOutputBody(it.crank, OVT.AngularVelocity) @ ua)
    return time.perf_counter() - t0


def loop_unit(unit, n: int, with_friction: bool) -> float:
    zero = {k: 0.0 for k in unit.inputs}
    out = unit.initialize(0.0, zero)
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(n):
        u = {**zero, "T_crank": motor(out["omega_crank"])}
        if with_friction:
            u.update(friction(out))
        unit.do_step(t, H, u)
        t += H
        out = unit.get_outputs()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    n = 50 if args.smoke else 500
    repeat = 1 if args.smoke else max(1, args.repeat)
    print(f"exudyn {exu.__version__}, Python {platform.python_version()}, {platform.machine()}; "
          f"H = {H * 1e3:g} ms, {n} macro steps per loop, median of {repeat}")
    rows = []
    for kind in ("rigid", "flexible"):
        t_build = time.perf_counter()
        unit = make(kind)
        t_build = time.perf_counter() - t_build
        for label, fn in (("exudyn alone (SolveSteps, torque in, ω out)", lambda u: loop_exudyn(u, n)),
                          ("unit, drive only (do_step + get_outputs)", lambda u: loop_unit(u, n, False)),
                          ("unit, full exchange (+ 6 friction torques)", lambda u: loop_unit(u, n, True))):
            wall = statistics.median(fn(unit) for _ in range(repeat))
            rows.append((kind, label, n / wall, wall / n * 1e6))
        rows.append((kind, f"(constructor: {t_build * 1e3:.0f} ms)", None, None))
    print()
    print(f"| {'model':8s} | {'loop':46s} | {'macro steps/s':>13s} | {'µs/step':>8s} |")
    print(f"|{'-' * 10}|{'-' * 48}|{'-' * 15}|{'-' * 10}|")
    for kind, label, rate, us in rows:
        if rate is None:
            print(f"| {kind:8s} | {label:46s} | {'':>13s} | {'':>8s} |")
        else:
            print(f"| {kind:8s} | {label:46s} | {rate:13.0f} | {us:8.0f} |")
    if not args.smoke:
        print()
        print("real-time factor of a 1 s run at 1 ms macro steps (full exchange; < 1 is faster than real time):")
        for kind in ("rigid", "flexible"):
            wall = statistics.median(loop_unit(make(kind), 1000, True) for _ in range(repeat))
            print(f"  {kind:8s}: wall {wall:.3f} s for 1 s simulated -> RTF {wall:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
