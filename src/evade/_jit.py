"""Compilation settings for every numba kernel in the package, set in one place.

Kernels are compiled on first use and cached on disk, so later processes start
in about a second. numba keys a cached kernel by its own source file only, so a
change to a kernel it calls in another file would go unnoticed; the cache
folder is therefore named after a hash of the package's source
(``~/.cache/evade/numba/<hash>``, or ``$EVADE_CACHE_DIR/<hash>``). A user's
``NUMBA_CACHE_DIR`` takes precedence.

The hash leaves out the layer on top (:data:`TOP_LAYER`: the command line, the figures,
the paper reproduction and the entry point). No kernel is in it, and nothing below
imports it (``tests/test_architecture.py``), so no compiled kernel can depend on it;
editing a command or a figure then keeps the compiled kernels instead of compiling them
all again (several minutes).
"""

from __future__ import annotations

import functools
import hashlib
import os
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


def _configure_cache() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = os.environ.get("EVADE_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "evade", "numba")
    numba.config.CACHE_DIR = os.path.join(root, _source_hash())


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
