"""A sample's extra views of each camera: exact equirect panoramas (``equirect``) and depth
stated both ways (``depth_z``, ``depth_mm``), from the one camera model
(:mod:`scenes.panorama`, :mod:`scenes.depth`).

=============================== =============================================================
``<cam>_equirect.png``          the 8-bit image resampled (bilinear) onto a world-up equirect
                                panorama (zenith world +Z, forward world +X; the grid of
                                :mod:`scenes.panorama`), ``[dataset] equirect_width`` wide
``<cam>_equirect_valid.png``    255 where the camera sees (its valid mask, nearest)
``<cam>_equirect_depth.exr``    with ``depth``: ray distance, nearest (0: nothing)
``<cam>_equirect_instance.png`` with ``instance``: ids, nearest
``<cam>_depth_z.exr``           z-depth (along the optical axis; negative beyond 90 degrees)
``<cam>_depth_mm.png``          ray distance as uint16 millimetres (0: none, 65535: >= 65.535 m)
=============================== =============================================================

A misassembled camera is not central: its panorama takes each direction's point at 10 m
(:func:`scenes.panorama.lookup`), and the label records ``central: false`` with the rays'
spread (:func:`scenes.panorama.non_centrality`). The z-depth of such a camera uses the nominal
camera's pixel rays (an approximation the label states).
"""

from __future__ import annotations

import numpy as np

from scenes import depth as dp
from scenes import panorama as pano
from scenes.outputs import encode_png, exr_bytes

OUTPUTS = ("equirect", "depth_z", "depth_mm")


def files_of(name: str) -> dict[str, str]:
    return {
        "equirect": f"{name}_equirect.png",
        "equirect_valid": f"{name}_equirect_valid.png",
        "equirect_depth": f"{name}_equirect_depth.exr",
        "equirect_instance": f"{name}_equirect_instance.png",
        "depth_z": f"{name}_depth_z.exr",
        "depth_mm": f"{name}_depth_mm.png",
    }


def extra_views(entry, image8, depth, instance, valid, outs, width: int) -> tuple[dict, dict]:
    """``({file: bytes}, label)`` of one camera's extra views (module docstring).

    image8 : (H, W[, 3]) uint8, the written image; depth : (H, W) metres or None;
    instance : (H, W) uint16 or None; valid : (H, W) bool or None (every pixel inside the
    camera's own view)."""
    fn = files_of(entry.name)
    out: dict[str, bytes] = {}
    label: dict = {}
    if depth is not None and "depth_z" in outs:
        rays, _ = dp.pixel_rays(entry.camera())
        out[fn["depth_z"]] = exr_bytes(dp.z_from_ray_distance(depth, rays).astype(np.float32))
    if depth is not None and "depth_mm" in outs:
        out[fn["depth_mm"]] = encode_png(dp.to_png16_mm(np.maximum(depth, 0.0)), rgb=False)
    if "equirect" in outs:
        cam = entry.built_camera()
        R = pano.world_up(entry.cam2world())
        W, H = int(width), int(width) // 2
        uv, ok = pano.equirect_map(cam, W, H, R)
        if valid is not None:  # the sample's own mask (camera body, soft rim, frame)
            q = np.rint(np.nan_to_num(uv, nan=-1.0)).astype(int)
            inside = ok & (q[..., 0] >= 0) & (q[..., 1] >= 0)
            inside &= (q[..., 0] < valid.shape[1]) & (q[..., 1] < valid.shape[0])
            ok = inside & valid[np.clip(q[..., 1], 0, None), np.clip(q[..., 0], 0, None)]
        out[fn["equirect"]] = encode_png(pano.remap(image8, uv, ok))
        out[fn["equirect_valid"]] = encode_png(np.where(ok, 255, 0).astype(np.uint8), rgb=False)
        if depth is not None and "depth" in outs:
            d = pano.remap(depth.astype(np.float32), uv, ok, nearest=True)
            out[fn["equirect_depth"]] = exr_bytes(d)
        if instance is not None:
            out[fn["equirect_instance"]] = encode_png(
                pano.remap(instance, uv, ok, nearest=True), rgb=False
            )
        nc = pano.non_centrality(cam)
        label = {
            "width": W,
            "height": H,
            "pano2cam": R.tolist(),
            "frame": "world up (zenith +Z, forward +X)",
            "central": nc["max_mm"] == 0.0,
            **({} if nc["max_mm"] == 0.0 else {"ray_spread_mm": nc["max_mm"]}),
        }
    return out, label
