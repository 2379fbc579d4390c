"""Property: the LTI fast path (bgdsl/compiler/linear.py, dx/dt = A·x + B·u(t) + c) computes the
same right-hand side as the general straight-line code, on random linear bond graphs.

The models (hypothesis): 1- and 0-junctions in a random bipartite network (each 0-junction joined
to one 1-junction, plus random extra joins, some through a TF, each bond in a random direction);
every 1-junction carries one I, every 0-junction one C (so every storage element is in integral
causality and there is no algebraic loop: the model is linear by construction), and zero to two
R's and an optional effort or flow source, constant or sinusoidal in t. Element values are
log-uniform over two decades, initial states and evaluation points random.

The same equation system is generated twice — with the fast path forced on (`LTI_MIN_STATES` 0)
and off — and both modules are loaded as the product loads them. Compared: the whole RHS vector
(derivatives, the ledger's integrated powers and activities) at random (t, x), and, without the
ledger, the exact Jacobian `JAC` against the general code's column differences (exact for an
affine function, up to rounding).

Tolerance 1e-9 relative to the largest entry (+1e-9 absolute): the fast path multiplies the
coefficients out along the sorted assignments, so it rounds differently, by a few ulps per
operation over a few dozen operations (~1e-14); a wrong coefficient or a missed term is an
error of order one.
"""

from __future__ import annotations

import os
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bgdsl.compiler import codegen
from bgdsl.compiler.causality import assign_causality
from bgdsl.compiler.elaborate import elaborate
from bgdsl.compiler.equations import EquationSystem, generate_equations
from bgdsl.compiler.pipeline import front_end

RTOL = ATOL = 1e-9


@pytest.fixture(scope="module", autouse=True)
def _codegen_cache(tmp_path_factory):
    """Generated modules go to a cache of this module's own (hundreds of throw-away models)."""
    old = os.environ.get("BGDSL_CACHE")
    os.environ["BGDSL_CACHE"] = str(tmp_path_factory.mktemp("lti_codegen"))
    yield
    if old is None:
        os.environ.pop("BGDSL_CACHE", None)
    else:
        os.environ["BGDSL_CACHE"] = old


values = st.floats(min_value=-1.0, max_value=1.0).map(lambda e: 10.0 ** e)  # 0.1 … 10
initials = st.floats(min_value=-1.0, max_value=1.0)


@st.composite
def sources(draw, kind: str, unit: str) -> str | None:
    """No source, a constant one, or a0 + a·sin(w·t + phi) in `unit`."""
    form = draw(st.sampled_from(["none", "const", "sine"]))
    if form == "none":
        return None
    a0 = draw(initials)
    if form == "const":
        return f"{kind}({a0:.6g} {unit})"
    a, w, phi = draw(values), draw(values), draw(initials)
    return f"{kind}({kind[1].lower()} = {a0:.6g} {unit} + {a:.6g} {unit} * sin({w:.6g} rad/s * t + {phi:.6g}))"


@st.composite
def linear_models(draw) -> str:
    """The text of a random linear mechanical (translational) bond graph, as described above."""
    n1, n0 = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    lines = ["model lti_random"]
    bonds: list[tuple[str, str]] = []

    def bond(a: str, b: str) -> None:
        bonds.append((a, b) if draw(st.booleans()) else (b, a))

    for i in range(n1):
        lines += [f"j{i} : 1", f"M{i} : I({draw(values):.6g} kg, p0 = {draw(initials):.6g} kg*m/s)"]
        bond(f"j{i}", f"M{i}")
        for r in range(draw(st.integers(0, 2))):
            lines.append(f"Ra{i}_{r} : R({draw(values):.6g} N*s/m)")
            bond(f"j{i}", f"Ra{i}_{r}")
        src = draw(sources("Se", "N"))
        if src:
            lines.append(f"F{i} : {src}")
            bonds.append((f"F{i}", f"j{i}"))
    for k in range(n0):
        lines += [f"z{k} : 0", f"K{k} : C({draw(values):.6g} m/N, q0 = {draw(initials) * 0.1:.6g} m)"]
        bond(f"z{k}", f"K{k}")
        for r in range(draw(st.integers(0, 2))):
            lines.append(f"Rb{k}_{r} : R({draw(values):.6g} N*s/m)")
            bond(f"z{k}", f"Rb{k}_{r}")
        src = draw(sources("Sf", "m/s"))
        if src:
            lines.append(f"V{k} : {src}")
            bonds.append((f"V{k}", f"z{k}"))
    joins = {(k % n1, k) for k in range(n0)}
    joins |= set(draw(st.lists(st.tuples(st.integers(0, n1 - 1), st.integers(0, n0 - 1)), max_size=3)))
    for n, (i, k) in enumerate(sorted(joins)):
        if draw(st.booleans()):  # through a transformer: a 1-junction's flow in, a 0-junction's effort back
            lines.append(f"T{n} : TF({draw(values):.6g})")
            ends = [f"j{i}", f"T{n}", f"z{k}"]
            if draw(st.booleans()):  # power the other way through it
                ends.reverse()
            bonds += [(ends[0], ends[1]), (ends[1], ends[2])]
        else:
            bond(f"j{i}", f"z{k}")
    lines += [f"{a} -> {b}" for a, b in bonds]
    return "\n".join(lines) + "\n"


def _system(tmp_path, text: str) -> EquationSystem:
    path = tmp_path / "lti_random.bg"
    path.write_text(text, encoding="utf-8")
    program, _warnings = front_end(path)
    return generate_equations(assign_causality(elaborate(program)))


def _module(system: EquationSystem, lti: bool, ledger: bool):
    with mock.patch.object(codegen, "LTI_MIN_STATES", 0 if lti else 10**9):
        source = codegen.generate_source(system, ledger=ledger)
    assert ("LTI = True" in source) == lti, "the fast path refused a linear model" if lti else source
    return codegen.load(source).module


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(text=linear_models(), seed=st.integers(0, 2**32 - 1))
def test_lti_path_agrees_with_the_general_path(tmp_path, text: str, seed: int) -> None:
    system = _system(tmp_path, text)
    rng = np.random.default_rng(seed)
    for ledger in (True, False):
        fast, general = _module(system, True, ledger), _module(system, False, ledger)
        n = len(general.X0)
        for _ in range(3):
            t, x = float(rng.uniform(0.0, 10.0)), rng.uniform(-1.0, 1.0, n)
            ref = general.rhs(t, x)
            scale = float(np.max(np.abs(ref)))
            np.testing.assert_allclose(fast.rhs(t, x), ref, rtol=RTOL, atol=ATOL * (1.0 + scale), err_msg=text)
        if not ledger:  # the exact Jacobian: A, against the general code's columns (affine: exact differences)
            t, x = float(rng.uniform(0.0, 10.0)), rng.uniform(-1.0, 1.0, n)
            base = general.rhs(t, x)
            columns = np.column_stack([general.rhs(t, x + e) - base for e in np.eye(n)])
            jac = fast.JAC(t, x)
            jac = jac.toarray() if hasattr(jac, "toarray") else np.asarray(jac)
            scale = float(np.max(np.abs(columns)))
            np.testing.assert_allclose(jac, columns, rtol=RTOL, atol=ATOL * (1.0 + scale), err_msg=text)
