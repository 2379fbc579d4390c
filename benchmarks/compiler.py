"""Compiler and simulation speed, side by side in one run (run by hand; CI runs `--smoke`).

1. Compile time, text → callable RHS, for mass-spring-damper chains of N elements, per stage
   (front end, elaboration, causality, equations, code generation + import), with the growth
   exponent log(t2/t1)/log(N2/N1) between successive sizes. Target: ≤ 2 s at 10,000 elements.
2. One RHS call and one whole simulation, generated code against a hand-written numpy RHS of the
   same equations, same integrator and tolerances. Target: ≤ 1.5×.
3. Equation derivation in BondGraphTools (PyPI `bondgraphtools`, symbolic, acausal) for the same
   chains, when it is installed in the interpreter given by --bgt-python (its own venv, since it
   pins old sympy); skipped with a note otherwise.

    python benchmarks/compiler.py [--sizes 100 1000 10000] [--smoke] [--bgt-python PATH]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bgdsl.compiler.causality import assign_causality  # noqa: E402
from bgdsl.compiler.codegen import generate_source, load  # noqa: E402
from bgdsl.compiler.elaborate import elaborate  # noqa: E402
from bgdsl.compiler.equations import generate_equations  # noqa: E402
from bgdsl.compiler.pipeline import compile_model, front_end  # noqa: E402
from solvers.ode import SolverSettings, integrate  # noqa: E402

M, K, B, F = 1.0, 100.0, 2.0, 10.0


def chain_model(n_units: int) -> str:
    """A chain of n masses linked by springs, each mass with a damper to ground; 5 elements a unit
    (1-junction, I, R, 0-junction, C) plus the force source: N = 5·n + 1 elements."""
    lines = ["model chain \"mass-spring-damper chain\"", "param m = 1 kg", "param k = 100 N/m",
             "param b = 2 N*s/m", "F : Se(10 N)"]
    for i in range(n_units):
        lines += [f"v{i} : 1", f"M{i} : I(m)", f"D{i} : R(b)", f"s{i} : 0", f"K{i} : C(1/k)"]
    lines.append("F -> v0")
    for i in range(n_units):
        lines += [f"v{i} -> M{i}", f"v{i} -> D{i}", f"v{i} -> s{i}", f"s{i} -> K{i}"]
        if i + 1 < n_units:
            lines.append(f"s{i} -> v{i + 1}")
    lines.append("simulate { t_end = 1 s, output_step = 10 ms, method = \"LSODA\", rtol = 1e-6, atol = 1e-9 }")
    return "\n".join(lines) + "\n"


def hand_rhs(n: int):
    """The same chain written by hand with numpy. States (as bgdsl orders them: per unit p_i, q_i)."""
    def rhs(t, x):
        p = x[0::2]
        q = x[1::2]
        v = p / M
        spring = K * q  # force in spring i (between mass i and i+1; the last one to ground)
        # spring i's extension rate: v_i − v_{i+1} (v_{n} = 0)
        dq = v - np.append(v[1:], 0.0)
        push = np.empty(n)
        push[0] = F
        push[1:] = spring[:-1]
        dp = push - B * v - spring
        out = np.empty(2 * n)
        out[0::2] = dp
        out[1::2] = dq
        return out
    return rhs


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def compile_stages(path: Path) -> dict[str, float]:
    t = {}
    t0 = time.perf_counter()
    program, _ = front_end(path)
    t["front end"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    graph = elaborate(program)
    t["elaborate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    causal = assign_causality(graph)
    t["causality"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    system = generate_equations(causal)
    t["equations"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    src = generate_source(system)
    t["codegen"] = time.perf_counter() - t0
    os.environ["BGDSL_CACHE"] = tempfile.mkdtemp()  # a cold cache: the import compiles the module
    t0 = time.perf_counter()
    load(src)
    t["import"] = time.perf_counter() - t0
    t["total"] = sum(t.values())
    return t


BGT_SCRIPT = textwrap.dedent("""
    import sys, time
    import BondGraphTools as bgt
    n = int(sys.argv[1])
    t0 = time.perf_counter()
    model = bgt.new(name="chain")
    F = bgt.new("Se", value=10.0); bgt.add(model, F)
    prev = F
    for i in range(n):
        v = bgt.new("1"); s = bgt.new("0")
        m = bgt.new("I", value=1.0); d = bgt.new("R", value=2.0); k = bgt.new("C", value=0.01)
        bgt.add(model, v, s, m, d, k)
        bgt.connect(prev, v); bgt.connect(v, m); bgt.connect(v, d); bgt.connect(v, s); bgt.connect(s, k)
        prev = s
    t1 = time.perf_counter()
    rel = model.constitutive_relations
    t2 = time.perf_counter()
    print(f"{t1 - t0:.6f} {t2 - t1:.6f} {len(rel)}")
""")


def bgt_time(python: str, n_units: int, timeout: float) -> str:
    try:
        out = subprocess.run([python, "-c", BGT_SCRIPT, str(n_units)], capture_output=True, text=True,
                             timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"> {timeout:.0f} s (stopped)"
    except OSError as exc:
        return f"not run ({exc.strerror})"
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["?"])[-1]
        return f"failed: {last[:60]}"
    # BondGraphTools prints a warning about its missing simulator on stdout; the numbers are the last line
    build, derive, n_rel = out.stdout.strip().splitlines()[-1].split()
    return f"{float(derive):.3f} s ({n_rel} relations; build {float(build):.3f} s)"


def rhs_row(n: int, units: int, path: Path, repeat: int) -> str:
    """One row of table 2: RHS call and whole simulation, generated against hand-written."""
    cm = compile_model(path, ledger=False)  # the physics only, as the hand-written RHS
    ref = hand_rhs(units)
    x = np.random.default_rng(1).normal(size=cm.x0.size)
    err = np.max(np.abs(cm.rhs(0.3, x) - ref(0.3, x)))
    assert err < 1e-9 * (1 + np.max(np.abs(ref(0.3, x)))), f"RHS mismatch {err}"
    calls = max(20, 20000 // units)
    t_gen = best(lambda: [cm.rhs(0.3, x) for _ in range(calls)], repeat) / calls
    t_ref = best(lambda: [ref(0.3, x) for _ in range(calls)], repeat) / calls
    st = SolverSettings(method="LSODA", t_end=1.0 if n <= 1000 else 0.1, output_step=0.01, rtol=1e-6, atol=1e-9)
    results = {}

    def sim(name, fn):
        results[name] = integrate(fn, cm.x0, st)

    s_gen = best(lambda: sim("gen", cm.rhs), max(2, repeat))
    s_ref = best(lambda: sim("ref", ref), max(2, repeat))
    dx = float(np.max(np.abs(results["gen"].y[:, -1] - results["ref"].y[:, -1])))
    return (f"| {5 * units + 1} | {cm.x0.size} | {t_gen * 1e6:.1f} µs | {t_ref * 1e6:.1f} µs | "
            f"{t_gen / t_ref:.2f} | {s_gen:.3f} s | {s_ref:.3f} s | {s_gen / s_ref:.2f} | {dx:.1e} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000], help="elements per model")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--smoke", action="store_true", help="one small size, one repeat (CI)")
    ap.add_argument("--bgt-python", default=os.environ.get("BGT_PYTHON"),
                    help="a Python with BondGraphTools installed (default: $BGT_PYTHON)")
    ap.add_argument("--bgt-timeout", type=float, default=300.0)
    args = ap.parse_args()
    sizes = [100] if args.smoke else args.sizes
    repeat = 1 if args.smoke else args.repeat
    print(f"# bgdsl compiler benchmark — Python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} cores, numpy {np.__version__}")
    tmp = Path(tempfile.mkdtemp())
    warm = tmp / "warm.bg"  # one-time costs (lark tables, pint registry) are not per-model compile time
    warm.write_text(chain_model(2))
    t0 = time.perf_counter()
    compile_stages(warm)
    print(f"one-time start-up (parser tables, unit registry): {time.perf_counter() - t0:.3f} s")
    rows, prev = [], None
    print(f"\n## 1. compile time, text → callable RHS (best of {repeat})\n")
    print("| elements | front end | elaborate | causality | equations | codegen | import | total | growth |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in sizes:
        units = max(1, (n - 1) // 5)
        path = tmp / f"chain_{n}.bg"
        path.write_text(chain_model(units))
        runs = [compile_stages(path) for _ in range(repeat)]
        t = {k: min(r[k] for r in runs) for k in runs[0]}
        growth = "" if prev is None else f"{math.log(t['total'] / prev[1]) / math.log(n / prev[0]):.2f}"
        prev = (n, t["total"])
        rows.append((n, units, path))
        print(f"| {5 * units + 1} | " + " | ".join(f"{t[k]:.3f}" for k in
              ("front end", "elaborate", "causality", "equations", "codegen", "import", "total")) + f" | {growth} |")
    print("\n## 2. generated RHS against a hand-written numpy RHS (same equations)\n")
    print("| elements | states | RHS call bgdsl | RHS call numpy | ratio | simulation bgdsl | simulation numpy "
          "| ratio | max |Δx| at t_end |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n, units, path in rows:
        print(rhs_row(n, units, path, repeat))
    print("\n## 3. BondGraphTools equation derivation (symbolic; its simulator does not install here)\n")
    if not args.bgt_python:
        print("skipped: pass --bgt-python PATH (a venv with `pip install bondgraphtools`) or set BGT_PYTHON")
        return 0
    print("| elements | bgdsl total compile | BondGraphTools constitutive_relations |")
    print("|---:|---:|---:|")
    for n, units, path in rows:
        if args.smoke and n > 100:
            continue
        t = compile_stages(path)["total"]
        print(f"| {5 * units + 1} | {t:.3f} s | {bgt_time(args.bgt_python, units, args.bgt_timeout)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
