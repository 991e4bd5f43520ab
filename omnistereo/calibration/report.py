"""``calibrate --report DIR``: an offline HTML page a user can judge a calibration by.

What it shows (every number from the fit itself, nothing re-estimated):

* the intrinsics with their 1-sigma (``sigma^2 (J^T J)^+``), the warnings;
* the per-view reprojection rms, the views not used and why;
* each used view: the image with the detected corners, the corners reprojected through the
  fitted camera and pose, and the residual vectors magnified (thumbnails);
* the residuals of all views: their distribution against the Gaussian of the same sigma, and
  the residual vectors drawn at their corners over the whole frame;
* the coverage of the image by corners (where the calibration is not constrained);
* the projection's uncertainty over the image: the 1-sigma of a fixed ray's pixel from the
  intrinsics' covariance (worst direction), inside the mirror.

Files in DIR: ``index.html``, ``calibration_report.json`` (the page's numbers; the file that
marks DIR as this command's result), ``views/NN.png``, ``residuals.png``, ``field.png``,
``coverage.png``, ``uncertainty.png`` and, with ``--twin``, ``twin/NN.png`` (the digital-twin
overlays, :mod:`omnistereo.calibration.twin`). Written atomically
(:func:`scenes.outputs.atomic_dir`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from calibrate.fit import PARAMS, board_points, project_points, projection_jacobians
from omnistereo.html import document, esc, fmt, header, img, note, pyplot, table

#: page sections, in order: (id, title); the browser test checks every one is there
SECTIONS = (
    ("summary", "Summary"),
    ("intrinsics", "Intrinsics"),
    ("views", "Views"),
    ("residuals", "Residuals"),
    ("coverage", "Coverage"),
    ("uncertainty", "Projection uncertainty"),
    ("images", "Each view"),
)
#: the digital-twin section, present when the report was asked with ``--twin``
TWIN_SECTION = ("twin", "Digital twin")
COVERAGE_CAPTION = (
    "Each used view's board (filled, one colour per view) over the mean image, the mirror "
    "circle and the camera body's disc in white: where no board lies the calibration is "
    "extrapolated."
)
INVERTED_NOTE = "; the render inverted on the board (the real squares are the other colour)"
#: thumbnails and full-frame figures are drawn this many pixels wide at most
THUMB_W = 480
FRAME_W = 900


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


def _thumb(bgr):
    """A colour picture scaled to at most :data:`THUMB_W` pixels wide."""
    s = min(1.0, THUMB_W / bgr.shape[1])
    return bgr if s == 1.0 else cv2.resize(bgr, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)


def _pt(p, s, shift=4):
    """A pixel-centre coordinate as cv2's fixed-point integer point at scale ``s``."""
    return (round((p[0] + 0.5) * s * (1 << shift) - 0.5), round((p[1] + 0.5) * s * (1 << shift)))


def _draw_view(gray, obs, pred, mag):
    """One view's thumbnail: detected corners (green rings), reprojected (red crosses), the
    residual vectors magnified ``mag`` times (yellow)."""
    im, s = _bgr(gray, THUMB_W)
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


def field_image(mean_gray, pairs, mag):
    """The residual vectors of every view at their corners over the set's mean image."""
    im, s = _bgr((0.6 * mean_gray).astype(np.uint8), FRAME_W)
    for obs, pred in pairs:
        for o, p in zip(obs, pred, strict=True):
            if np.isfinite(o[0]):
                tip = o + mag * (o - p)
                cv2.line(im, _pt(o, s), _pt(tip, s), (0, 220, 255), 1, cv2.LINE_AA, 4)
                cv2.circle(im, _pt(o, s), 1 << 4, (60, 200, 60), -1, cv2.LINE_AA, 4)
    return im


def coverage_image(mean_gray, pairs, cal):
    """Each view's board outline (the hull of its corners) filled over the mean image, the
    mirror circle and the camera body's disc drawn: the frame's parts no corner constrains
    stay dark."""
    im, s = _bgr((0.5 * mean_gray).astype(np.uint8), FRAME_W)
    layer = np.zeros_like(im)
    colours = [tuple(int(c) for c in cv2.applyColorMap(np.uint8([[k]]), 2)[0, 0]) for k in
               np.linspace(0, 255, max(1, len(pairs))).astype(np.uint8)]  # fmt: skip
    for (obs, _), col in zip(pairs, colours, strict=True):
        o = obs[np.isfinite(obs[:, 0])]
        if len(o) >= 3:
            hull = cv2.convexHull(((o + 0.5) * s).astype(np.float32)).astype(np.int32)
            cv2.fillConvexPoly(layer, hull, col, cv2.LINE_AA)
    im = cv2.addWeighted(im, 1.0, layer, 0.45, 0.0)
    m = cal.camera.mask
    if m is not None:
        cv2.circle(im, _pt(m.center, s), round(m.radius * s) << 4, (255, 255, 255), 1,
                   cv2.LINE_AA, 4)  # fmt: skip
        if m.dead_radius > 0:
            cv2.circle(im, _pt(m.center, s), round(m.dead_radius * s) << 4, (200, 200, 200), 1,
                       cv2.LINE_AA, 4)  # fmt: skip
    return im


def projection_sigma(cal, step_px: float = 8.0):
    """The 1-sigma (px, worst direction) of the pixel a fixed camera-frame ray projects to,
    from the intrinsics' covariance, on a grid every ``step_px`` pixels (NaN outside the
    valid image). Returns (xs, ys, sigma (len(ys), len(xs)))."""
    c = cal.camera
    W, H = c.size
    xs = np.arange(step_px / 2, W, step_px)
    ys = np.arange(step_px / 2, H, step_px)
    uv = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    rays, ok = c.unproject(uv)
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
    fig, ax = plt.subplots(figsize=(7.0, 7.0 * size[1] / size[0] + 0.6), dpi=100)
    finite = np.isfinite(sig)
    vmax = float(np.nanpercentile(sig, 95)) if finite.any() else 1.0
    im = ax.imshow(sig, extent=(xs[0] - 4, xs[-1] + 4, ys[-1] + 4, ys[0] - 4), cmap="viridis",
                   vmin=0.0, vmax=max(vmax, 1e-6))  # fmt: skip
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    fig.colorbar(im, ax=ax, label="1-sigma of the projection (px)", shrink=0.8)
    fig.tight_layout()
    figs["uncertainty.png"] = fig
    return figs, sd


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
    pictures["field.png"] = field_image(mean, pairs, mag_field)
    pictures["coverage.png"] = coverage_image(mean, pairs, cal)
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
            pictures[f"twin/{k:02d}.png"] = _thumb(t.pop("overlay"))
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
        "views_rejected": cal.rejected,
        "warnings": cal.warnings,
        "magnification": {"views": mag_view, "field": mag_field},
        "twin": twin_data,
        "projection_sigma_px": {
            "median": float(np.nanmedian(sig)) if np.isfinite(sig).any() else None,
            "max": float(np.nanmax(sig)) if np.isfinite(sig).any() else None,
        },
    }
    return data, pictures


def render_html(data) -> str:
    """index.html from :func:`report_data`'s numbers."""
    intr = data["intrinsics"]
    n_used, n_rej = len(data["views"]), len(data["views_rejected"])
    warn = "".join(f"<li>{esc(w)}</li>" for w in data["warnings"]) or "<li>none</li>"
    ps = data["projection_sigma_px"]
    sections = {
        "summary": (
            f"<p class='note'>Model <b>{esc(data['model'])}</b>, {n_used} views used, "
            f"{n_rej} not used; reprojection rms <b>{fmt(data['rms_px'])} px</b> (the "
            f"residual components' sigma {fmt(data['residual_sigma_px'])} px, median "
            f"corner residual {fmt(data['residual_median_px'])} px). Image "
            f"{data['image_size'][0]} x {data['image_size'][1]} px.</p>"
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
        "views": table(
            ["image", "rms (px)", "max (px)", "corners", "picture"],
            [
                [
                    esc(v["image"]),
                    fmt(v["rms_px"]),
                    fmt(v["max_px"]),
                    str(v["corners"]),
                    f'<a href="#{esc(v["picture"])}">view</a>',
                ]
                for v in data["views"]
            ],
        )
        + rejected_html(data["views_rejected"]),
        "residuals": img(
            "residuals.png",
            "residual histogram",
            "Residual components of every used corner against the Gaussian of the same "
            "sigma: heavy tails or a skew mean corners that do not fit the model.",
        )
        + img(
            "field.png",
            "residual vector field",
            f"Residual vectors (yellow, magnified {fmt(data['magnification']['field'], 3)}x) at "
            "every used corner (green) over the set's mean image: a pattern (all pointing "
            "out, or one way in a region) is model error, noise points anywhere.",
            "pano",
        ),
        "coverage": img(
            "coverage.png",
            "coverage",
            COVERAGE_CAPTION,
            "pano",
        ),
        "uncertainty": img(
            "uncertainty.png",
            "projection uncertainty",
            f"1-sigma of the pixel a fixed ray projects to (worst direction), from the "
            f"intrinsics' covariance, inside the mirror: median {fmt(ps['median'], 3)} px, "
            f"max {fmt(ps['max'], 3)} px. It holds the centre's and the focal length's own "
            "uncertainty (a floor everywhere) and grows where no board constrained the model.",
            "pano",
        ),
        "images": "<div class='cam'>"
        + "".join(
            f'<span id="{esc(v["picture"])}"></span>'
            + img(
                v["picture"],
                v["image"],
                f"{esc(v['image'])}: rms {fmt(v['rms_px'])} px; detected corners green, "
                f"reprojected red, residuals yellow x{fmt(data['magnification']['views'], 3)}",
                "omni",
            )
            for v in data["views"]
        )
        + "</div>",
    }
    order = list(SECTIONS)
    tw = data.get("twin")
    if tw is not None:
        order.insert(len(order) - 1, TWIN_SECTION)
        inv = any(v["inverted"] for v in tw["views"])
        sections["twin"] = (
            f"<p class='note'>Each used view rendered as the calibration says it was taken "
            f"(the board at its fitted pose through the fitted camera, Mitsuba's omni_mei "
            f"sensor) and its corners found by the same board-plane detector: over "
            f"{tw['corners']} corners they lie {fmt(tw['mean_px'], 3)} px (mean; rms "
            f"{fmt(tw['rms_px'], 3)} px) from the corners the calibration used, against its "
            f"rms {fmt(data['rms_px'], 3)} px: the twin "
            f"<b>{'holds' if tw['holds'] else 'does not hold'}</b>.</p>"
            + table(
                ["image", "corners", "mean (px)", "rms (px)", "max (px)"],
                [
                    [
                        esc(v["image"]),
                        str(v["corners"]),
                        fmt(v["mean_px"]),
                        fmt(v["rms_px"]),
                        fmt(v["max_px"]),
                    ]
                    for v in tw["views"]
                ],
            )
            + "<div class='cam'>"
            + "".join(
                img(
                    v["picture"],
                    "twin " + v["image"],
                    f"{esc(v['image'])}: the photo magenta, the render green (grey where they "
                    f"agree){INVERTED_NOTE if v['inverted'] else ''}",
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
    banner = header(
        "Calibration report",
        f"omnistereo calibrate: {n_used} views, model {esc(data['model'])}, rms "
        f"{fmt(data['rms_px'])} px",
    )
    return document("Calibration report", banner, order, sections)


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
