"""The digital-twin check: each used view rendered as the calibration says it was
taken -- the board at its fitted pose, seen through the fitted camera (Mitsuba's ``omni_mei``
sensor, :mod:`render.omni_sensor`) -- and compared with the real image.

Per view: the corners found in the render by the same board-plane detector the calibration
uses (:func:`calibrate.corners.find_board_on_plane`, the partial-board one where the rim cuts
the board) against the corners the calibration used in the real image (mean, rms and largest
offset over the corners both have), and an overlay (on the board's inner squares the real
image magenta, the render green, its dark and light squares matched to the photo's levels:
where they agree the picture is grey; elsewhere the real image, grey). The twin holds when
the offsets are within the calibration's own rms (the render's corners are the model's
prediction; the real corners sit on it up to their residuals). Where the real board's
squares are the other colour than the
rendered convention (MiniOmni's: the square inside corner (0, 0) white; with an even
``rows + cols`` the corner grid cannot tell), the overlay shows the render inverted on the
board and says so; the corners compared do not depend on it.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from calibrate.corners import _gray, corners_on_plane, find_board_on_plane
from calibrate.fit import _board_in_cam

#: samples per pixel of the twin renders (the board's corners, not its noise, are compared)
TWIN_SPP = 16


def twin_views(cal, gray, names, rows, cols, square, spp: int = TWIN_SPP, seed: int = 0):
    """Render every used view of ``cal`` and compare (module docstring). ``gray``: the
    images in the order of ``names``. Returns a list of dicts per view (``image``,
    ``corners``, ``mean_px``, ``rms_px``, ``max_px``, ``overlay``: a BGR picture, ``render``:
    the 8-bit grey render)."""
    from render.engine import render_camera, to_png8
    from render.variants import choose_variant
    from scenes.rig import CameraEntry

    choose_variant(os.environ.get("OMNISTEREO_VARIANT"), "analytic")
    cam = cal.camera
    eye = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    entry = CameraEntry(name="calibrated", position=(0.0, 0.0, 0.0), rotation=eye,
                        **cam.to_dict())  # fmt: skip
    by_name = dict(zip(names, gray, strict=True))
    out = []
    for v, (rv, tv) in zip(cal.views, cal.poses, strict=True):
        R, _ = cv2.Rodrigues(np.asarray(rv, dtype=float))
        board = _board_in_cam(R, np.asarray(tv, dtype=float), rows, cols, square)
        img = render_camera(entry, [board], spp=spp, seed=seed).image
        g = _gray(cv2.cvtColor(to_png8(img), cv2.COLOR_RGB2BGR))
        uv = find_board_on_plane(g, cam, np.eye(4), board)
        if uv is None:
            uv, _score = corners_on_plane(g, cam, np.eye(4), board)
        real = np.array([c if c is not None else [np.nan, np.nan] for c in v["corners"]], float)
        both = np.isfinite(uv[:, 0]) & np.isfinite(real[:, 0])
        d = np.linalg.norm(uv[both] - real[both], axis=1)
        photo = by_name[v["image"]]
        board_px = cv2.erode((g > 0).astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
        corr = _correlation(g[board_px], photo[board_px])
        shown = np.where(board_px, 255 - g, g) if corr < 0 else g
        grid = board_px & _squares_region(real, photo.shape)
        shown = _matched(shown, photo, grid if grid.any() else board_px)
        # BGR: on the squares the photo magenta, the render green (grey where they agree);
        # elsewhere the photo grey (a magenta frame hid the board at a glance)
        overlay = np.stack([photo, np.where(grid, shown, photo), photo], -1)
        out.append(
            {
                "image": v["image"],
                "inverted": bool(corr < 0),
                "corners": int(both.sum()),
                "mean_px": float(d.mean()) if len(d) else None,
                "rms_px": float(np.sqrt(np.mean(d**2))) if len(d) else None,
                "max_px": float(d.max()) if len(d) else None,
                "overlay": overlay,
                "render": g,
            }
        )
    return out


def _squares_region(corners, shape):
    """The board's inner squares in the image: the hull of the corners found (``corners``
    (n, 2), NaN where not). The outer ring of squares and the board's plain margin are left
    out: the margin's colour is not the squares' convention, and how far the ring reaches
    varies with the mirror's compression."""
    c = corners[np.isfinite(corners[:, 0])]
    out = np.zeros(shape, np.uint8)
    if len(c) >= 3:
        cv2.fillConvexPoly(out, cv2.convexHull(np.rint(c).astype(np.int32)), 1)
    return out > 0


def _matched(render, photo, where):
    """The render's levels on ``where`` mapped linearly so that its dark and its light
    squares take the photo's median level over the same pixels: the overlay is then grey where
    the two agree and coloured only where the edges part, not wherever the photo's contrast
    is lower than the render's."""
    r, p = render[where].astype(float), photo[where].astype(float)
    if r.size < 2 or r.max() == r.min():
        return render
    light = r >= 0.5 * (r.min() + r.max())
    if light.all() or not light.any():
        return render
    # medians: a blurred photo's squares are pulled toward grey at their edges only
    r0, r1 = np.median(r[~light]), np.median(r[light])
    p0, p1 = np.median(p[~light]), np.median(p[light])
    m = p0 + (render.astype(float) - r0) * (p1 - p0) / (r1 - r0)
    return np.where(where, np.clip(np.rint(m), 0, 255), render).astype(np.uint8)


def _correlation(a, b) -> float:
    """Pearson correlation of two pixel sets (0 when either is flat or empty)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2 or a.std() == 0 or b.std() == 0:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def twin_summary(views, rms_px: float) -> dict:
    """All views together: the corners compared, the mean and rms offset, and whether the twin
    holds (mean offset within the calibration's rms ``rms_px``)."""
    n = sum(v["corners"] for v in views)
    if n == 0:
        return {"corners": 0, "mean_px": None, "rms_px": None, "holds": False}
    ok = [v for v in views if v["corners"]]
    mean = sum(v["mean_px"] * v["corners"] for v in ok) / n
    rms = float(np.sqrt(sum(v["rms_px"] ** 2 * v["corners"] for v in ok) / n))
    return {"corners": n, "mean_px": mean, "rms_px": rms, "holds": bool(mean <= rms_px)}
