"""The kernel cache: a folder per package source, the stale ones pruned, the first
compile announced."""

from __future__ import annotations

import io
import os
import sys

import numba
import pytest

from evade import _jit
from evade.cli import common

NOW = 1_000_000_000.0
DAY = 86400.0


def _cache(root, name, age_days=None, files=("m.f-1.py311.nbi", "m.f-1.py311.0.nbc")):
    folder = root / name
    (folder / "sub").mkdir(parents=True)
    for file in files:
        (folder / "sub" / file).write_bytes(b"x")
    if age_days is not None:
        marker = folder / _jit.LAST_USED
        marker.touch()
        os.utime(marker, (NOW - age_days * DAY, NOW - age_days * DAY))
    return folder


def test_stale_caches_beyond_the_most_recent_are_removed(tmp_path):
    current = _cache(tmp_path, "0" * 16, age_days=400)  # in use, however old its marker
    recent = [_cache(tmp_path, f"{i:016x}", age_days=2 + i) for i in range(1, 4)]
    stale = [_cache(tmp_path, f"{i:016x}", age_days=10 + i) for i in range(4, 7)]
    removed = _jit.prune_stale_caches(tmp_path, current.name, keep=3, now=NOW)
    # the current one and the two most recently used others are kept (3 in all)
    assert sorted(removed) == sorted([recent[2], *stale])
    assert current.is_dir() and recent[0].is_dir() and recent[1].is_dir()
    assert not any(folder.exists() for folder in removed)


def test_what_is_not_a_stale_kernel_cache_is_never_removed(tmp_path):
    current = _cache(tmp_path, "0" * 16, age_days=0)
    busy = _cache(tmp_path, "f" * 16, age_days=0.5)  # used within the day
    foreign = _cache(tmp_path, "e" * 16, age_days=50, files=("notes.txt",))
    other = _cache(tmp_path, "not-a-hash", age_days=90)
    stale = _cache(tmp_path, "d" * 16, age_days=90)
    (tmp_path / ("c" * 16)).write_bytes(b"a file, not a folder")
    assert _jit.prune_stale_caches(tmp_path, current.name, keep=1, now=NOW) == [stale]
    for folder in (current, busy, foreign, other):
        assert folder.is_dir(), folder.name
    assert (tmp_path / ("c" * 16)).is_file()


def test_a_cache_without_marker_is_aged_by_its_folder(tmp_path):
    current = _cache(tmp_path, "0" * 16, age_days=0)
    old = _cache(tmp_path, "1" * 16)
    os.utime(old, (NOW - 30 * DAY, NOW - 30 * DAY))
    assert _jit.prune_stale_caches(tmp_path, current.name, keep=1, now=NOW) == [old]
    assert _jit.prune_stale_caches(tmp_path / "missing", "0" * 16, now=NOW) == []


def test_kernels_cached_looks_for_this_interpreters_index(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    assert not _jit.kernels_cached()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "m.f-1.py27.nbi").write_bytes(b"x")  # another interpreter's
    assert not _jit.kernels_cached()
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    (tmp_path / "sub" / f"m.f-1.{tag}.nbi").write_bytes(b"x")
    assert _jit.kernels_cached()


@pytest.mark.skipif(bool(os.environ.get("NUMBA_CACHE_DIR")), reason="the user's own cache")
def test_the_cache_in_use_is_marked_as_used():
    assert os.path.basename(numba.config.CACHE_DIR) == _jit._source_hash()
    assert os.path.exists(os.path.join(numba.config.CACHE_DIR, _jit.LAST_USED))


class _Terminal(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


@pytest.mark.parametrize("cached", [False, True])
@pytest.mark.parametrize("tty", [False, True])
def test_the_first_compile_is_announced_on_a_terminal_only(cached, tty, monkeypatch):
    monkeypatch.setattr(_jit, "kernels_cached", lambda: cached)
    stream = _Terminal(tty)
    common.note_first_compile(stream)
    assert ("compiling the numba kernels" in stream.getvalue()) is (tty and not cached)
