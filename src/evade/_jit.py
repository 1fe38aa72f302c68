"""Compilation settings for every numba kernel in the package, set in one place.

Kernels are compiled on first use and cached on disk (``__pycache__`` beside the
source, or ``NUMBA_CACHE_DIR``), so later processes start in well under a second.
"""

from __future__ import annotations

from numba import njit

JIT_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": False}


def kernel(function):
    """Compile ``function`` as a cached, nopython numba kernel."""
    return njit(**JIT_OPTIONS)(function)


def inline_kernel(function):
    """Compile a small kernel that callers inline at the numba IR level."""
    return njit(inline="always", **JIT_OPTIONS)(function)
