"""``calibrate --report DIR``: an offline HTML page a user can judge a calibration by.

What it shows (every number from the fit itself, nothing re-estimated):

* the intrinsics with their 1-sigma (``sigma^2 (J^T J)^+``), the warnings;
* the per-view reprojection rms, worst first (a chart and a table), the views not used and why;
* each used view at full resolution: the image with the detected corners, the corners
  reprojected through the fitted camera and pose, and the residual vectors magnified;
* the residuals of all views: their distribution against the Gaussian of the same sigma, the
  residual vectors at their corners over the whole frame in one colour per view (a legend:
  a systematic cluster is traced to its view), and residual against radius from the principal
  point, radial and tangential (the key check for an omni model);
* the coverage of the image by the boards (one colour per view, a legend) and the density of
  the observations (corners per cell);
* the rim and the dead disc found, on the mean image, their centre and radii stated;
* the boards' poses in 3-D (camera frame);
* the projection's uncertainty over the image: the 1-sigma of a fixed ray's pixel from the
  intrinsics' covariance (worst direction), log scale, inside the valid region only.

Files in DIR: ``index.html``, ``calibration_report.json`` (the page's numbers; the file that
marks DIR as this command's result), ``views/NN.png``, ``residuals.png``, ``field.png``,
``radius.png``, ``rms.png``, ``coverage.png``, ``density.png``, ``mask.png``, ``poses.png``,
``uncertainty.png`` and, with ``--twin``, ``twin/NN.png`` (the digital-twin
overlays, :mod:`omnistereo.calibration.twin`). Written atomically
(:func:`scenes.outputs.atomic_dir`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from calibrate.fit import PARAMS, board_points, project_points, projection_jacobians
from omnistereo.html import CSS, document, esc, fmt, header, img, note, pyplot, table

#: page sections, in order: (id, title); the browser test checks every one is there
SECTIONS = (
    ("summary", "Summary"),
    ("intrinsics", "Intrinsics"),
    ("views", "Views, worst first"),
    ("residuals", "Residuals"),
    ("radius", "Residual against radius"),
    ("coverage", "Coverage"),
    ("mask", "Rim and dead disc"),
    ("poses", "Board poses"),
    ("uncertainty", "Projection uncertainty"),
    ("images", "Each view"),
)
#: the digital-twin section, present when the report was asked with ``--twin``
TWIN_SECTION = ("twin", "Digital twin")
COVERAGE_CAPTION = (
    "Each used view's board (the hull of its corners, filled in its view's colour: the legend "
    "on the right) over the mean image, the rim and the camera body's disc in white: where no "
    "board lies the calibration is extrapolated."
)
DENSITY_CAPTION = (
    "Observation density: used corners per cell over the frame (dark: none), the rim (solid) "
    "and the dead disc (dashed) in white. A model is only as good as the corners where it is "
    "used: an empty ring near the rim is where the distortion is extrapolated."
)
RADIUS_CAPTION = (
    "Every used corner's residual split into its radial (outward +) and tangential (ccw +) "
    "part against its distance from the principal point, one colour per view, with the mean "
    "and rms per radius bin (black). The key check for an omni model: a radial mean that "
    "drifts with radius (an S or a slope) is a projection or distortion model that does not "
    "fit; tangential rms that grows with radius is a wrong centre or decentring; flat lines "
    "at the noise level are a model that fits. Dotted: the rim."
)
INVERTED_NOTE = "; the render inverted on the board (the real squares are the other colour)"
#: the projection-uncertainty map's cell (px)
SIGMA_STEP_PX = 4.0


def reprojected(cal, rows, cols, square):
    """(observed, reprojected) corner pixels per used view, (n, 2) each, NaN where unused."""
    obj = board_points(rows, cols, square)
    intr = {k: getattr(cal.camera, k) for k in ("xi", "fx", "fy", "cx", "cy")}
    intr.update(k1=cal.camera.k1, k2=cal.camera.k2, p1=cal.camera.p1, p2=cal.camera.p2)
    out = []
    for v, (rv, t) in zip(cal.views, cal.poses, strict=True):
        R, _ = cv2.Rodrigues(np.asarray(rv, dtype=float))
        pred = project_points(obj @ R.T + np.asarray(t, dtype=float), intr)
        obs = np.array([c if c is not None else [np.nan, np.nan] for c in v["corners"]], float)
        out.append((obs, np.where(np.isfinite(obs), pred, np.nan)))
    return out


def _bgr(gray, width):
    """The grey image as BGR, scaled to at most ``width`` pixels wide; (image, scale)."""
    s = min(1.0, width / gray.shape[1])
    g = gray if s == 1.0 else cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(g, cv2.COLOR_GRAY2BGR), s


def _pt(p, s, shift=4):
    """A pixel-centre coordinate as cv2's fixed-point integer point at scale ``s``."""
    return (round((p[0] + 0.5) * s * (1 << shift) - 0.5), round((p[1] + 0.5) * s * (1 << shift)))


def _draw_view(gray, obs, pred, mag):
    """One view at full resolution: detected corners (green rings), reprojected (red
    crosses), the residual vectors magnified ``mag`` times (yellow)."""
    im, s = _bgr(gray, gray.shape[1])
    for o, p in zip(obs, pred, strict=True):
        if not np.isfinite(o[0]):
            continue
        cv2.circle(im, _pt(o, s), 4 << 4, (60, 200, 60), 1, cv2.LINE_AA, 4)
        tip = p + mag * (p - o)
        cv2.line(im, _pt(p, s), _pt(tip, s), (0, 220, 255), 1, cv2.LINE_AA, 4)
        c = _pt(p, s)
        d = 3 << 4
        cv2.line(im, (c[0] - d, c[1]), (c[0] + d, c[1]), (40, 40, 230), 1, cv2.LINE_AA, 4)
        cv2.line(im, (c[0], c[1] - d), (c[0], c[1] + d), (40, 40, 230), 1, cv2.LINE_AA, 4)
    return im


def field_image(mean_gray, pairs, mag, colours, labels):
    """The residual vectors of every view at their corners over the set's mean image (full
    resolution), each view in its colour, a legend strip on the right."""
    im, s = _bgr((0.6 * mean_gray).astype(np.uint8), mean_gray.shape[1])
    for (obs, pred), col in zip(pairs, colours, strict=True):
        c = _bgr255(col)
        for o, p in zip(obs, pred, strict=True):
            if np.isfinite(o[0]):
                tip = o + mag * (o - p)
                cv2.line(im, _pt(o, s), _pt(tip, s), c, 1, cv2.LINE_AA, 4)
                cv2.circle(im, _pt(o, s), 1 << 4, c, -1, cv2.LINE_AA, 4)
    return np.hstack([im, _legend_strip(im.shape[0], labels, colours)])


def coverage_image(mean_gray, pairs, cal, colours, labels):
    """Each view's board outline (the hull of its corners) over the mean image in its view's
    colour (filled lightly, outlined), the mirror circle and the camera body's disc drawn, a
    legend on the right: the frame's parts no corner constrains stay dark."""
    im, s = _bgr((0.5 * mean_gray).astype(np.uint8), mean_gray.shape[1])
    layer = np.zeros_like(im)
    hulls = []
    for (obs, _), col in zip(pairs, colours, strict=True):
        o = obs[np.isfinite(obs[:, 0])]
        if len(o) >= 3:
            hull = cv2.convexHull(((o + 0.5) * s).astype(np.float32)).astype(np.int32)
            fill = np.zeros(im.shape[:2], np.uint8)
            cv2.fillConvexPoly(fill, hull, 1, cv2.LINE_AA)
            layer[fill > 0] = np.maximum(layer[fill > 0], np.array(_bgr255(col), np.uint8))
            hulls.append((hull, col))
    im = cv2.addWeighted(im, 1.0, layer, 0.35, 0.0)
    for hull, col in hulls:
        cv2.polylines(im, [hull], True, _bgr255(col), 2, cv2.LINE_AA)
    m = cal.camera.mask
    if m is not None:
        cv2.circle(im, _pt(m.center, s), round(m.radius * s) << 4, (255, 255, 255), 1,
                   cv2.LINE_AA, 4)  # fmt: skip
        if m.dead_radius > 0:
            cv2.circle(im, _pt(m.center, s), round(m.dead_radius * s) << 4, (200, 200, 200), 1,
                       cv2.LINE_AA, 4)  # fmt: skip
    return im


def projection_sigma(cal, step_px: float = SIGMA_STEP_PX):
    """The 1-sigma (px, worst direction) of the pixel a fixed camera-frame ray projects to,
    from the intrinsics' covariance, on a grid every ``step_px`` pixels (NaN outside the
    valid region: off the model, outside the rim, inside the dead disc). Returns (xs, ys,
    sigma (len(ys), len(xs)))."""
    c = cal.camera
    W, H = c.size
    xs = np.arange(step_px / 2, W, step_px)
    ys = np.arange(step_px / 2, H, step_px)
    uv = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    rays, ok = c.unproject(uv)
    if c.mask is not None:
        ok = ok & c.mask.contains(uv)
    names = PARAMS[cal.model]
    intr = {k: getattr(c, k) for k in ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")}
    sig = np.full(len(uv), np.nan)
    if cal.cov is not None and ok.any():
        Jk, _ = projection_jacobians(rays[ok], intr, names)
        S = Jk @ cal.cov @ Jk.transpose(0, 2, 1)  # (n, 2, 2)
        lam = np.linalg.eigvalsh(S)[:, -1]
        sig[ok] = np.sqrt(np.maximum(lam, 0.0))
    return xs, ys, sig.reshape(len(ys), len(xs))


def residual_stats(pairs):
    """(residuals (n, 2) of every view's corners, NaN where unused; their median norm; the
    magnification of the views' and of the field's residual arrows: a median arrow ~3 and
    ~4 px) from :func:`reprojected`'s pairs."""
    res = np.concatenate([o - p for o, p in pairs]) if pairs else np.zeros((0, 2))
    norms = np.linalg.norm(res, axis=1)
    med = float(np.nanmedian(norms)) if np.isfinite(norms).any() else 0.0
    mag_view = float(np.clip(3.0 / max(med, 1e-3), 1.0, 200.0))
    mag_field = float(np.clip(4.0 / max(med, 1e-3), 1.0, 400.0))
    return res, med, mag_view, mag_field


def residual_figures(res, sigma_grid, size):
    """The residual histogram against its Gaussian and (``sigma_grid`` not None:
    :func:`projection_sigma`'s grid) the uncertainty map (matplotlib)."""
    plt = pyplot()
    figs = {}
    r = res[np.isfinite(res).all(axis=1)]
    sd = float(np.sqrt(np.mean(r**2))) if len(r) else 1.0
    fig, ax = plt.subplots(figsize=(6.4, 3.4), dpi=100)
    lim = max(4.0 * sd, float(np.max(np.abs(r))) if len(r) else 1.0)
    bins = np.linspace(-lim, lim, 61)
    ax.hist(r[:, 0], bins, density=True, alpha=0.55, label="x residuals")
    ax.hist(r[:, 1], bins, density=True, alpha=0.55, label="y residuals")
    x = np.linspace(-lim, lim, 400)
    ax.plot(x, np.exp(-0.5 * (x / sd) ** 2) / (sd * math.sqrt(2 * math.pi)), "k-",
            label=f"Gaussian, sigma {sd:.3f} px")  # fmt: skip
    ax.set_xlabel("residual (px)")
    ax.set_ylabel("density")
    ax.legend(fontsize=8)
    fig.tight_layout()
    figs["residuals.png"] = fig
    if sigma_grid is None:
        return figs, sd
    xs, ys, sig = sigma_grid
    from matplotlib.colors import LogNorm

    fig, ax = plt.subplots(figsize=(8.0, 8.0 * size[1] / size[0] + 0.6), dpi=100)
    pos = np.isfinite(sig) & (sig > 0)
    lo = float(np.nanmin(sig[pos])) if pos.any() else 1e-3
    hi = float(np.nanmax(sig[pos])) if pos.any() else 1.0
    h = 0.5 * (xs[1] - xs[0]) if len(xs) > 1 else 0.5
    im = ax.imshow(np.where(pos, sig, np.nan), extent=(xs[0] - h, xs[-1] + h, ys[-1] + h,
                   ys[0] - h), cmap="viridis", norm=LogNorm(lo, max(hi, 1.0001 * lo)),
                   interpolation="nearest")  # fmt: skip
    ax.set_facecolor("0.85")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    fig.colorbar(im, ax=ax, label="1-sigma of the projection (px, log scale)", shrink=0.8)
    fig.tight_layout()
    figs["uncertainty.png"] = fig
    return figs, sd


# ----------------------------------------------------------------- per-view colours, figures
def view_colours(n: int) -> list:
    """One distinct colour per view, RGB in [0, 1] (tab10 up to 9 views, tab20 up to 18,
    their greys left out: a grey view would vanish on the grey mean image; hsv beyond): the
    same colour marks a view in the residual field, the coverage, the rms chart, the radius
    plot, the board poses and the views table."""
    plt = pyplot()
    for name, grey, size in (("tab10", {7}, 9), ("tab20", {14, 15}, 18)):
        if n <= size:
            cm = plt.get_cmap(name)
            pal = [cm(k) for k in range(cm.N) if k not in grey]
            return [tuple(float(x) for x in pal[k][:3]) for k in range(n)]
    cm = plt.get_cmap("hsv")
    return [tuple(float(x) for x in cm(k / n)[:3]) for k in range(n)]


def _bgr255(rgb) -> tuple:
    return (int(255 * rgb[2]), int(255 * rgb[1]), int(255 * rgb[0]))


def _hex(rgb) -> str:
    return "#" + "".join(f"{round(255 * x):02x}" for x in rgb)


def _legend_strip(height: int, labels, colours, width: int = 170):
    """A white strip (BGR) with one coloured swatch and label per view, in columns."""
    strip = np.full((height, width, 3), 255, np.uint8)
    line = 18
    per_col = max(1, (height - 10) // line)
    cols = math.ceil(len(labels) / per_col)
    if cols > 1:
        strip = np.full((height, width * cols, 3), 255, np.uint8)
    for k, (lab, col) in enumerate(zip(labels, colours, strict=True)):
        x0 = 8 + (k // per_col) * width
        y0 = 8 + (k % per_col) * line
        cv2.rectangle(strip, (x0, y0), (x0 + 12, y0 + 12), _bgr255(col), -1)
        cv2.putText(strip, str(lab)[:22], (x0 + 18, y0 + 11), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (30, 30, 30), 1, cv2.LINE_AA)  # fmt: skip
    return strip


def view_labels(views) -> list:
    """``k: image`` per view (the legend's and the tables' label)."""
    return [f"{k}: {_short(v['image'])}" for k, v in enumerate(views)]


def _short(name) -> str:
    """An image's file name without its folder (legends and chart labels)."""
    return str(name).replace("\\", "/").rsplit("/", 1)[-1]


def radial_tangential(obs, res, centre):
    """Each corner's distance from ``centre`` (px) and its residual's radial (outward +) and
    tangential (counter-clockwise in the image, +) components; ``obs``/``res`` (n, 2)."""
    d = np.asarray(obs, float) - np.asarray(centre, float)
    r = np.linalg.norm(d, axis=1)
    u = d / np.where(r > 0, r, 1.0)[:, None]
    radial = np.sum(res * u, axis=1)
    tangential = u[:, 0] * res[:, 1] - u[:, 1] * res[:, 0]
    return r, radial, tangential


def radius_figure(pairs, centre, colours, r_max=None):
    """Residual against radius from ``centre``: the radial and the tangential component of
    every corner (one colour per view) and their rms in radius bins (black): a radial trend
    is a wrong projection / distortion model, a tangential one a wrong centre or decentring.
    Returns (figure, numbers: per bin radius, radial mean and rms, tangential rms)."""
    plt = pyplot()
    fig, axs = plt.subplots(2, 1, figsize=(8.0, 5.6), dpi=100, sharex=True)
    allr, allrad, alltan = [], [], []
    for (obs, pred), col in zip(pairs, colours, strict=True):
        ok = np.isfinite(obs[:, 0])
        r, rad, tan = radial_tangential(obs[ok], (obs - pred)[ok], centre)
        axs[0].plot(r, rad, ".", ms=3, color=col, alpha=0.8)
        axs[1].plot(r, tan, ".", ms=3, color=col, alpha=0.8)
        allr.append(r)
        allrad.append(rad)
        alltan.append(tan)
    r = np.concatenate(allr) if allr else np.zeros(0)
    rad = np.concatenate(allrad) if allr else np.zeros(0)
    tan = np.concatenate(alltan) if allr else np.zeros(0)
    bins = {"radius_px": [], "radial_mean_px": [], "radial_rms_px": [], "tangential_rms_px": []}
    if len(r):
        edges = np.linspace(r.min(), r.max() + 1e-9, 11)
        k = np.digitize(r, edges) - 1
        for b in range(10):
            m = k == b
            if m.sum() >= 5:
                bins["radius_px"].append(float(0.5 * (edges[b] + edges[b + 1])))
                bins["radial_mean_px"].append(float(rad[m].mean()))
                bins["radial_rms_px"].append(float(np.sqrt(np.mean(rad[m] ** 2))))
                bins["tangential_rms_px"].append(float(np.sqrt(np.mean(tan[m] ** 2))))
        rb = bins["radius_px"]
        axs[0].plot(rb, bins["radial_mean_px"], "k-", lw=1.8, label="mean per radius bin")
        axs[0].plot(rb, bins["radial_rms_px"], "k--", lw=1.2, label="rms per radius bin")
        axs[1].plot(rb, bins["tangential_rms_px"], "k--", lw=1.2, label="rms per radius bin")
    for ax, what in zip(axs, ("radial (outward +)", "tangential (ccw +)"), strict=True):
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_ylabel(f"{what} residual (px)", fontsize=9)
        ax.legend(fontsize=8, loc="upper left")
        ax.grid(alpha=0.3)
    if r_max is not None:
        axs[1].axvline(r_max, color="0.3", ls=":", lw=1)
        axs[0].axvline(r_max, color="0.3", ls=":", lw=1)
    axs[1].set_xlabel("distance from the principal point (px)")
    fig.tight_layout()
    return fig, bins


def rms_figure(views, colours):
    """Per-view rms, worst first (horizontal bars in the views' colours)."""
    plt = pyplot()
    order = sorted(range(len(views)), key=lambda k: -views[k]["rms_px"])
    h = 0.8 + 0.28 * max(len(views), 1)
    fig, ax = plt.subplots(figsize=(7.0, h), dpi=100)
    y = np.arange(len(order))
    ax.barh(y, [views[k]["rms_px"] for k in order], color=[colours[k] for k in order])
    ax.set_yticks(y, [f"{k}: {_short(views[k]['image'])}" for k in order], fontsize=8)
    ax.invert_yaxis()
    med = float(np.median([v["rms_px"] for v in views])) if views else 0.0
    ax.axvline(med, color="k", ls="--", lw=1, label=f"median {med:.3g} px")
    ax.set_xlabel("reprojection rms (px)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def density_figure(pairs, size, mask, cell: float = 16.0):
    """Observation density: used corners per ``cell`` x ``cell`` px cell over the frame, the
    rim and the dead disc drawn (where the count is 0 the model is extrapolated)."""
    plt = pyplot()
    W, H = size
    obs = np.concatenate([o[np.isfinite(o[:, 0])] for o, _ in pairs]) if pairs else np.zeros((0, 2))
    xe, ye = np.arange(0, W + cell, cell), np.arange(0, H + cell, cell)
    n, _, _ = np.histogram2d(obs[:, 1], obs[:, 0], bins=(ye, xe))
    fig, ax = plt.subplots(figsize=(7.5, 7.5 * H / W + 0.5), dpi=100)
    shown = np.where(n > 0, n, np.nan)
    im = ax.imshow(shown, extent=(0, xe[-1], ye[-1], 0), cmap="viridis", interpolation="nearest")
    _mask_circles(ax, mask)
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_facecolor("0.15")
    fig.colorbar(im, ax=ax, label=f"corners per {cell:g} x {cell:g} px cell (dark: none)",
                 shrink=0.8)  # fmt: skip
    fig.tight_layout()
    cx, cy = np.meshgrid(0.5 * (xe[:-1] + xe[1:]), 0.5 * (ye[:-1] + ye[1:]))
    inside = np.ones(n.shape, bool)
    if mask is not None:
        inside = mask.contains(np.stack([cx.ravel(), cy.ravel()], -1)).reshape(n.shape)
    filled = float((n[inside] > 0).mean()) if inside.any() else 0.0
    return fig, {"cell_px": cell, "valid_cells_with_corners": filled, "max": int(n.max())}


def _mask_circles(ax, mask):
    if mask is None:
        return
    from matplotlib.patches import Circle

    ax.add_patch(Circle(mask.center, mask.radius, fill=False, ec="w", lw=1.2, ls="-"))
    if mask.dead_radius > 0:
        ax.add_patch(Circle(mask.center, mask.dead_radius, fill=False, ec="w", lw=1.2, ls="--"))


def mask_image(mean_gray, mask):
    """The set's mean image at full resolution with the found rim (green), the dead disc
    (orange) and their centre (a cross) drawn."""
    im, s = _bgr(mean_gray.astype(np.uint8), mean_gray.shape[1])
    if mask is None:
        return im
    c = _pt(mask.center, s)
    cv2.circle(im, c, round(mask.radius * s * 16), (60, 220, 60), 2, cv2.LINE_AA, 4)
    if mask.dead_radius > 0:
        cv2.circle(im, c, round(mask.dead_radius * s * 16), (0, 150, 255), 2, cv2.LINE_AA, 4)
    d = 10 << 4
    cv2.line(im, (c[0] - d, c[1]), (c[0] + d, c[1]), (0, 0, 255), 2, cv2.LINE_AA, 4)
    cv2.line(im, (c[0], c[1] - d), (c[0], c[1] + d), (0, 0, 255), 2, cv2.LINE_AA, 4)
    return im


def poses_figure(cal, rows, cols, square, colours):
    """The boards of the used views in the camera frame (3-D, the camera at the origin with
    its axes), each in its view's colour and labelled with its index."""
    plt = pyplot()
    obj = board_points(rows, cols, square)
    outline = obj[[0, cols - 1, rows * cols - 1, (rows - 1) * cols, 0]]
    fig = plt.figure(figsize=(7.0, 6.0), dpi=100)
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    pts = [np.zeros((1, 3))]
    for k, ((rv, t), col) in enumerate(zip(cal.poses, colours, strict=True)):
        R, _ = cv2.Rodrigues(np.asarray(rv, dtype=float))
        q = outline @ R.T + np.asarray(t, dtype=float)
        ax.plot(q[:, 0], q[:, 1], q[:, 2], "-", color=col, lw=1.6)
        m = q[:4].mean(axis=0)
        ax.text(m[0], m[1], m[2], str(k), fontsize=8, color=col)
        pts.append(q)
    P = np.concatenate(pts)
    half = max(float(np.max(np.abs(P))), 1e-3)
    for a, c in enumerate(("tab:red", "tab:green", "tab:blue")):
        e = np.zeros(3)
        e[a] = 0.25 * half
        ax.plot([0, e[0]], [0, e[1]], [0, e[2]], color=c, lw=2)
    ax.scatter([0], [0], [0], color="k", s=18)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_zlim(-half, half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m, the mirror's axis)")
    ax.view_init(elev=25, azim=-60)
    fig.tight_layout()
    return fig


def camera_figures(prefix, cal, pairs, views, mean, mag_field, rows, cols, square):
    """The figures both calibration pages draw per camera, into ``{prefix + name: picture}``;
    returns (pictures, numbers: the radius bins and the density's)."""
    colours = view_colours(len(pairs))
    labels = view_labels(views)
    pics = {
        f"{prefix}field.png": field_image(mean, pairs, mag_field, colours, labels),
        f"{prefix}coverage.png": coverage_image(mean, pairs, cal, colours, labels),
        f"{prefix}mask.png": mask_image(mean, cal.camera.mask),
        f"{prefix}rms.png": rms_figure(views, colours),
        f"{prefix}poses.png": poses_figure(cal, rows, cols, square, colours),
    }
    c = cal.camera
    m = c.mask
    pics[f"{prefix}radius.png"], bins = radius_figure(
        pairs, (c.cx, c.cy), colours, None if m is None else m.radius
    )
    pics[f"{prefix}density.png"], dens = density_figure(pairs, c.size, m)
    return pics, {"radius_bins": bins, "density": dens, "colours": [_hex(x) for x in colours]}


def mask_data(mask) -> dict | None:
    """The found rim and dead disc (px), or None (no mask)."""
    if mask is None:
        return None
    return {
        "center_px": [float(x) for x in mask.center],
        "radius_px": float(mask.radius),
        "dead_radius_px": float(mask.dead_radius),
    }


def mask_caption(m) -> str:
    """The mask figure's caption: the centre and radii stated."""
    if m is None:
        return "No mask: the whole frame is image."
    dead = (
        f"dead disc (the camera body, orange) radius <b>{fmt(m['dead_radius_px'], 5)} px</b>"
        if m["dead_radius_px"] > 0
        else "no dead disc"
    )
    return (
        f"The set's mean image with the rim found (green) centre <b>("
        f"{fmt(m['center_px'][0], 5)}, {fmt(m['center_px'][1], 5)}) px</b> (red cross), radius "
        f"<b>{fmt(m['radius_px'], 5)} px</b>; {dead}. Corners outside the rim or inside the "
        "dead disc are not used; the circles should sit on the mirror's edge and the body's."
    )


def report_data(cal, gray, names, rows, cols, square, twin: bool = False):
    """The page's numbers and pictures: (data dict, {file name: BGR image or figure});
    ``gray`` the images in the order of ``names`` (as the views name them); ``twin``: also
    the digital-twin check (:mod:`omnistereo.calibration.twin`: a Mitsuba render per view)."""
    pairs = reprojected(cal, rows, cols, square)
    res, med, mag_view, mag_field = residual_stats(pairs)
    index = {v["image"]: k for k, v in enumerate(cal.views)}
    pictures = {}
    by_name = dict(zip(names, gray, strict=True))
    for k, (v, (obs, pred)) in enumerate(zip(cal.views, pairs, strict=True)):
        g = by_name.get(v["image"])
        if g is not None:
            pictures[f"views/{k:02d}.png"] = _draw_view(g, obs, pred, mag_view)
    mean = np.mean(np.stack([g.astype(np.float32) for g in gray]), axis=0)
    pics, extra = camera_figures("", cal, pairs, cal.views, mean, mag_field, rows, cols, square)
    pictures.update(pics)
    grid = projection_sigma(cal)
    figs, sd = residual_figures(res, grid, cal.camera.size)
    pictures.update(figs)
    sig = grid[2]
    c = cal.camera
    twin_data = None
    if twin:
        from omnistereo.calibration.twin import twin_summary, twin_views

        tv = twin_views(cal, gray, names, rows, cols, square)
        for k, t in enumerate(tv):
            pictures[f"twin/{k:02d}.png"] = t.pop("overlay")
            t.pop("render")
            t["picture"] = f"twin/{k:02d}.png"
        twin_data = {"views": tv, **twin_summary(tv, cal.rms_px)}
    data = {
        "model": cal.model,
        "rms_px": cal.rms_px,
        "residual_sigma_px": sd,
        "residual_median_px": med,
        "image_size": list(c.size),
        "intrinsics": {
            k: {"value": float(getattr(c, k)), "std": cal.std.get(k)}
            for k in ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")
        },
        "views": [
            {
                "image": v["image"],
                "rms_px": v["rms_px"],
                "corners": int(sum(x is not None for x in v["corners"])),
                "max_px": float(np.nanmax(np.linalg.norm(o - p, axis=1))),
                "picture": f"views/{index[v['image']]:02d}.png",
            }
            for v, (o, p) in zip(cal.views, pairs, strict=True)
        ],
        "views_worst_first": sorted(range(len(cal.views)), key=lambda k: -cal.views[k]["rms_px"]),
        "view_colours": extra["colours"],
        "radius_bins": extra["radius_bins"],
        "density": extra["density"],
        "mask": mask_data(c.mask),
        "views_rejected": cal.rejected,
        "warnings": cal.warnings,
        "magnification": {"views": mag_view, "field": mag_field},
        "twin": twin_data,
        "projection_sigma_px": {
            "step_px": float(grid[0][1] - grid[0][0]) if len(grid[0]) > 1 else None,
            "min": float(np.nanmin(sig)) if np.isfinite(sig).any() else None,
            "median": float(np.nanmedian(sig)) if np.isfinite(sig).any() else None,
            "max": float(np.nanmax(sig)) if np.isfinite(sig).any() else None,
        },
    }
    return data, pictures


def linked(src, alt, caption, cls="") -> str:
    """A figure whose picture links to the full-size image (a thumbnail on the page)."""
    return f'<a href="{esc(src)}" class="full">' + img(src, alt, caption, cls) + "</a>"


def swatch(colour) -> str:
    return f'<span class="sw" style="background:{esc(colour)}"></span>'


#: the calibration pages' styles (the kit's plus swatches and full-width figures)
CALIB_CSS = CSS + (
    ".sw{display:inline-block;width:12px;height:12px;margin-right:6px;vertical-align:-1px;"
    "border:1px solid #888}a.full{color:inherit;text-decoration:none}"
    "figure.wide{max-width:1300px}.wide img{max-width:1300px}"
    ".warn{background:#fff4e0;border:2px solid #d08000;padding:6px 14px;margin:8px 0;"
    "max-width:1000px;font-size:14px}.warn ul{margin:4px 0}\n"
)


def camera_figures_html(prefix, data, mag_field) -> dict:
    """The per-camera sections' HTML both pages share: {section id: HTML}."""
    m = data.get("mask")
    return {
        "residuals": img(
            f"{prefix}residuals.png",
            "residual histogram",
            "Residual components of every used corner against the Gaussian of the same "
            "sigma: heavy tails or a skew mean corners that do not fit the model.",
        )
        + linked(
            f"{prefix}field.png",
            "residual vector field",
            f"Residual vectors (magnified {fmt(mag_field, 3)}x) at every used corner over the "
            "set's mean image, one colour per view (legend on the right: <i>k: image</i>, "
            "as in the views table): a pattern (all pointing out, or one way in a region) is "
            "model error, a cluster of one colour is one bad view, noise points anywhere. "
            "Full resolution: click.",
            "wide",
        ),
        "radius": img(f"{prefix}radius.png", "residual against radius", RADIUS_CAPTION),
        "coverage": linked(f"{prefix}coverage.png", "coverage", COVERAGE_CAPTION, "wide")
        + img(
            f"{prefix}density.png",
            "observation density",
            DENSITY_CAPTION
            + f" {fmt(100 * data['density']['valid_cells_with_corners'], 3)} % of the "
            f"{fmt(data['density']['cell_px'], 3)} px cells inside the valid region hold a "
            "corner.",
        ),
        "mask": linked(f"{prefix}mask.png", "rim and dead disc", mask_caption(m), "wide"),
        "poses": img(
            f"{prefix}poses.png",
            "board poses",
            "The used views' boards (their corner grid's outline, in the view's colour, "
            "labelled with its index) in the camera frame, the camera at the origin (axes x "
            "red, y green, z blue: the mirror's axis): a set that spans distances and tilts "
            "constrains the model; boards all at one distance do not.",
        ),
    }


def views_table(views, order, colours, extra_head=(), extra=None) -> str:
    """The views worst first: colour, index, image, rms, max, corners (and ``extra(v)``)."""
    head = ["view", "image", "rms (px)", "max (px)", "corners", *extra_head]
    rows = []
    for k in order:
        v = views[k]
        rows.append(
            [
                swatch(colours[k]) + str(k),
                esc(v["image"]),
                fmt(v["rms_px"]),
                fmt(v["max_px"]),
                str(v["corners"]),
                *(extra(v) if extra else []),
            ]
        )
    return table(head, rows)


def render_html(data) -> str:
    """index.html from :func:`report_data`'s numbers."""
    intr = data["intrinsics"]
    n_used, n_rej = len(data["views"]), len(data["views_rejected"])
    warn = "".join(f"<li>{esc(w)}</li>" for w in data["warnings"]) or "<li>none</li>"
    ps = data["projection_sigma_px"]
    views, order, cols = data["views"], data["views_worst_first"], data["view_colours"]
    worst = ", ".join(
        f"{k}: {esc(_short(views[k]['image']))} {fmt(views[k]['rms_px'], 3)} px" for k in order[:3]
    )
    rb = data["radius_bins"]
    radial_drift = max(abs(x) for x in rb["radial_mean_px"]) if rb["radial_mean_px"] else None
    sections = {
        "summary": (
            f"<p class='note'>Model <b>{esc(data['model'])}</b>, {n_used} views used, "
            f"{n_rej} not used; reprojection rms <b>{fmt(data['rms_px'])} px</b> (the "
            f"residual components' sigma {fmt(data['residual_sigma_px'])} px, median "
            f"corner residual {fmt(data['residual_median_px'])} px). Image "
            f"{data['image_size'][0]} x {data['image_size'][1]} px. Worst views: {worst}. "
            f"Largest radial residual mean in a radius bin: {fmt(radial_drift, 3)} px "
            "(<a href='#radius'>residual against radius</a>).</p>"
            f"<p class='note'>Warnings:</p><ul class='note'>{warn}</ul>"
        ),
        "intrinsics": table(
            ["parameter", "value", "1 sigma"],
            [
                [esc(k), fmt(v["value"], 7), fmt(v["std"], 3) if v["std"] is not None else "-"]
                for k, v in intr.items()
            ],
        )
        + "<p class='note'>1 sigma from sigma<sup>2</sup> (J<sup>T</sup>J)<sup>+</sup> at the "
        "optimum: noise, not detection bias. A parameter the model does not fit shows 0 "
        "and no sigma.</p>",
        "views": img(
            "rms.png",
            "per-view rms",
            "Per-view reprojection rms, worst first, in the views' colours (dashed: the "
            "median): a view far above the rest is a bad detection or a moved board.",
        )
        + views_table(
            views,
            order,
            cols,
            ["picture"],
            lambda v: [f'<a href="{esc(v["picture"])}">full size</a>'],
        )
        + rejected_html(data["views_rejected"]),
        "uncertainty": img(
            "uncertainty.png",
            "projection uncertainty",
            f"1-sigma of the pixel a fixed ray projects to (worst direction), from the "
            f"intrinsics' covariance, log colour scale, in {fmt(ps.get('step_px'), 2)} px "
            f"cells, inside the valid region only (outside the rim and inside the dead disc: "
            f"grey): min {fmt(ps.get('min'), 3)} px, median {fmt(ps['median'], 3)} px, max "
            f"{fmt(ps['max'], 3)} px. It holds the centre's and the focal length's own "
            "uncertainty (a floor everywhere) and grows where no board constrained the model.",
            "pano",
        ),
        "images": "<div class='cam'>"
        + "".join(
            f'<span id="{esc(v["picture"])}"></span>'
            + linked(
                v["picture"],
                v["image"],
                f"{swatch(cols[k])}{k}: {esc(v['image'])}: rms {fmt(v['rms_px'])} px; detected "
                f"corners green, reprojected red, residuals yellow "
                f"x{fmt(data['magnification']['views'], 3)}; click for full size",
                "omni",
            )
            for k, v in enumerate(views)
        )
        + "</div>",
    }
    sections.update(camera_figures_html("", data, data["magnification"]["field"]))
    order_s = list(SECTIONS)
    tw = data.get("twin")
    if tw is not None:
        order_s.insert(len(order_s) - 1, TWIN_SECTION)
        sections["twin"] = twin_html(tw, data)
    banner = header(
        "Calibration report",
        f"omnistereo calibrate: {n_used} views, model {esc(data['model'])}, rms "
        f"{fmt(data['rms_px'])} px",
    )
    return document("Calibration report", banner, order_s, sections, css=CALIB_CSS)


def twin_html(tw, data) -> str:
    """The digital-twin section: the twin's offsets against each view's own fit rms (not
    the residual table again), and the overlays at full resolution."""
    inv = any(v["inverted"] for v in tw["views"])
    fit = {v["image"]: v for v in data["views"]}
    rows = []
    for v in tw["views"]:
        f = fit.get(v["image"], {})
        r = f.get("rms_px")
        ok = None if v["mean_px"] is None or r is None else v["mean_px"] <= r
        rows.append(
            [
                esc(v["image"]),
                str(v["corners"]),
                fmt(v["mean_px"], 3),
                fmt(v["max_px"], 3),
                fmt(r, 3),
                "-" if ok is None else ("yes" if ok else "<b>no</b>"),
            ]
        )
    return (
        f"<p class='note'>Each used view rendered as the calibration says it was taken "
        f"(the board at its fitted pose through the fitted camera, Mitsuba's omni_mei "
        f"sensor) and its corners found by the same board-plane detector: over "
        f"{tw['corners']} corners they lie {fmt(tw['mean_px'], 3)} px (mean; rms "
        f"{fmt(tw['rms_px'], 3)} px) from the corners the calibration used, against its "
        f"rms {fmt(data['rms_px'], 3)} px: the twin "
        f"<b>{'holds' if tw['holds'] else 'does not hold'}</b>.</p>"
        + table(
            [
                "image",
                "corners compared",
                "render to photo corners, mean (px)",
                "max (px)",
                "the view's fit rms (px)",
                "mean within the fit rms",
            ],
            rows,
        )
        + "<div class='cam'>"
        + "".join(
            linked(
                v["picture"],
                "twin " + v["image"],
                f"{esc(_short(v['image']))}: off the board's inner squares (the corners' "
                f"hull) the photo (grey); on them the photo magenta, the render green (its "
                f"levels matched to the photo's): grey where they agree, colour fringes where "
                f"they part{INVERTED_NOTE if v['inverted'] else ''}; click for full size",
                "omni",
            )
            for v in tw["views"]
        )
        + "</div>"
        + (
            "<p class='note'>The real board's squares are the other colour than the "
            "rendered convention (with an even rows + cols the corner grid cannot tell): "
            "the overlays show the render inverted on the board.</p>"
            if inv
            else ""
        )
    )


def rejected_html(rejected) -> str:
    """The views a fit did not use and why (both calibration pages)."""
    if not rejected:
        return "<h3>Not used</h3>" + note("every view was used")
    rows = [[esc(r["image"]), fmt(r["rms_px"]), esc(r["reason"])] for r in rejected]
    return "<h3>Not used</h3>" + table(["image", "rms (px)", "why"], rows)


def write_pictures(tmp, pictures) -> None:
    """Each picture into ``tmp``: images (arrays) as PNG, matplotlib figures through
    :func:`scenes.outputs.write_figure`."""
    from scenes.outputs import encode_png, write_bytes, write_figure

    for name, pic in sorted(pictures.items()):
        if isinstance(pic, np.ndarray):
            write_bytes(tmp / name, encode_png(pic, rgb=False))
        else:
            write_figure(tmp / name, pic)


def close_pictures(pictures) -> None:
    """Close the matplotlib figures among ``pictures`` (whether or not they were written)."""
    plt = pyplot()
    for pic in pictures.values():
        if not isinstance(pic, np.ndarray):
            plt.close(pic)


def write_report(dest, cal, gray, names, rows, cols, square, twin: bool = False) -> dict:
    """The report in directory ``dest`` (atomic: whole or not at all; inside
    :func:`scenes.outputs.all_or_nothing` it is committed with the calibration). Returns its
    data."""
    from scenes.outputs import atomic_dir, json_bytes, write_bytes

    data, pictures = report_data(cal, gray, names, rows, cols, square, twin)
    try:
        with atomic_dir(dest, kind="calibration-report") as tmp:
            (tmp / "views").mkdir()
            if twin:
                (tmp / "twin").mkdir()
            write_pictures(tmp, pictures)
            write_bytes(tmp / "index.html", render_html(data).encode())
            write_bytes(tmp / "calibration_report.json", json_bytes(data))
    finally:
        close_pictures(pictures)
    return data
