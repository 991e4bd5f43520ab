"""Datasets: seeded renders with exact labels, as one package in the command layer.

========================= ========================================================================
``spec``                  the TOML spec: validation, the fixed rig (``file =`` / ``room =``,
                          designed here), the hash, the wire form workers receive, file names
``scene``                 everything random about one sample but the render noise
``sensor``                the sensor model (noise, blur, vignetting, encoding, quantization)
``sample``                ``make_sample(spec, index) -> {file name: bytes}``, a pure function
``runner``                ``generate``: resumable, local process pool or Ray
``verify``                the folder layout and ``verify`` (everything a dataset claims)
``loader``                :class:`Dataset` and :class:`DatasetError` (numpy arrays, metadata)
========================= ========================================================================

The public imports: ``from omnistereo.dataset import Dataset, DatasetError, generate, verify``.
"""

from omnistereo.dataset.loader import Dataset, DatasetError, collate
from omnistereo.dataset.runner import WorkerFailed, generate
from omnistereo.dataset.verify import verify

__all__ = ["Dataset", "DatasetError", "WorkerFailed", "collate", "generate", "verify"]
