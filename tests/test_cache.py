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
