"""Speed of the bearing loss laws (run by hand): one run-time evaluation, and one RHS call of a
model with N bearings, skf / map against ideal.

    python benchmarks/bearing.py [--bearings 30] [--smoke]

1. One call of the law that the generated code binds (`bgdsl.library.bearing.skf_torque` /
   `map_torque`), best of 7 repeats of 200,000 calls, for the types of the library.
2. One call of the generated RHS of a model with N rotors, each on one Bearing of
   bgdsl/stdlib/machine.bg, at each fidelity (the difference to `ideal` is the cost of the laws).

`--smoke` (CI: it must only work) times 200 calls once per law and 3 bearings with 20 RHS calls.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import timeit
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bgdsl.library.bearing import load_loss_table, map_torque, skf_setup, skf_torque  # noqa: E402

#: calls per timing and repeats (best of) of part 1; `--smoke` makes them small
LAW_CALLS, REPEATS = 200_000, 7


def per_call(fn, *args, number: int | None = None) -> float:
    number = number or LAW_CALLS
    return min(timeit.repeat(lambda: fn(*args), number=number, repeat=REPEATS)) / number


def laws() -> None:
    print("1. one evaluation of T(ω, Fr, Fa)  [µs, including the Python call]")
    cases = [("6206", {}, (157.0, 3000.0, 0.0)), ("6206", {}, (157.0, 1500.0, 500.0)),
             ("6208-2RSH + oil bath", {"oil_level": 0.02}, (157.0, 1500.0, 500.0)),
             ("7206 BECBP", {}, (157.0, 1500.0, 500.0)), ("NU 206 ECP", {}, (157.0, 1500.0, 500.0))]
    for label, options, args in cases:
        law = skf_torque(**skf_setup(label.split(" +")[0], 20e-6, **options).factory_params())
        print(f"   skf  {label:24s} Fa = {args[2]:6g} N: {per_call(law, *args) * 1e6:6.2f}")
    table = load_loss_table(ROOT / "bgdsl" / "stdlib" / "data" / "6205_loss.csv")
    law = map_torque(**table.factory_params())
    print(f"   map  6205 table ({len(table.T)} points)        : {per_call(law, 157.0, 1500.0, 300.0) * 1e6:6.2f}")
    base = per_call(lambda w, r, a: 0.0, 1.0, 2.0, 3.0)
    print(f"   (an empty Python call of three floats: {base * 1e6:.2f})")


MODEL = """model many_bearings "N rotors, each driven and on one bearing"
import "{machine}"
{body}
"""


def rhs(n: int, calls: int = 2000) -> None:
    import numpy as np

    from bgdsl.compiler.pipeline import compile_model

    body = []
    for i in range(n):
        body += [f"d{i} : Se(1 N*m)", f"J{i} : I(0.01 kg*m^2)", f"w{i} : 1",
                 f"B{i} : Bearing(series = \"62{i % 13:02d}\")", f"d{i} -> w{i}", f"w{i} -> J{i}",
                 f"w{i} -> B{i}", f"signal F{i} = {500 + 50 * i} N", f"F{i} -> B{i}.Fr"]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "many.bg"
        path.write_text(MODEL.format(machine=ROOT / "bgdsl" / "stdlib" / "machine.bg", body="\n".join(body)))
        print(f"2. one RHS call, {n} bearings (physical states only, no ledger)  [µs]")
        times = {}
        for fidelity in ("ideal", "skf", "map"):
            cm = compile_model(path, None, uses=[("Bearing", fidelity)], ledger=False)
            x = np.full(cm.x0.shape, 0.3)
            times[fidelity] = per_call(cm.rhs, 0.0, x, number=calls)
            print(f"   {fidelity:5s}: {times[fidelity] * 1e6:8.1f}"
                  + (f"   (+{(times[fidelity] - times['ideal']) / n * 1e6:.2f} per bearing)" if fidelity != "ideal"
                     else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bearings", type=int, default=30)
    parser.add_argument("--smoke", action="store_true", help="a few calls of each, once: checks that it runs")
    args = parser.parse_args()
    global LAW_CALLS, REPEATS
    if args.smoke:
        LAW_CALLS, REPEATS = 200, 1
    print(f"Python {platform.python_version()} on {platform.processor() or platform.machine()}")
    laws()
    rhs(3 if args.smoke else args.bearings, 20 if args.smoke else 2000)


if __name__ == "__main__":
    main()
