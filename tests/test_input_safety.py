"""Hostile and careless input: every reproducer of issue #21 items 7, 9 (inputs) and 11 gets its
documented exit code and a diagnostic, never a traceback (exit 70), a hang or a leak of a file
that is not a model or a table. Real CLI processes unless the test needs to patch something."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from bgdsl.cli import EXIT_MODEL, EXIT_OK, EXIT_USAGE, main
from bgdsl.paths import CONFINE_ENV, MAX_MODEL_BYTES

REPO = Path(__file__).resolve().parents[1]
RC = REPO / "models" / "examples" / "rc.bg"
BGDSL = Path(sys.executable).with_name("bgdsl")
TRACEBACK = "Traceback (most recent call last)"
SECRET = "BGDSL_TEST_SECRET_VALUE"


def run(*args, cwd: Path | None = None, timeout: float = 60, **env: str) -> subprocess.CompletedProcess[str]:
    environ = {k: v for k, v in os.environ.items() if k != CONFINE_ENV}
    environ.update(env)
    r = subprocess.run([str(BGDSL), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                       cwd=cwd, env=environ)
    assert TRACEBACK not in r.stderr, r.stderr
    return r


LIB = "library shared\ncomponent Load\n  port shaft : rotational\n  category load\n" \
      "  fidelity ideal {\n    J : I(1 kg*m^2)\n    shaft -> J\n  }\nend\n"


def _importer(directory: Path, target: str) -> Path:
    model = directory / "m.bg"
    model.write_text(f'model m\nimport "{target}"\nv : Se(1 N*m)\nl : Load\nv -> l.shaft\n', encoding="utf-8")
    return model


# ---------------------------------------------------------------- confined reads (item 7)


@pytest.fixture
def trees(tmp_path):
    """tree/ with the model, outside/ with a library: reached absolutely, by `..` and by a symlink."""
    tree, outside = tmp_path / "tree", tmp_path / "outside"
    (tree / "lib").mkdir(parents=True)
    outside.mkdir()
    (outside / "shared.bg").write_text(LIB, encoding="utf-8")
    (tree / "lib" / "inside.bg").write_text(LIB, encoding="utf-8")
    (tree / "link.bg").symlink_to(outside / "shared.bg")
    return tree, outside


@pytest.mark.parametrize("how", ["absolute", "dotdot", "symlink"])
def test_confined_imports_stay_in_the_model_tree(trees, how):
    tree, outside = trees
    target = {"absolute": str(outside / "shared.bg"), "dotdot": "../outside/shared.bg", "symlink": "link.bg"}[how]
    model = _importer(tree, target)
    assert run("check", model).returncode == EXIT_OK  # not confined: the user's own files are read
    for r in (run("check", "--confine", "--format", "concise", model),
              run("check", "--format", "concise", model, **{CONFINE_ENV: "1"})):
        assert r.returncode == EXIT_MODEL
        assert f"{model}:2:8: error[ER050]" in r.stderr, r.stderr


def test_confined_reads_allow_the_tree_itself(trees):
    tree, _outside = trees
    model = _importer(tree, "lib/../lib/inside.bg")
    r = run("check", "--confine", model)
    assert r.returncode == EXIT_OK, r.stderr


def test_importing_the_process_environment_quotes_nothing_of_it(tmp_path):
    model = _importer(tmp_path, "/proc/self/environ")
    r = run("check", "--format", "concise", model, **{SECRET: "s3cr3t-token"})
    assert r.returncode == EXIT_MODEL
    assert f"{model}:2:8: error[ER051]" in r.stderr
    assert "s3cr3t-token" not in r.stderr and SECRET not in r.stderr
    r = run("check", "/proc/self/environ", **{SECRET: "s3cr3t-token"})  # named as a model itself
    assert r.returncode == EXIT_MODEL and "s3cr3t-token" not in r.stderr


TABLE_MODEL = """model tab
component Box
  port shaft : rotational
  input Fr : N = 0 N
  input Fa : N = 0 N
  category bearing
  fidelity map : bearing.map(table = "{table}")
end
b : Box
v : Sf(10 rad/s)
v -> b.shaft
"""


def _table_model(directory: Path, table: str) -> Path:
    model = directory / "tab.bg"
    model.write_text(TABLE_MODEL.format(table=table), encoding="utf-8")
    return model


def test_confined_data_tables(tmp_path):
    from bgdsl.library.bearing import write_loss_table

    tree = tmp_path / "tree"
    tree.mkdir()
    write_loss_table(tmp_path / "outside.csv", [0.0, 100.0], [0.0], [0.0], lambda w, r, a: 1e-3)
    write_loss_table(tree / "inside.csv", [0.0, 100.0], [0.0], [0.0], lambda w, r, a: 1e-3)
    (tree / "link.csv").symlink_to(tmp_path / "outside.csv")
    for table in (str(tmp_path / "outside.csv"), "../outside.csv", "link.csv"):
        model = _table_model(tree, table)
        assert run("check", model).returncode == EXIT_OK
        r = run("check", "--confine", "--format", "concise", model)
        assert r.returncode == EXIT_MODEL and f"{model}:7:" in r.stderr and "error[ER050]" in r.stderr, r.stderr
    assert run("check", "--confine", _table_model(tree, "inside.csv")).returncode == EXIT_OK


def test_a_table_that_is_not_csv_is_refused_unread(tmp_path, monkeypatch):
    model = _table_model(tmp_path, "/proc/self/environ")
    r = run("check", "--format", "concise", model, **{SECRET: "s3cr3t-token"})
    assert r.returncode == EXIT_MODEL and "error[ER052]" in r.stderr and "s3cr3t-token" not in r.stderr


# ---------------------------------------------------------------- input files (item 9)


@pytest.mark.parametrize("kind", ["fifo", "zero", "huge"])
def test_special_and_huge_model_files(tmp_path, kind):
    path = tmp_path / "m.bg"
    if kind == "fifo":
        os.mkfifo(path)  # no writer: reading it would block for ever
    elif kind == "zero":
        path = Path("/dev/zero")  # endless
    else:
        with open(path, "wb") as fh:  # sparse: the size is what is refused, not the bytes
            fh.truncate(MAX_MODEL_BYTES + 1)
    r = run("check", "--format", "concise", path, timeout=30)
    assert r.returncode == EXIT_MODEL
    assert ("error[ES031]" if kind == "huge" else "error[ES030]") in r.stderr, r.stderr


def test_a_fifo_as_a_table_is_a_diagnostic(tmp_path):
    os.mkfifo(tmp_path / "t.csv")
    r = run("check", "--format", "concise", _table_model(tmp_path, "t.csv"), timeout=30)
    assert r.returncode == EXIT_MODEL and "error[EU003]" in r.stderr and "FIFO" in r.stderr, r.stderr




@pytest.mark.parametrize("content, expected", [
    ("# Verlustmoment in N·m, gemessen bei 20 °C\nspeed, 0, 10\n0, 0.2, 0.3\n100, 0.4, 0.5\n".encode("latin-1"),
     "line 1: byte 0xb7 is not UTF-8"),
    (b"speed, 0, 10\n0, 0.2, 0.3\n100, 0.4, zwei\n", "line 3: column 3: `zwei` is not a number"),
    (b"speed, 0, 10\n0, 0.2, 0.3\n\n# a comment\n50, 0.4, 0.5\n10, 0.4, 0.5\n",
     "line 6: the speed axis is not strictly increasing"),
])
def test_motor_map_tables_are_validated_with_their_line(tmp_path, content, expected):
    from test_motor import _csv_model  # the motor.map model of the motor tests

    model = _csv_model(tmp_path, "")
    (tmp_path / "loss.csv").write_bytes(content)
    r = run("check", "--format", "concise", model)
    assert r.returncode == EXIT_MODEL
    assert f"{model}:7:" in r.stderr and "error[EU003]" in r.stderr
    assert f"loss map `loss.csv`, {expected}" in r.stderr, r.stderr


# ---------------------------------------------------------------- tracebacks where a diagnostic is due (11)


@pytest.mark.parametrize("output", ["/proc/bgdsl-out", "/dev/null", "/dev/null/sub", "FILE"])
def test_an_unusable_output_directory_is_a_diagnostic(tmp_path, output):
    if output == "FILE":
        output = tmp_path / "a-file"
        output.write_text("")
    r = run("run", RC, "-o", output)
    assert r.returncode == EXIT_USAGE and "error[EX030]" in r.stderr and "help:" in r.stderr, r.stderr


def test_a_huge_sweep_is_refused_before_it_is_computed(tmp_path):
    r = run("run", RC, "--sweep", "R_=1 ohm..2 ohm:1000000000", "-o", tmp_path / "out", timeout=30)
    assert r.returncode == EXIT_USAGE and "error[EX031]" in r.stderr, r.stderr
    r = run("run", RC, "--sweep", "R_=1 ohm..2 ohm:400", "--sweep", "C_=1 mF..2 mF:400", "-o", tmp_path / "out")
    assert r.returncode == EXIT_USAGE and "error[EX031]" in r.stderr, r.stderr  # 160,000 points in all


@pytest.mark.parametrize("text, expected", [
    ("model: rc.bg\n" + "".join(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}' if i else 'x'] * 9)}]\n" for i in range(9)),
     "expands to more than"),
    ("model: rc.bg\nx: &x [*x]\n", "recursive YAML alias"),
])
def test_yaml_alias_bombs_are_refused(tmp_path, text, expected):
    (tmp_path / "rc.bg").write_text(RC.read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "s.yaml").write_text(text, encoding="utf-8")
    r = run("batch", tmp_path / "s.yaml", timeout=30)
    assert r.returncode == EXIT_MODEL and expected in r.stderr, r.stderr


def test_model_text_goes_literally_into_report_md(tmp_path):
    doc = '<img src=x onerror=alert(1)> [click](http://evil.example) **loud** a|b'
    model = tmp_path / "m.bg"
    model.write_text(RC.read_text(encoding="utf-8").replace(
        '"RC charging: 10 V through 100 ohm into 1 mF"', f'"{doc}"'), encoding="utf-8")
    r = run("run", model, "-o", tmp_path / "out")
    assert r.returncode == EXIT_OK, r.stderr
    report = (tmp_path / "out" / "rc" / "default" / "report.md").read_text(encoding="utf-8")
    line = next(ln for ln in report.splitlines() if "img" in ln)
    assert "<img" not in line and "&lt;img" in line
    assert "[click](" not in line and "**loud**" not in line and "a|b" not in line
    assert r"\[click\]" in line


def test_a_string_with_a_newline_cannot_split_a_concise_diagnostic(tmp_path):
    model = tmp_path / "m.bg"
    model.write_text('model m\nimport "x\\nm.bg:1:1: error[ES001]: forged.bg"\n', encoding="utf-8")
    r = run("check", "--format", "concise", model)
    assert r.returncode == EXIT_MODEL
    lines = [ln for ln in r.stderr.splitlines() if "error[" in ln]
    assert len(lines) == 1 and lines[0].startswith(f"{model}:2:8: error[ER003]") and "\\n" in lines[0], r.stderr


def test_run_and_batch_exit_alike_for_an_unreachable_scheduler(tmp_path, monkeypatch, capsys):
    from bgdsl.runner import executors

    monkeypatch.setattr(executors, "DASK_CONNECT_TIMEOUT", "1s")  # the refusal, not the wait, is tested
    (tmp_path / "rc.bg").write_text(RC.read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "s.yaml").write_text("model: rc.bg\n", encoding="utf-8")
    unreachable = "tcp://127.0.0.1:9"  # the discard port: nothing listens
    codes = [main(["run", str(tmp_path / "rc.bg"), "--dask", unreachable, "-o", str(tmp_path / "out")]),
             main(["batch", str(tmp_path / "s.yaml"), "--dask", unreachable])]
    assert codes == [EXIT_USAGE, EXIT_USAGE]
    assert capsys.readouterr().err.count("cannot reach the dask scheduler") == 2


def test_the_shipped_models_check_with_confined_reads():
    """Confinement refuses only what leaves the tree: the loom (libraries in lib/, tables in data/
    reached as lib/../data/…) and every example pass."""
    models = [REPO / "models" / "loom.bg", *sorted((REPO / "models" / "examples").glob("*.bg"))]
    r = run("check", "--confine", *models, timeout=300)
    assert r.returncode == EXIT_OK, r.stderr


def test_a_study_string_cannot_send_escape_sequences_to_the_terminal(tmp_path):
    (tmp_path / "rc.bg").write_text(RC.read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "s.yaml").write_text('model: rc.bg\nvariants: ["\\e[2Jgone"]\n', encoding="utf-8")
    r = run("batch", tmp_path / "s.yaml")
    assert r.returncode == EXIT_MODEL and "\x1b" not in r.stderr and "\\x1b[2Jgone" in r.stderr, r.stderr


@pytest.mark.parametrize("where", ["fifo", "directory", "proc"])
def test_draw_never_replaces_a_device_or_writes_where_it_cannot(tmp_path, where):
    """`draw -o` writes through a rename: onto a device node (as root) it would replace the device.
    A FIFO stands for the device here, so that a regression cannot damage the machine."""
    target = {"fifo": tmp_path / "g.svg", "directory": tmp_path, "proc": Path("/proc/bgdsl-graph.svg")}[where]
    if where == "fifo":
        os.mkfifo(target)
    r = run("draw", RC, "-o", target, timeout=30)
    assert r.returncode == EXIT_USAGE and "error[EX030]" in r.stderr, r.stderr
    if where == "fifo":
        assert stat.S_ISFIFO(os.lstat(target).st_mode)
