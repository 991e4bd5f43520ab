"""What each camera sees: Mitsuba renders of the room through each camera and their
cylindrical panoramas."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from omnistereo.preview.analysis import Scene, region_bounds
from scenes.camera import world_to_camera_dirs
from scenes.outputs import write_png

#: the panorama: width in pixels over 360 deg, and the elevation range it covers
PANORAMA_WIDTH = 1440
PANORAMA_ELEVATION_DEG = 50.0
#: display gamma of the renders on the page (the renderer's PNGs are linear radiance)
DISPLAY_GAMMA = 1.0 / 2.2


# ------------------------------------------------------------------ what each camera sees
def corner_boards(scene: Scene, rows: int = 4, cols: int = 5, square_px: float = 12.0):
    """A board at each corner of the measurement region's bounds (pulled inside by its own
    size), facing the camera nearest to it, world-Z up, with corners ``square_px`` apart in
    that camera (:func:`render.labels.square_for`, the tighter direction), at most
    40 % of the region's smallest side wide: markers of the region, not walls."""
    from types import SimpleNamespace

    from render.labels import square_for
    from scenes.room import Box
    from scenes.targets import Checkerboard

    lo, hi = region_bounds(scene.room.measurement, scene.base_dir)
    cams = scene.rig.cameras
    centre = 0.5 * (lo + hi)
    ext = hi - lo
    # a board spans at most 40 % of the region's smallest side
    cap = 0.4 * float(np.min(ext[ext > 1e-9], initial=1.0)) / (cols + 3)
    boards, seen = [], set()
    for k, corner in enumerate(Box(min=tuple(lo), max=tuple(hi)).corners()):
        key = tuple(np.round(corner, 6))
        if key in seen:
            continue
        seen.add(key)
        # sized for and facing the camera nearest to it: a marker, not a calibration target,
        # so it does not wall off a camera it stands close to
        near = cams[int(np.argmin([np.linalg.norm(corner - np.asarray(e.position)) for e in cams]))]
        facing = np.asarray(near.position, dtype=float) - corner
        facing[2] = 0.0 if np.linalg.norm(facing[:2]) > 1e-9 else facing[2]
        sq = square_for(
            SimpleNamespace(cameras=[near]), corner, square_px, normal=facing, rows=rows, cols=cols
        )
        sq = max(min(sq, cap), 1e-3)
        half = 0.5 * (max(rows, cols) + 3) * sq
        inset = np.minimum(half, 0.5 * (hi - lo))
        c = corner + np.sign(centre - corner) * inset
        n = np.asarray(near.position, dtype=float) - c
        n[2] = 0.0 if np.linalg.norm(n[:2]) > 1e-9 else n[2]
        if np.linalg.norm(n) < 1e-9:
            continue
        boards.append(
            Checkerboard(
                f"corner{k}",
                rows,
                cols,
                sq,
                tuple(float(x) for x in c),
                tuple(float(x) for x in n / np.linalg.norm(n)),
                (0.0, 0.0, 1.0),
            )
        )
    return boards


def room_scene_shapes(scene: Scene, props) -> dict:
    """The room shell with a 1 m grid on every face (self-lit, faces of distinct brightness
    so the room's corners read) and the obstacles, as Mitsuba shapes in world metres."""
    from render.scene import WALL
    from render.world import FACES, grid, prop_shapes, room_shell

    tex = {}
    for name in FACES:
        g = 1.25 * WALL[name[-2], -1 if name[-1] == "-" else 1]
        tex[name] = grid(background=(g, g, g), line=(0.08, 0.08, 0.08))
    shapes = room_shell(scene.shell_lo, scene.shell_hi, tex, tile_m=1.0, lighting="emitter")
    shapes.update(prop_shapes(props, lighting="emitter"))
    return shapes


def display_8bit(img: np.ndarray) -> np.ndarray:
    """Linear radiance -> 8-bit for the eye (display gamma)."""
    return np.clip(np.rint(255.0 * np.clip(img, 0, 1) ** DISPLAY_GAMMA), 0, 255).astype(np.uint8)


def panorama_maps(entry, width: int = PANORAMA_WIDTH, el_max_deg: float = PANORAMA_ELEVATION_DEG):
    """Remap tables of a cylindrical panorama around world up, through the camera model.

    Column ``i`` is azimuth ``theta`` (about world Z, 0 along +Y, increasing toward +X),
    centred on the camera's axis; row ``j`` is height ``h = tan(elevation)`` on a unit
    cylinder, top row highest. Each pixel's ray is projected by the camera model
    (``camera.project``) into the omni-image.

    Returns
    -------
    map_u, map_v : (H, W) float32 pixel coordinates in the omni-image (-1 outside its view)
    theta_deg, el_deg : (W,), (H,) azimuth and elevation of columns and rows, degrees
    """
    cam = entry.camera()
    T = entry.cam2world()
    a = T[:3, 2]
    t0 = math.atan2(a[0], a[1])
    theta = t0 + np.linspace(-np.pi, np.pi, width, endpoint=False)
    hmax = math.tan(math.radians(el_max_deg))
    n_rows = max(2, round(width * 2 * hmax / (2 * np.pi)))
    h = np.linspace(hmax, -hmax, n_rows)
    TH, HH = np.meshgrid(theta, h)
    d = np.stack([np.sin(TH), np.cos(TH), HH], -1).reshape(-1, 3)
    uv, ok = cam.project(world_to_camera_dirs(T, d))
    uv = np.where(ok[:, None], uv, -1.0).astype(np.float32)
    shape = TH.shape
    return (
        uv[:, 0].reshape(shape),
        uv[:, 1].reshape(shape),
        np.degrees(theta),
        np.degrees(np.arctan(h)),
    )


def panorama(img: np.ndarray, entry, width: int = PANORAMA_WIDTH):
    """Cylindrical panorama of an omni-image (cv2.remap through the camera model), cropped
    to the rows and columns the mirror sees; returns (image, azimuth range, elevation range)."""
    import cv2

    mu, mv, th, el = panorama_maps(entry, width)
    pano = cv2.remap(img, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    valid = mu >= 0
    cols = np.nonzero(valid.any(axis=0))[0]
    rows = np.nonzero(valid.any(axis=1))[0]
    if len(cols) == 0:
        return pano, (float(th[0]), float(th[-1])), (float(el[0]), float(el[-1]))
    pano = pano[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    return (
        np.ascontiguousarray(pano),
        (float(th[cols[0]]), float(th[cols[-1]])),
        (float(el[rows[-1]]), float(el[rows[0]])),
    )


def render_views(scene: Scene, props, out: Path, spp: int, seed: int) -> dict:
    """Each camera's omni-image of the room (Mitsuba, analytic sensor) and its panorama."""
    from render.engine import render_camera
    from render.variants import choose_variant

    variant = choose_variant(None, "analytic")
    boards = corner_boards(scene)
    shapes = room_scene_shapes(scene, props)
    views = {}
    for e in scene.rig.cameras:
        r = render_camera(e, boards, mode="analytic", spp=spp, seed=seed, extra_shapes=shapes)
        img8 = display_8bit(r.image)
        write_png(out / f"{e.name}_omni.png", img8)
        pano, az, el = panorama(img8, e)
        write_png(out / f"{e.name}_panorama.png", pano)
        views[e.name] = {
            "omni": f"{e.name}_omni.png",
            "panorama": f"{e.name}_panorama.png",
            "panorama_azimuth_deg": [az[0], az[1]],
            "panorama_elevation_deg": [el[0], el[1]],
            "render_seconds": r.seconds,
        }
    return {
        "variant": variant,
        "spp": spp,
        "seed": seed,
        "boards": [b.to_dict() for b in boards],
        "cameras": views,
    }
