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

numba rather than Dr.Jit's LLVM backend: chosen by measurement, both are timed by
``benchmarks/bench_error_model.py``.
"""

from __future__ import annotations

import os
import warnings

_MODULE = None
_FAILED = False


def enabled() -> bool:
    """Whether compiled kernels may be used (numba importable, not disabled)."""
    return os.environ.get("OMNISTEREO_NO_JIT", "") in ("", "0") and not _FAILED


def get(name: str):
    """The compiled kernel ``name`` of :mod:`optimize._jit`, or ``None``."""
    global _MODULE, _FAILED
    if not enabled():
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
