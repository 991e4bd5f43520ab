"""Compiled kernels of the error model's hot paths, loaded on first use, numpy otherwise.

The numpy code in :mod:`optimize.error_model` and :mod:`optimize.general` is the reference;
the kernels (:mod:`optimize._jit`, numba) evaluate the same expressions in the same order,
one point at a time in registers instead of ~100 full-array passes, and the tests hold them
to it (1e-12 relative for E; identical search answers).

numba is imported on first use, not at import time (every CLI command imports
:mod:`optimize`). Compiled code is cached on disk (``cache=True``: ``__pycache__`` beside
the module, or numba's per-user cache directory where that is not writable), so only the
first run on a machine compiles. ``OMNISTEREO_NO_JIT=1`` forces the numpy paths; when numba
is missing or fails, :func:`get` returns ``None`` and callers use numpy.

Loading is not free: importing numba and readying its LLVM for the first cached kernel
costs ~0.5-1 s per process (measured: ``benchmarks/bench_error_model.py``). A caller that
knows roughly what the numpy path would cost passes ``numpy_seconds``; below
:data:`LOAD_SECONDS` it gets ``None`` (numpy is quicker than loading) unless the kernels are
loaded already. ``OMNISTEREO_JIT=1`` loads them regardless.

numba rather than Dr.Jit's LLVM backend: chosen by measurement, both are timed by
``benchmarks/bench_error_model.py``.
"""

from __future__ import annotations

import os
import warnings

_MODULE = None
_FAILED = False
#: what loading the kernels costs a fresh process (numba import + LLVM start), seconds
LOAD_SECONDS = 0.6
#: numpy's cost per (camera pair, point) of E, seconds (8-10 ms per 100k points)
NUMPY_E_SECONDS = 1e-7


def enabled() -> bool:
    """Whether compiled kernels may be used (numba importable, not disabled)."""
    return os.environ.get("OMNISTEREO_NO_JIT", "") in ("", "0") and not _FAILED


def get(name: str, numpy_seconds: float | None = None):
    """The compiled kernel ``name`` of :mod:`optimize._jit`, or ``None`` (use numpy).

    ``numpy_seconds``: the caller's estimate of the numpy path's time; when it is below
    :data:`LOAD_SECONDS` and the kernels are not loaded yet, numpy it is.
    """
    global _MODULE, _FAILED
    if not enabled():
        return None
    if _MODULE is None and numpy_seconds is not None and numpy_seconds < LOAD_SECONDS:
        if os.environ.get("OMNISTEREO_JIT", "") in ("", "0"):
            return None
    if _MODULE is None:
        try:
            from optimize import _jit
        except Exception as exc:  # numba missing or refusing this platform
            _FAILED = True
            warnings.warn(f"compiled kernels unavailable, using numpy: {exc}", stacklevel=2)
            return None
        _MODULE = _jit
    return getattr(_MODULE, name)


def failed(exc: Exception) -> None:
    """Record a kernel that failed to compile or run: numpy from now on."""
    global _FAILED
    _FAILED = True
    warnings.warn(f"compiled kernel failed, using numpy: {exc}", stacklevel=3)
