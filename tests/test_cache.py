"""bgdsl.cache: the on-disk caches stay bounded, least recently used out first."""

from __future__ import annotations

import os
import time

from bgdsl.cache import prune, touch


def test_prune_keeps_the_most_recently_used(tmp_path):
    now = time.time()
    for i in range(6):
        p = tmp_path / f"bg_{i}.so"
        p.write_text("x")
        os.utime(p, (now - 100 + i, now - 100 + i))  # bg_5 the newest
    (tmp_path / "other.txt").write_text("not matched")
    touch(tmp_path / "bg_0.so")  # used just now: now the newest
    assert prune(tmp_path, "bg_*.so", keep=3) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bg_0.so", "bg_4.so", "bg_5.so", "other.txt"]
    assert prune(tmp_path, "bg_*.so", keep=3) == 0


# ---------------------------------------------------------------- a private cache

import pickle  # noqa: E402
import stat  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from bgdsl import cache  # noqa: E402
from bgdsl.native import build  # noqa: E402

OTHER_UID = 54321  # a uid that is not ours (the tests that need it run as root)
needs_root = pytest.mark.skipif(os.getuid() != 0, reason="planting a file of another uid needs root")
needs_cc = pytest.mark.skipif(build.compiler() is None, reason="no C compiler")
C_SOURCE = "double twice(double x) { return 2.0 * x; }\n"


@pytest.fixture
def cache_root(tmp_path, monkeypatch):
    root = tmp_path / "given"
    monkeypatch.setenv("BGDSL_CACHE", str(root))
    build._LOADED.clear()
    return root


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def _so_path(root: Path, source: str = C_SOURCE) -> Path:
    key = build._key(build.compiler(), build.MODEL_FLAGS, source + "\0")
    return root / "native" / f"bg_{key}.so"


def _evil_library(tmp_path: Path, marker: Path) -> bytes:
    """A shared library whose constructor creates `marker` when it is loaded."""
    src = tmp_path / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void run(void) '
                   f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n'
                   "double twice(double x) { return -1.0; }\n")
    out = tmp_path / "evil.so"
    build._run([build.compiler(), "-shared", "-fPIC", "-o", str(out), str(src)], "evil")
    return out.read_bytes()


def _plant(path: Path, data: bytes, uid: int | None = None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    record = path.with_name(path.name + ".sha256")
    record.write_text(cache.digest(data) + "\n")
    if uid is not None:
        os.chown(path, uid, uid)
        os.chown(record, uid, uid)


def test_bgdsl_cache_is_used_exactly_and_created_private(cache_root):
    module, path = cache.load_module("VALUE = 42\n")
    assert module.VALUE == 42
    assert path.parent == cache_root / "codegen"
    for d in (cache_root, cache_root / "codegen"):
        assert _mode(d) == 0o700
    assert not (cache_root.parent / "native").exists()  # nothing one level above the given directory


@needs_cc
def test_native_libraries_go_inside_bgdsl_cache(cache_root):
    lib = build.load_library(C_SOURCE)
    assert _so_path(cache_root).is_file() and _mode(cache_root / "native") == 0o700
    lib.twice.restype = __import__("ctypes").c_double
    lib.twice.argtypes = [__import__("ctypes").c_double]
    assert lib.twice(1.5) == 3.0
    assert not (cache_root.parent / "native").exists()


@needs_root
@needs_cc
def test_a_library_planted_by_another_user_is_never_loaded(cache_root, tmp_path, capsys):
    marker = tmp_path / "ran"
    target = _so_path(cache_root)
    (cache_root / "native").mkdir(parents=True, mode=0o700)
    _plant(target, _evil_library(tmp_path, marker), uid=OTHER_UID)  # right name, right hash, not ours
    lib = build.load_library(C_SOURCE)
    assert not marker.exists()
    assert "not a private file of yours" in capsys.readouterr().err
    assert target.stat().st_uid == os.getuid() and lib is not None


@needs_root
def test_a_parser_pickle_planted_by_another_user_is_never_unpickled(cache_root, tmp_path, monkeypatch):
    from bgdsl.syntax import parser

    class Evil:
        def __reduce__(self):
            return (open, (str(tmp_path / "ran"), "w"))

    grammar = parser._grammar_text()
    path = parser._cache_path(grammar)
    _plant(path, pickle.dumps(Evil()), uid=OTHER_UID)
    assert parser._load_cached(grammar) is None
    assert not (tmp_path / "ran").exists()


@needs_root
def test_a_cache_directory_of_another_user_is_refused(cache_root, capsys):
    cache_root.mkdir(mode=0o700)
    os.chown(cache_root, OTHER_UID, OTHER_UID)
    module, path = cache.load_module("VALUE = 7\n")
    assert module.VALUE == 7
    assert cache_root not in path.parents
    assert path.parent.parent == cache._process_dir()
    assert _mode(cache._process_dir()) == 0o700
    assert "belongs to uid 54321" in capsys.readouterr().err


def test_a_group_writable_cache_is_refused(cache_root, capsys):
    (cache_root / "codegen").mkdir(parents=True)
    os.chmod(cache_root, 0o770)
    _module, path = cache.load_module("VALUE = 8\n")
    assert cache_root not in path.parents
    assert "writable by others" in capsys.readouterr().err


def test_no_fallback_into_the_shared_temporary_directory(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("BGDSL_CACHE", str(blocker / "cache"))  # cannot be created
    _module, path = cache.load_module("VALUE = 9\n")
    shared = Path(__import__("tempfile").gettempdir()) / "bgdsl"
    assert shared not in path.parents
    assert path.parent.parent == cache._process_dir()
    assert "cannot create it" in capsys.readouterr().err


def test_a_truncated_module_copy_is_rewritten(cache_root, capsys):
    source = "VALUE = 10\nOTHER = 11\n"
    key = cache.digest(source.encode())[:24]
    path = cache_root / "codegen" / f"bg_{key}.py"
    (cache_root / "codegen").mkdir(parents=True, mode=0o700)
    os.chmod(cache_root, 0o700)
    path.write_text("VALUE = 1")  # truncated
    module, got = cache.load_module(source)
    assert (module.VALUE, module.OTHER) == (10, 11) and got == path
    assert path.read_text() == source
    assert "differs from the generated code" in capsys.readouterr().err
    sys.modules.pop(module.__name__)


@needs_cc
def test_an_empty_library_is_rebuilt_not_dropped_to_python(cache_root, capsys):
    build.load_library(C_SOURCE)
    target = _so_path(cache_root)
    target.unlink()  # not truncated in place: this process has the library mapped
    target.write_bytes(b"")  # a crash or a full disk left an empty file
    build._LOADED.clear()
    lib = build.load_library(C_SOURCE)
    assert target.stat().st_size > 0 and lib is not None
    assert "does not match its recorded hash" in capsys.readouterr().err


@needs_cc
def test_a_read_only_cache_builds_in_a_private_directory(cache_root, monkeypatch, capsys):
    cache.load_module("VALUE = 12\n")  # the directories exist
    real_write = cache._write

    def read_only(path, data):
        if cache_root in Path(path).parents:
            raise OSError(30, "Read-only file system")
        real_write(path, data)

    monkeypatch.setattr(cache, "_write", read_only)
    lib = build.load_library(C_SOURCE)  # no exception: built in the private directory
    assert lib is not None and not _so_path(cache_root).exists()
    _module, path = cache.load_module("VALUE = 13\n")
    assert path.parent.parent == cache._process_dir()
    assert "cannot write into the cache" in capsys.readouterr().err
    build._LOADED.clear()
    monkeypatch.setattr(cache, "_write", real_write)
    assert build.load_library(C_SOURCE) is not None  # a later, writable run builds into the cache
    assert _so_path(cache_root).is_file()


@needs_root
def test_a_module_planted_by_another_user_is_never_imported(cache_root, tmp_path, capsys):
    source = "VALUE = 14\n"
    key = cache.digest(source.encode())[:24]
    planted = cache_root / "codegen" / f"bg_{key}.py"
    (cache_root / "codegen").mkdir(parents=True, mode=0o700)
    os.chmod(cache_root, 0o700)
    planted.write_text(f"open({str(tmp_path / 'ran')!r}, 'w').close()\nVALUE = -1\n")
    os.chown(planted, OTHER_UID, OTHER_UID)
    module, path = cache.load_module(source)
    assert module.VALUE == 14 and not (tmp_path / "ran").exists()
    assert path.read_text() == source and path.stat().st_uid == os.getuid()
    assert "not a private file of yours" in capsys.readouterr().err
    sys.modules.pop(module.__name__)


def test_a_cache_below_a_directory_others_can_rename_in_is_refused(tmp_path, monkeypatch, capsys):
    shared = tmp_path / "open"
    shared.mkdir()
    os.chmod(shared, 0o777)  # world-writable without the sticky bit: anyone can swap our directory
    monkeypatch.setenv("BGDSL_CACHE", str(shared / "cache"))
    _module, path = cache.load_module("VALUE = 15\n")
    assert shared not in path.parents
    assert "without the sticky bit" in capsys.readouterr().err


def test_mechanism_tables_are_cached_by_content_and_verified(cache_root, capsys):
    """The kinematic mechanism's θ-tables come back from the disk cache bit for bit; an altered
    entry is refused (its hash record no longer matches) and computed again."""
    import numpy as np

    from bgdsl.library import mechanism

    key = tuple(sorted({"crank_radius": 0.04, "coupler_length": 0.2}.items()))
    mechanism._tables.cache_clear()
    first = mechanism._tables(key)
    (entry,) = (cache_root / "mechanism").glob("tables_*.npz")
    mechanism._tables.cache_clear()
    again = mechanism._tables(key)
    assert first.keys() == again.keys()
    for name in first:
        np.testing.assert_array_equal(again[name], first[name])
    data = bytearray(entry.read_bytes())
    data[-10] ^= 0xFF
    entry.write_bytes(bytes(data))
    mechanism._tables.cache_clear()
    third = mechanism._tables(key)
    assert "does not match its recorded hash" in capsys.readouterr().err
    np.testing.assert_array_equal(third["J"], first["J"])
