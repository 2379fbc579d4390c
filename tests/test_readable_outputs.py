"""Readable outputs (issue #15, item 6): the variant comparison, the report header, the Sankey's
grouping of small flows, the co-simulated solver line, and `bgdsl plot`.

References: the free mass-spring-damper of tests/models/spring_chain.bg dissipates all of its
spring's initial energy ½·k·q0² (0.5 J at k = 100 N/m, 1 J at k = 200 N/m; after 8 s at
b = 2 N·s/m what is left, e^(-16) of it, is below 1e-6 J). The comparison's deltas are checked
against the differences of the variants' own summaries, and its text for what it must not show.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

from bgdsl.cli import EXIT_OK, EXIT_USAGE, main
from bgdsl.report.figures import SANKEY_GROUP_SHARE, other_label, sankey_flows
from bgdsl.report.markdown import _steps_text, header_quote

MODELS = Path(__file__).resolve().parent / "models"
CHAIN = MODELS / "spring_chain.bg"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def chain_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("chain")
    assert main(["run", str(CHAIN), "--all-variants", "-o", str(out)]) == EXIT_OK
    return out / "spring_chain"


def _summary(model_dir: Path, variant: str) -> dict:
    return json.loads((model_dir / variant / "summary.json").read_text(encoding="utf-8"))


def test_comparison_deltas_against_parent_and_baseline(chain_run):
    df = pd.read_csv(chain_run / "comparison.csv", keep_default_na=False).set_index("variant")
    d = {v: _summary(chain_run, v)["totals"]["dissipated_J"] for v in ("baseline", "stiff", "stiff_light")}
    # the analytic references: ½·k·q0², to the 1e-6 J the damper leaves in the oscillator by t_end
    assert d["baseline"] == pytest.approx(0.5, abs=1e-6)
    assert d["stiff"] == pytest.approx(1.0, abs=1e-6)
    assert df.loc["stiff_light", "parent"] == "stiff"
    # the deltas are the differences of the summaries, to the CSV's 12 significant digits
    assert float(df.loc["stiff_light", "delta_parent.dissipated_J"]) == pytest.approx(
        d["stiff_light"] - d["stiff"], rel=1e-9)
    assert float(df.loc["stiff_light", "delta.dissipated_J"]) == pytest.approx(
        d["stiff_light"] - d["baseline"], rel=1e-9)
    assert df.loc["baseline", "delta_parent.dissipated_J"] == ""  # no parent: empty, not nan


def test_comparison_md_is_readable(chain_run):
    md = (chain_run / "comparison.md").read_text(encoding="utf-8")
    assert "nan" not in md.lower()
    # 3–4 significant digits: no number with five or more digits after its leading ones
    long_numbers = [m for m in re.findall(r"[-+]?\d[\d.]*", md) if len(m.replace(".", "").lstrip("+-0")) > 4
                    and "." in m]
    assert long_numbers == []
    row = next(line for line in md.splitlines() if line.startswith("| [`stiff_light`]"))
    assert "extends `stiff`" in row and "set b = 0.5 N*s/m" in row
    assert "set k = 200 N/m" not in row  # the parent's line is the parent's
    assert "Δ parent -0.0183" in md  # 0.9817 J − 1 J, to 3 digits
    assert (chain_run / "comparison.png").read_bytes()[:8] == PNG_MAGIC
    assert "](comparison.png)" in md


def test_header_shows_the_variant_not_the_model_doc(chain_run):
    # the model's doc says k = 100 N/m; the variant `stiff` runs at 200 N/m
    report = (chain_run / "stiff" / "report.md").read_text(encoding="utf-8")
    head = report.split("\n\n")[1]
    assert "k = 200 N/m instead of 100 N/m" in head and "`set k = 200 N/m`" in head
    assert "with k = 100 N/m" not in head
    as_written = (chain_run / "baseline" / "report.md").read_text(encoding="utf-8").split("\n\n")[1]
    assert "with k = 100 N/m" in as_written  # a variant that changes nothing quotes the model's doc


def test_header_quote_names_cli_overrides():
    lines = header_quote({"name": "m", "doc": "at 600 rpm"},
                         {"name": "default", "doc": None, "definition": [], "cli_use": [],
                          "cli_set": ["n_op = 650 rpm"]})
    assert "600 rpm" not in lines[0] and "`--set n_op = 650 rpm`" in lines[0]


def test_cosim_solver_line_gives_macro_and_unit_steps():
    solver = {"n_steps": 3006, "nfev": 0}
    text = _steps_text(solver, {"macro_steps": 3006, "rejected_steps": 0,
                                "unit_steps": {"mech_L": 3006, "model": 3006}})
    assert "rhs calls" not in text and "3006 macro steps" in text and "mech\\_L 3006" in text
    assert _steps_text({"n_steps": 5, "nfev": 11}, None) == "5 steps, 11 rhs calls"


def _ledger(supplies: dict[str, float]):
    elements = [SimpleNamespace(element=n, kind="Se", role="supply", supplied_J=e) for n, e in supplies.items()]
    return SimpleNamespace(elements=elements)


def test_sankey_groups_small_categories_and_keeps_the_energy():
    cats = {"bearings": 60.0, "motor": 37.0, "gears": 1.5, "seals": 1.0, "structure": 0.5}
    cats = {c: {"dissipated_J": e, "stored_J": 0.0} for c, e in cats.items()}
    _left, middle, _right, flows = sankey_flows(_ledger({"src": 100.0}), cats)
    names = [m[0] for m in middle]
    small = [c for c, v in cats.items() if v["dissipated_J"] < SANKEY_GROUP_SHARE * 100.0]
    assert names == ["bearings", "motor", other_label(small)]
    assert sum(m[1] for m in middle) == pytest.approx(100.0, rel=1e-12)  # nothing lost by grouping
    assert sum(f[2] for f in flows if f[1] == "dissipated") == pytest.approx(100.0, rel=1e-12)
    # one small category alone is not grouped: its own name says more than "other"
    cats1 = {c: v for c, v in cats.items() if c in ("bearings", "motor", "gears")}
    assert [m[0] for m in sankey_flows(_ledger({"src": 98.5}), cats1)[1]] == ["bearings", "motor", "gears"]


def test_plot_writes_png_with_signals(chain_run, tmp_path, capsys):
    out = tmp_path / "p.png"
    assert main(["plot", str(chain_run / "stiff"), "M.f", "K.e", "K.q", "-o", str(out)]) == EXIT_OK
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert "3 signals" in capsys.readouterr().out


def test_plot_unknown_signal_has_did_you_mean(chain_run, tmp_path, capsys):
    code = main(["plot", str(chain_run / "stiff"), "M.ff", "-o", str(tmp_path / "p.png"), "--messages", "concise"])
    err = capsys.readouterr().err
    assert code == EXIT_USAGE and "EX090" in err and "`M.f`" in err
    assert not (tmp_path / "p.png").exists()


def _png_size(path: Path) -> tuple[int, int]:
    import struct

    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    return struct.unpack(">II", data[16:24])


def test_power_figure_gives_storage_its_own_panel(chain_run, tmp_path):
    from bgdsl.report.figures import DPI

    # the oscillator exchanges energy with its storage: the figure grows a panel for it (7.2 in
    # tall instead of the 5 in of one panel, at DPI pixels per inch)
    assert _png_size(chain_run / "stiff" / "power.png")[1] == round(7.2 * DPI)
