"""Compilation settings for every numba kernel in the package, set in one place.

Kernels are compiled on first use and cached on disk, so later processes start
in about a second. numba keys a cached kernel by its own source file only, so a
change to a kernel it calls in another file would go unnoticed; the cache
folder is therefore named after a hash of the package's source
(``~/.cache/evade/numba/<hash>``, or ``$EVADE_CACHE_DIR/<hash>``). A user's
``NUMBA_CACHE_DIR`` takes precedence. Every edit or upgrade compiles into a new folder,
so the root keeps only the :data:`KEEP_CACHES` most recently used ones
(:func:`prune_stale_caches`; never one used in the last day, never a user's
``NUMBA_CACHE_DIR``).

The hash leaves out the layer on top (:data:`TOP_LAYER`: the command line, the figures,
the paper reproduction and the entry point). No kernel is in it, and nothing below
imports it (``tests/test_architecture.py``), so no compiled kernel can depend on it;
editing a command or a figure then keeps the compiled kernels instead of compiling them
all again (several minutes).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import re
import shutil
import sys
import time
from pathlib import Path

import numba
from numba import njit
from numba.core import types as numba_types

# package folders and modules above every kernel (paths relative to the package)
TOP_LAYER = ("cli", "plots", "reproduce.py", "__main__.py")


def source_hash(package: Path) -> str:
    """Hash [16 hex digits] of the ``.py`` files under ``package`` that kernels can
    depend on: every one but those of :data:`TOP_LAYER`."""
    digest = hashlib.sha1()
    for path in sorted(package.rglob("*.py")):
        relative = path.relative_to(package)
        if relative.parts[0] in TOP_LAYER:
            continue
        digest.update(relative.as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@functools.cache
def _source_hash() -> str:
    """:func:`source_hash` of this package (read once per process: the gain cache asks
    for it on every new trim)."""
    return source_hash(Path(__file__).resolve().parent)


KEEP_CACHES = 4
"""How many kernel caches (one per package source hash, 30-240 MB each) the cache root
keeps: the one in use and the most recently used others. Each edit of the package, and
each upgrade, compiles into a new one; without a bound they pile up."""

LAST_USED = ".last-used"
"""Marker file whose modification time is when a process last used that cache."""

_HASH_NAME = re.compile(r"[0-9a-f]{16}")


def prune_stale_caches(root: Path, current: str, keep: int = KEEP_CACHES,
                       spare_s: float = 86400.0, now: float | None = None) -> list[Path]:
    """Remove the kernel caches under ``root`` beyond the ``keep`` most recently used.

    Only folders named like a source hash (16 hex digits) are candidates, never the
    ``current`` one, and never one used within ``spare_s`` seconds of ``now`` (another
    process, another checkout, may be using it). "Used" is the modification time of its
    :data:`LAST_USED` marker, or of the folder where it has none. Failures are ignored:
    the cache is an optimisation. Returns the folders removed.
    """
    now = time.time() if now is None else now
    try:
        folders = [f for f in root.iterdir()
                   if f.is_dir() and not f.is_symlink() and _HASH_NAME.fullmatch(f.name)]
    except OSError:
        return []

    def last_used(folder: Path) -> float:
        for path in (folder / LAST_USED, folder):
            with contextlib.suppress(OSError):
                return path.stat().st_mtime
        return now

    others = sorted((f for f in folders if f.name != current), key=last_used, reverse=True)
    removed = []
    for folder in others[max(keep - 1, 0):]:
        if now - last_used(folder) < spare_s or not _holds_only_kernels(folder):
            continue
        shutil.rmtree(folder, ignore_errors=True)
        removed.append(folder)
    return removed


def _holds_only_kernels(folder: Path) -> bool:
    """True when every file under ``folder`` is a numba cache file or the marker (a
    folder holding anything else is not ours to remove)."""
    try:
        return all(path.is_dir() or path.name == LAST_USED or path.suffix in (".nbi", ".nbc")
                   for path in folder.rglob("*"))
    except OSError:
        return False


def kernels_cached() -> bool:
    """True when this interpreter has compiled kernels cached for this package source
    (False: the first command compiles them, which takes minutes)."""
    tag = f".py{sys.version_info.major}{sys.version_info.minor}.nbi"
    folder = Path(numba.config.CACHE_DIR)
    try:
        return any(path.name.endswith(tag) for path in folder.rglob("*.nbi"))
    except OSError:
        return False


def _configure_cache() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return  # the user's own folder: never pruned
    root = Path(os.environ.get("EVADE_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "evade", "numba"))
    current = _source_hash()
    numba.config.CACHE_DIR = str(root / current)
    with contextlib.suppress(OSError):
        (root / current).mkdir(parents=True, exist_ok=True)
        (root / current / LAST_USED).touch()
        prune_stale_caches(root, current)


_configure_cache()


def _tolerate_foreign_index_entries() -> None:
    """Treat a cache index that names an unimportable model class as a cache miss.

    A solver kernel specialised for a user's model stores that model's
    parameter class in the kernel's cache index. numba 0.68 unpickles the whole
    index on every load and raises if another process cannot import that
    class (for example a model defined in a script or a test module). The
    entry is useless to that process anyway, so it recompiles instead.
    """
    import pickle

    from numba.core import caching

    original = caching.IndexDataCacheFile._load_index
    if getattr(original, "_evade_tolerant", False):
        return

    def load_index(self):
        try:
            return original(self)
        except (ImportError, AttributeError, pickle.UnpicklingError, EOFError):
            return {}

    load_index._evade_tolerant = True
    caching.IndexDataCacheFile._load_index = load_index


_tolerate_foreign_index_entries()

JIT_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": False}


def kernel(function):
    """Compile ``function`` as a cached, nopython numba kernel."""
    return njit(**JIT_OPTIONS)(function)


def inline_kernel(function):
    """Compile a small kernel that callers inline at the numba IR level."""
    return njit(inline="always", **JIT_OPTIONS)(function)


class RecordRefType(numba_types.StructRef):
    """Base of the numba types of records the kernels receive as one pointer (a StructRef
    with a NamedTuple's fields, typed as their values): numba passes a NamedTuple by
    value and counts a reference to every array in it on each call."""

    def preprocess_fields(self, fields):
        return tuple((name, numba_types.unliteral(typ)) for name, typ in fields)
