"""The optional CPU denoiser of path-traced samples (``[dataset] denoise = true``): Intel Open
Image Denoise (OIDN, the ``RT`` filter, through the ``pyoidn`` binding) on the linear HDR
radiance of the render, guided by the first hit's albedo and shading normal (the ``albedo``
and ``normal`` AOVs, rendered with the image), before the sensor model adds the camera's own
noise. The guides come from every sample of the pixel (anti-aliased, noise-free in analytic
mode), so they are passed as clean (``cleanAux``). See docs/datasets-optics.md for what it does
to corner accuracy and what it costs."""

from __future__ import annotations

import numpy as np


def denoise_radiance(
    image: np.ndarray,
    albedo: np.ndarray | None = None,
    normal: np.ndarray | None = None,
    inside: np.ndarray | None = None,
    quality: str = "high",
) -> np.ndarray:
    """(H, W, 3) linear radiance -> the same, denoised by OIDN's ``RT`` filter (HDR, high
    quality); ``albedo`` (H, W, 3) in [0, 1] and ``normal`` (H, W, 3) in [-1, 1] guide it
    (NaN read as 0; a normal needs the albedo, as OIDN asks). Outside ``inside`` (the
    camera's valid pixels: what the render fills) the result is 0. ``quality``: OIDN's
    ``high``, ``balanced`` or ``fast``."""
    try:
        import pyoidn
    except ImportError as err:  # a dependency of the package: said plainly if missing
        raise RuntimeError("dataset.denoise needs the pyoidn package (pip install pyoidn)") from err
    color = np.ascontiguousarray(np.nan_to_num(np.maximum(image, 0.0)), dtype=np.float32)
    al = nn = None
    if albedo is not None:
        al = np.ascontiguousarray(np.clip(np.nan_to_num(albedo), 0.0, 1.0), dtype=np.float32)
        if normal is not None:
            nn = np.ascontiguousarray(np.clip(np.nan_to_num(normal), -1.0, 1.0), dtype=np.float32)
    out = pyoidn.denoise(color, al, nn, hdr=True, clean_aux=al is not None, quality=quality)
    out = np.maximum(np.asarray(out, dtype=np.float32), 0.0)
    if inside is not None:
        out[~inside] = 0.0
    return out


def denoise_label(quality: str) -> dict:
    """What the labels record of the denoiser: the library, its version, the quality."""
    from importlib import metadata

    try:
        version = metadata.version("pyoidn")
    except metadata.PackageNotFoundError:
        version = None
    return {"library": "Intel Open Image Denoise (pyoidn)", "pyoidn": version, "quality": quality}
