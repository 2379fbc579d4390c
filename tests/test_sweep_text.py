"""Sweeps of text and instance parameters, `--set`/`set:` in batches, and the sweep plot's units
(issue #15, item 7; docs/batch.md).

References: the unit conversion of the plot is checked against the definition of rpm (2π/60 rad/s);
a text sweep's job must compile with the designation it names (its summary records it).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from bgdsl.runner.batch import parse_sweep, plan
from bgdsl.runner.jobs import BatchError, Job
from bgdsl.runner.study import load_study, plan_study
from bgdsl.runner.study_report import display_values
from bgdsl.runner.worker import execute_job

REPO = Path(__file__).resolve().parents[1]
DRIVETRAIN = REPO / "models" / "examples" / "drivetrain.bg"
BEARING = Path(__file__).resolve().parent / "models" / "bearing_drive.bg"


def test_sweep_keeps_the_unit_typed():
    s = parse_sweep("n_op=550..650 rpm:3")  # one unit for both ends, as in the issue
    assert s.unit == "rpm"
    assert [v.value for v in s.values] == pytest.approx([550 * 2 * math.pi / 60, 600 * 2 * math.pi / 60,
                                                         650 * 2 * math.pi / 60], rel=1e-12)
    shown, unit = display_values(pd.Series([v.value for v in s.values]), s.unit)
    assert unit == "rpm" and list(shown) == pytest.approx([550, 600, 650], rel=1e-12)
    assert parse_sweep("x=1 m, 2 mm").unit is None  # mixed units: plotted in SI, said so
    assert display_values(pd.Series([1.0]), None)[1] == "SI"


def test_text_sweep_of_an_instance_parameter(tmp_path):
    jobs = plan(BEARING, None, [parse_sweep("B.series=6205,6206-2Z")], out_root=tmp_path)
    assert [dict(j.params)["B.series"] for j in jobs] == ['"6205"', '"6206-2Z"']
    assert [j.point for j in jobs] == ["B.series=6205", "B.series=6206-2Z"]
    assert Job.from_json(jobs[1].to_json()) == jobs[1]  # text values survive the trip to a worker
    record = execute_job(jobs[1])
    assert record["status"] == "ok", record.get("error")
    doc = json.loads((jobs[1].directory / "summary.json").read_text(encoding="utf-8"))
    assert doc["fidelity"]["B"]["params"]["series"] == "6206-2Z"


@pytest.mark.parametrize(("sweep", "words"), [
    ("Bx.series=6205,6206", "no instance `Bx` (did you mean `B`?)"),
    ("B.serie=6205,6206", "no parameter `serie` (did you mean `series`?)"),
    ("J=1 kgg", "unknown unit `kgg`"),
])
def test_bad_sweeps_are_refused_before_running(tmp_path, sweep, words):
    with pytest.raises(BatchError) as info:
        plan(BEARING, None, [parse_sweep(sweep)], out_root=tmp_path)
    assert words in str(info.value)


def test_set_in_a_batch_and_a_study(tmp_path):
    jobs = plan(DRIVETRAIN, ["baseline"], [parse_sweep("J_out=0.5 kg*m^2, 1 kg*m^2")], out_root=tmp_path,
                sets=["T_drive=3 N*m"])
    assert all(j.sets == ("T_drive=3 N*m",) for j in jobs)
    plain = plan(DRIVETRAIN, ["baseline"], [parse_sweep("J_out=0.5 kg*m^2, 1 kg*m^2")], out_root=tmp_path)
    assert {j.key() for j in jobs}.isdisjoint(j.key() for j in plain)  # a --set changes the result
    with pytest.raises(BatchError, match="did you mean `T_drive`"):
        plan(DRIVETRAIN, ["baseline"], [], out_root=tmp_path, sets=["T_driv=3 N*m"])
    study = tmp_path / "study.yaml"
    study.write_text(f"model: {DRIVETRAIN}\nvariants: [baseline]\nset: {{T_drive: 3 N*m}}\n", encoding="utf-8")
    assert [j.sets for j in plan_study(load_study(study))] == [("T_drive=3 N*m",)]
    study.write_text(f"model: {DRIVETRAIN}\nvariants: [baseline]\nset: {{T_driv: 3 N*m}}\n", encoding="utf-8")
    with pytest.raises(Exception, match=r"study.yaml:3: set: .*did you mean `T_drive`"):
        plan_study(load_study(study))
