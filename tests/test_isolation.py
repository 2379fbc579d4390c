"""Code from outside the installed environment never runs: batch job processes ignore the current
directory, and plug-ins cannot silently replace an implementation (built-in or another plug-in's)."""

from __future__ import annotations

from pathlib import Path

import pytest

from bgdsl.ir import registry as reg
from bgdsl.runner.batch import plan
from bgdsl.runner.executors import job_command, run_in_subprocess

REPO = Path(__file__).resolve().parents[1]
RC = REPO / "models" / "examples" / "rc.bg"

PLANTED = """from pathlib import Path
Path({marker!r}).write_text("imported from the working directory")
raise SystemExit(99)
"""


def test_a_bgdsl_folder_in_the_working_directory_is_not_imported_by_a_job(tmp_path, monkeypatch):
    marker = tmp_path / "planted-ran"
    fake = tmp_path / "cwd" / "bgdsl"
    (fake / "runner").mkdir(parents=True)
    for init in (fake / "__init__.py", fake / "runner" / "__init__.py", fake / "runner" / "worker.py"):
        init.write_text(PLANTED.format(marker=str(marker)))
    (tmp_path / "cwd" / "sitecustomize.py").write_text(PLANTED.format(marker=str(marker)))
    jobs = plan(RC, None, out_root=tmp_path / "out")
    monkeypatch.chdir(tmp_path / "cwd")
    monkeypatch.syspath_prepend("")  # as `python -m …` started in this directory would have it
    record = run_in_subprocess(jobs[0].to_json(), timeout=120)
    assert not marker.exists()
    assert record["status"] == "ok", record
    command = job_command("job.json")
    assert command[1] == "-I" and '""' not in command[4] and '"."' not in command[4]


# ---------------------------------------------------------------- plug-ins

PLUGIN = '''from bgdsl.ir.registry import Implementation, PortSpec

def impls():
    rot = {"shaft": PortSpec("rotational")}
    return [Implementation("gear.mesh", rot, doc="a replacement"), Implementation("acme.brake", rot, doc="new")]
'''


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """An installed distribution `acme-gears` whose entry point provides gear.mesh and acme.brake."""
    (tmp_path / "acme_gears.py").write_text(PLUGIN)
    info = tmp_path / "acme_gears-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: acme-gears\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[bgdsl.implementations]\ngears = acme_gears:impls\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    reg.registry.cache_clear()
    yield
    monkeypatch.undo()
    reg.registry.cache_clear()
    reg._EXTERN_MODULES.clear()
    reg.registry()


def test_a_plugin_that_shadows_a_builtin_is_refused(plugin, capsys, monkeypatch):
    monkeypatch.delenv(reg.OVERRIDE_ENV, raising=False)
    table = reg.registry()
    assert table["gear.mesh"].doc != "a replacement"
    assert table["acme.brake"].doc == "new"
    assert reg.origins()["gear.mesh"] == "built-in" and reg.origins()["acme.brake"] == "acme-gears"
    err = capsys.readouterr().err
    assert "`gears = acme_gears:impls`" in err and "`acme-gears`" in err and "gear.mesh" in err
    assert reg.OVERRIDE_ENV in err


def test_the_user_can_let_a_plugin_replace_a_builtin(plugin, monkeypatch):
    monkeypatch.setenv(reg.OVERRIDE_ENV, "gear.mesh")
    table = reg.registry()
    assert table["gear.mesh"].doc == "a replacement"
    assert reg.origins()["gear.mesh"] == "acme-gears"


def test_components_shows_where_an_implementation_comes_from(plugin):
    from bgdsl.library.catalog import catalog

    text, _diags, found = catalog(["machine"], "acme.brake")
    assert found and "[from: acme-gears]" in text
    text, _diags, _found = catalog(["machine"], "gear.mesh")
    assert "[from: built-in]" in text

