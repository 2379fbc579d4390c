"""Components with fidelity levels: selection precedence, interface consistency, plug-in registry."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from bgdsl.compiler.check import check_file
from bgdsl.compiler.elaborate import elaborate
from bgdsl.compiler.pipeline import compile_model, front_end
from bgdsl.compiler.variants import check_cli_uses
from bgdsl.diagnostics import CompileError
from bgdsl.ir import registry
from bgdsl.ir.registry import Implementation, PortSpec

HERE = Path(__file__).parent / "models" / "components"


def fidelities(variant=None, uses=()):
    program, _ = front_end(HERE / "selection.bg")
    graph = elaborate(program, variant, uses)
    return {n: i.fidelity for n, i in graph.instances.items()}


def test_default_fidelity_when_nothing_chooses():
    assert fidelities() == {"B1": "weak", "B2": "weak", "C1": "weak"}


def test_component_type_then_glob_then_instance_along_the_variant_chain():
    # all_strong: by type; b_weak extends it and a glob wins for B*; b1_strong names one instance
    assert fidelities("all_strong") == {"B1": "strong", "B2": "strong", "C1": "strong"}
    assert fidelities("b_weak") == {"B1": "weak", "B2": "weak", "C1": "strong"}
    assert fidelities("b1_strong") == {"B1": "strong", "B2": "weak", "C1": "strong"}


def test_command_line_wins_over_the_variant():
    assert fidelities("b1_strong", [("B1", "weak"), ("C*", "weak")]) == {"B1": "weak", "B2": "weak", "C1": "weak"}
    # the last --use of several wins
    assert fidelities(None, [("Damper", "strong"), ("Damper", "weak")])["B2"] == "weak"


def test_swap_changes_nothing_but_the_fidelity():
    weak = compile_model(HERE / "selection.bg", ledger=False)
    strong = compile_model(HERE / "selection.bg", uses=[("B1", "strong")], ledger=False)
    assert weak.state_names == strong.state_names
    assert [c for c in weak.variables] == [c for c in strong.variables]
    assert strong.graph.instances["B1"].fidelity == "strong"


def test_cli_uses_are_validated():
    program, _ = front_end(HERE / "selection.bg")
    graph = elaborate(program)
    problems = check_cli_uses(program, graph.instances, [("X*", "weak"), ("B1", "strng")])
    assert [d.code for d in problems] == ["EV004", "EV003"]
    assert "did you mean `strong`" in problems[1].help


def test_builtin_with_different_ports_is_rejected_naming_the_port():
    _program, diags = check_file(HERE / "wrong_port.bg")
    errors = [d for d in diags if d.is_error]
    assert errors and all(d.code == "ER017" for d in errors)
    text = " ".join(d.message for d in errors)
    assert "`in_`" in text and "`out`" in text  # both interface ports named
    assert errors[0].span.line == 6  # the fidelity line


def _brake_factory(c: float):
    def torque(omega: float) -> float:
        return c * omega
    return torque


def _expand_brake(ctx) -> None:
    c = float(ctx.param("c"))
    ctx.element("r", "R", law=("e", "f", ctx.ext(f"{__name__}:_brake_factory", {"c": c}, ctx.law_var("f"))))
    ctx.bond("shaft", "r")


class _EntryPoint:
    """What importlib.metadata returns for a plug-in's `bgdsl.implementations` entry point."""

    name = "acme"
    value = f"{__name__}:plugin_implementations"

    def load(self):
        return plugin_implementations


def plugin_implementations():
    return [Implementation("acme.viscous_brake", {"shaft": PortSpec("rotational")}, params=("c",),
                           doc="viscous brake from a plug-in", expand=_expand_brake)]


@pytest.fixture
def plugin(monkeypatch):
    def entry_points(group=None):
        return [_EntryPoint()] if group == registry.ENTRY_POINT_GROUP else []

    monkeypatch.setattr(registry.metadata, "entry_points", entry_points)
    registry.registry.cache_clear()
    yield
    registry.registry.cache_clear()


def test_plugin_implementation_loads_through_the_entry_point_group(plugin):
    from bgdsl.energy.ledger import build_ledger
    from bgdsl.runner.simulate import run_variant

    cm = compile_model(HERE / "plugin_model.bg")
    run = run_variant(cm, None)
    assert run.ok
    ledger = build_ledger(cm, run.ode, run.table)
    # J = 0.1, ω0 = 10 rad/s, c = 0.5: ω = ω0·exp(−c t / J); dissipated = ½Jω0²(1 − e^(−2ct/J))
    expected = 0.5 * 0.1 * 100 * (1 - math.exp(-2 * 0.5 * 2.0 / 0.1))
    brake = next(r for r in ledger.elements if r.element == "brk.r")
    # rtol 1e-9 in the model: 1e-6 relative leaves room for the output grid's interpolation
    assert brake.dissipated_J == pytest.approx(expected, rel=1e-6)
    assert brake.category == "brakes"


def test_without_the_plugin_the_builtin_is_unknown():
    registry.registry.cache_clear()
    _program, diags = check_file(HERE / "plugin_model.bg")
    assert [d.code for d in diags if d.is_error] == ["ER013"]


# ---------------------------------------------------------------- variant simulate settings

_VARIANT_SETTINGS = """\
model vs
param T = 2 s
Se : Se(1 V)
R1 : R(1 ohm)
C1 : C(1 F)
j : 1
Se -> j
j -> R1
j -> C1
variant fine "finer output"
  simulate { output_step = 1 ms, rtol = 1e-9, cosim { macro_step = 0.2 ms } }
end
variant finer extends fine
  simulate { t_end = T, cosim { scheme = jacobi } }
end
simulate { t_end = 1 s, output_step = 10 ms, cosim { macro_step = 50 us, scheme = gauss_seidel } }
"""


def test_variant_simulate_settings_override_and_merge(tmp_path):
    path = tmp_path / "vs.bg"
    path.write_text(_VARIANT_SETTINGS)
    base = dict(compile_model(path).graph.settings)
    fine = dict(compile_model(path, "fine").graph.settings)
    finer = dict(compile_model(path, "finer").graph.settings)
    assert base["output_step"] == 0.01 and base["cosim"] == {"macro_step": pytest.approx(50e-6),
                                                             "scheme": "gauss_seidel"}
    assert fine["output_step"] == 0.001 and fine["rtol"] == 1e-9 and fine["t_end"] == 1.0
    # a cosim block is merged key by key: fine changes the macro step and keeps the scheme
    assert fine["cosim"] == {"macro_step": pytest.approx(0.2e-3), "scheme": "gauss_seidel"}
    # along extends: the base variant's settings first, the nearest variant's win; parameters allowed
    assert finer["t_end"] == 2.0 and finer["rtol"] == 1e-9
    assert finer["cosim"] == {"macro_step": pytest.approx(0.2e-3), "scheme": "jacobi"}


def test_variant_simulate_settings_are_checked(tmp_path):
    path = tmp_path / "vs.bg"
    path.write_text(_VARIANT_SETTINGS.replace("rtol = 1e-9", "rtol = 1e-9, output_stp = 1 ms"))
    with pytest.raises(CompileError) as exc:
        compile_model(path)
    (diag,) = [d for d in exc.value.diagnostics if d.is_error]
    assert diag.code == "ER016" and "output_stp" in diag.message and diag.span.line == 11
