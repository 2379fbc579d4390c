"""Reach of variants (issue 16, item 5): `use`/`set` name nested instances, sweep values compose
with a variant's own `set` lines, and `--all-variants` runs the model as written as `default`.

Values are compared exactly: elaboration folds parameters into IEEE constants by the same
arithmetic whichever way a value is written, so a nested `set` and the same value written at the
instance give identical laws, and 2·5 is exactly 10.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bgdsl.compiler.check import check_file
from bgdsl.compiler.elaborate import elaborate
from bgdsl.compiler.variants import all_variants, masking_sets
from bgdsl.units import Dim, Quantity

CASES = Path(__file__).parent / "cases" / "userline"
INERTIA = Dim(mass=1, length=2)

SWEPT = """model swept "a flywheel and a damper; the variants change J and derive c from it"
param J = 1 kg*m^2
param c = 0.1 N*m*s/rad
M : I(J, p0 = 1 kg*m^2/s)
D : R(c)
w : 1
w -> M
w -> D
variant heavy "twice the inertia, a damper that follows it"
  set J = 2 * J
  set c = 0.1 * J / (1 kg*m^2) * 1 N*m*s/rad
end
variant heavier extends heavy
  set J = 1.5 * J
end
variant fixed "an inertia of its own"
  set J = 3 kg*m^2
end
simulate { t_end = 1 s }
"""


def _program(tmp_path: Path, text: str, name: str = "m.bg"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    program, diags = check_file(path)
    assert program is not None and not [d for d in diags if d.is_error], diags
    return program


def _value(graph, element: str) -> float:
    return graph.elements[element].value.value


# ---------------------------------------------------------------- nested instances


def _nested(tmp_path: Path, drive_line: str | None = None):
    """The nested_use_set case in tmp_path (its bad variant dropped), optionally with the gear
    line of drives.bg replaced."""
    drives = (CASES / "nested_use_set" / "drives.bg").read_text(encoding="utf-8")
    if drive_line is not None:
        drives = drives.replace('gear : Gear(ratio = i, a_side = "speed")', drive_line)
    (tmp_path / "drives.bg").write_text(drives, encoding="utf-8")
    main = (CASES / "nested_use_set" / "main.bg").read_text(encoding="utf-8")
    main = main.split("variant bad")[0] + "simulate { t_end = 0.1 s }\n"
    return _program(tmp_path, main, "main.bg")


def test_use_names_a_nested_instance(tmp_path):
    program = _nested(tmp_path)
    assert elaborate(program).instances["drive.gear"].fidelity == "efficiency"
    graph = elaborate(program, "ideal_gear")
    assert graph.instances["drive.gear"].fidelity == "ideal"
    assert "drive.gear.loss" not in graph.elements  # the ideal stage has no loss resistor


def test_set_of_a_nested_instance_is_its_argument(tmp_path):
    """`set drive.gear.eta = eta_g` (a model parameter, 0.9) gives the gear the law it has when
    drives.bg itself says `eta = 0.9`; the model as written keeps the default 0.99."""
    worse = elaborate(_nested(tmp_path), "worse").elements["drive.gear.loss"].law
    written = tmp_path / "written"
    written.mkdir()
    direct = elaborate(_nested(written, 'gear : Gear(ratio = i, a_side = "speed", eta = 0.9)'))
    assert worse == direct.elements["drive.gear.loss"].law
    assert worse != elaborate(_nested(tmp_path)).elements["drive.gear.loss"].law


def test_an_inherited_nested_set_is_moot_where_the_part_is_gone(tmp_path):
    graph = elaborate(_nested(tmp_path), "direct")  # extends worse, whose set names drive.gear
    assert "drive.gear" not in graph.instances and graph.instances["drive"].fidelity == "direct"


# ---------------------------------------------------------------- sweeps and a variant's `set`


@pytest.mark.parametrize(("variant", "J", "c"), [
    ("default", 5.0, 0.1),        # the swept value replaces the declared 1 kg*m^2
    ("heavy", 10.0, 1.0),         # set J = 2 * J on the swept 5; c follows the variant's J
    ("heavier", 15.0, 1.0),       # its base's lines first (c from J = 10), then 1.5 * J
    ("fixed", 3.0, 0.1),          # a set that does not use J keeps its own value
])
def test_a_sweep_value_composes_with_the_variants_set(tmp_path, variant, J, c):
    graph = elaborate(_program(tmp_path, SWEPT), variant, sets={"J": Quantity(5.0, INERTIA)})
    assert (_value(graph, "M"), _value(graph, "D")) == pytest.approx((J, c), rel=1e-15)  # round-off of 0.1·10


def test_sets_that_mask_a_sweep_are_named(tmp_path):
    program = _program(tmp_path, SWEPT)
    assert masking_sets(program, "heavy", ["J"]) == {}
    assert masking_sets(program, "default", ["J"]) == {}
    fixed = masking_sets(program, "fixed", ["J", "c"])
    assert list(fixed) == ["J"] and fixed["J"].span.line == 17


def test_plan_warns_where_a_sweep_changes_nothing(tmp_path, capsys):
    from bgdsl.runner.batch import parse_sweep, plan

    path = tmp_path / "swept.bg"
    path.write_text(SWEPT, encoding="utf-8")
    jobs = plan(path, ["heavy", "fixed"], [parse_sweep("J=1 kg*m^2, 2 kg*m^2")], out_root=tmp_path / "out")
    assert [j.variant for j in jobs] == ["heavy", "heavy", "fixed", "fixed"]
    err = capsys.readouterr().err
    assert "variant `fixed` sets `J` without using it" in err and f"{path}:17" in err
    assert "`heavy`" not in err


# ---------------------------------------------------------------- --all-variants


def test_all_variants_starts_with_the_model_as_written(tmp_path):
    program = _program(tmp_path, SWEPT)
    assert all_variants(program) == ["default", "heavy", "heavier", "fixed"]


def test_plan_of_all_variants_includes_default(tmp_path):
    from bgdsl.runner.batch import plan

    path = tmp_path / "swept.bg"
    path.write_text(SWEPT, encoding="utf-8")
    jobs = plan(path, None, all_variants=True, out_root=tmp_path / "out")
    assert [j.variant for j in jobs] == ["default", "heavy", "heavier", "fixed"]
