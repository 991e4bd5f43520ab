"""Rendering a rig's omni-images with Mitsuba 3 and writing the render output directory.

Output directory: ``<camera>.png`` (8-bit, linear radiance, model orientation),
optional ``<camera>.exr`` (float RGB), optional ``<camera>_depth.exr`` and
``<camera>_position.exr`` (analytic mode: distance from the effective viewpoint, metres, and
world position of the first hit), and ``labels.json`` (see the README).
Same seed, same bytes: the sampler is seeded and the box filter keeps each sample in its pixel.
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from render.labels import observations, observations_single
from render.variants import choose_variant
from scenes import mitsuba as scn
from scenes.errors import InputError
from scenes.rig import CameraEntry, Rig
from scenes.targets import Checkerboard

log = logging.getLogger("omnistereo.render")

MODES = ("analytic", "mesh")


@dataclass
class CameraRender:
    image: np.ndarray  # (W, W, 3) float32 radiance, model orientation
    depth: np.ndarray | None  # (W, W) float32 metres, NaN where nothing was hit
    position: np.ndarray | None  # (W, W, 3) float32 metres (world)
    seconds: float


def rim_mask(size: int) -> np.ndarray:
    """(W, W) bool: pixel centres inside the rim circle (the only pixels the model defines)."""
    c = (size - 1) / 2.0
    y, x = np.mgrid[0:size, 0:size]
    return (x - c) ** 2 + (y - c) ** 2 <= (size / 2.0) ** 2


def _split_channels(bitmap) -> dict:
    out = {}
    for name, layer in bitmap.split():
        out[name] = np.array(layer, dtype=np.float32)
    return out


def render_camera(
    entry: CameraEntry,
    boards: list[Checkerboard],
    *,
    mode: str = "analytic",
    spp: int = 16,
    seed: int = 0,
    aov: bool = False,
    walls: tuple | None = None,
    ring_px: float = 1.0,
) -> CameraRender:
    """Render one camera of a rig (the Mitsuba variant must be set already)."""
    import mitsuba as mi

    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r} (analytic or mesh)")
    if aov and mode != "analytic":
        raise InputError("AOVs need --mode analytic (through a mirror mesh they report the mirror)")
    cam = entry.camera()
    T = entry.cam2world()
    # mesh mode: camera-centred frame scaled to the mirror (see scenes.mitsuba, render frame);
    # analytic mode: world frame, so AOV positions are world positions
    frame = scn.render_frame(T[:3, 3], 1.0 / cam.rim_radius) if mode == "mesh" else None
    shapes = {}
    for b in boards:
        shapes.update(scn.board_shapes(b, frame=frame))
    if walls is not None:
        shapes.update(scn.room_shapes(*walls, frame=frame))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="omnistereo-") as tmp:
        if mode == "mesh":
            ply = scn.write_mirror_ply(cam, Path(tmp) / "mirror.ply", ring_px)
            shapes["mirror"] = scn.mirror_shape(T, ply, frame)
            sensor = scn.pinhole_sensor(cam, T, spp, seed, frame)
            depth = 2  # pinhole -> mirror -> board (emitter)
        else:
            from render.omni_sensor import register

            register()
            sensor = scn.analytic_sensor(cam, T, spp, seed)
            depth = 1  # viewpoint -> board (emitter)
        scene = mi.load_dict(scn.scene_dict(sensor, shapes, depth, aov))
        mi.render(scene, spp=spp, seed=seed)
        layers = _split_channels(scene.sensors()[0].film().bitmap(raw=False))
    seconds = time.perf_counter() - t0
    rgb = layers.get("<root>", layers.get("root"))
    if rgb is None:  # named by the aov integrator
        rgb = next(v for k, v in layers.items() if v.ndim == 3 and v.shape[2] == 3 and k != "pp")
    img = np.ascontiguousarray(rgb[..., :3], dtype=np.float32)
    dep = pos = None
    if aov:
        dep = layers["dd"][..., 0] if layers["dd"].ndim == 3 else layers["dd"]
        pos = layers["pp"]
        hit = dep > 0
        dep = np.where(hit, dep, np.nan).astype(np.float32)
        pos = np.where(hit[..., None], pos, np.nan).astype(np.float32)
    if mode == "mesh":
        img = np.ascontiguousarray(img[:, ::-1])  # pinhole image -> model orientation
    inside = rim_mask(cam.image_size)
    img[~inside] = 0.0
    if dep is not None:
        dep[~inside] = np.nan
        pos[~inside] = np.nan
    return CameraRender(img, dep, pos, seconds)


def to_png8(img: np.ndarray) -> np.ndarray:
    """Linear radiance in [0, 1] -> 8-bit (no gamma: edges stay where the radiance puts them)."""
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def _write_exr(path: Path, arr: np.ndarray) -> None:
    import mitsuba as mi

    a = np.nan_to_num(np.asarray(arr, dtype=np.float32), nan=0.0)  # no NaN reaches a file
    mi.Bitmap(a).write(str(path))


def render_rig(
    rig: Rig,
    boards: list[Checkerboard],
    out_dir,
    *,
    mode: str = "analytic",
    spp: int = 16,
    seed: int = 0,
    variant: str | None = None,
    exr: bool = False,
    aov: bool = False,
    walls: tuple | None = None,
    progress: bool = True,
    per_board: bool = False,
) -> dict:
    """Render every camera of ``rig`` and write the render output directory; return the labels.

    ``per_board``: also render each board alone (``<camera>__<board>.png``), so that boards
    that hide each other in the joint scene can each be measured; their labels are in
    ``observations_alone`` (visibility without the other boards) and ``per_board``.
    """
    import cv2

    if spp < 1:
        raise InputError("--spp must be >= 1")
    chosen = choose_variant(variant, mode)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    labels = {
        "cameras": {},
        "targets": [],
        "observations": observations(rig, boards),
        "render": {"variant": chosen, "spp": int(spp), "seed": int(seed), "mode": mode},
    }
    for b in boards:
        d = b.to_dict()
        d["corners_world"] = b.corners_world().tolist()
        labels["targets"].append(d)
    timings = {}
    entries = list(rig.cameras)
    iterator = entries
    prog = None
    if progress and len(entries) > 1:
        from rich.progress import Progress

        prog = Progress(transient=True)
        prog.start()
        task = prog.add_task("rendering", total=len(entries))
    try:
        for entry in iterator:
            r = render_camera(entry, boards, mode=mode, spp=spp, seed=seed, aov=aov, walls=walls)
            name = entry.name
            png = out / f"{name}.png"
            cv2.imwrite(str(png), cv2.cvtColor(to_png8(r.image), cv2.COLOR_RGB2BGR))
            if exr:
                _write_exr(out / f"{name}.exr", r.image)
            if aov:
                _write_exr(out / f"{name}_depth.exr", r.depth)
                _write_exr(out / f"{name}_position.exr", r.position)
            cam = entry.camera()
            labels["cameras"][name] = {
                "image": png.name,
                "width": cam.image_size,
                "height": cam.image_size,
                "opencv_omnidir": cam.opencv_omnidir(entry.cam2world()),
                "rig": entry.model_dump(mode="json"),
            }
            timings[name] = r.seconds
            if per_board:
                labels.setdefault("per_board", {})[name] = {}
                for b in boards:
                    rb = render_camera(entry, [b], mode=mode, spp=spp, seed=seed, walls=walls)
                    fn = f"{name}__{b.name}.png"
                    cv2.imwrite(str(out / fn), cv2.cvtColor(to_png8(rb.image), cv2.COLOR_RGB2BGR))
                    labels["per_board"][name][b.name] = fn
            if prog is not None:
                prog.advance(task)
    finally:
        if prog is not None:
            prog.stop()
    if per_board:
        labels["observations_alone"] = {
            e.name: {b.name: observations_single(e, b) for b in boards} for e in rig.cameras
        }
    (out / "labels.json").write_text(json.dumps(labels, indent=1, allow_nan=False) + "\n")
    log.info(
        "rendered %d cameras (%s, %s) in %.2f s", len(entries), chosen, mode, sum(timings.values())
    )
    labels["_timings"] = timings
    return labels
