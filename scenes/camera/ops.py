"""The array operations the closed forms are written against (numpy here, Dr.Jit in the
renderer's sensors), so that one formula serves both.

Convention
----------
Every operation takes and returns arrays of the same shape; ``select(cond, a, b)`` is
``numpy.where``.
"""

from __future__ import annotations

import numpy as np


class NumpyOps:
    """Array operations the closed forms need; :mod:`render` passes a Dr.Jit equivalent so that
    the renderer's sensor runs these very formulas on the JIT."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    atan = staticmethod(np.arctan)
    atan2 = staticmethod(np.arctan2)
    sqrt = staticmethod(np.sqrt)
    select = staticmethod(np.where)
