"""``calibrate-rig --report DIR``: an offline HTML page a user can judge a rig calibration by.

Every number is the joint fit's (:func:`calibrate.stereo.calibrate_rig`: every camera's
intrinsics, the relative poses and the boards' poses adjusted together), nothing re-estimated:

* summary: the cameras, the views each used, the views every camera shares, the joint rms,
  the warnings (e.g. too few shared views) at the top;
* the rig's own uncertainty (``RigCalibration.std``, ``sigma^2 (J^T J)^+`` of the joint
  adjustment): per camera its intrinsics +- 1 sigma, and each camera's pose relative to the
  first (``T_c1->cj``): translation, baseline ``|t|`` and rotation vector, each +- 1 sigma;
* a plan and a 3-D view of the cameras and the boards of the shared views (world frame);
* per camera: the per-view rms of the joint fit worst first (the corners reprojected through
  the joint camera at the joint board pose ``T_c1->cj T_b->c1``), the views not used and why,
  and the single-camera report's figures (:mod:`omnistereo.calibration.report`): the
  residuals' distribution, the residual vectors over the frame one colour per view, residual
  against radius (radial and tangential), coverage and observation density, the rim and the
  dead disc on the mean image, the board poses in the camera's frame and (from the camera's
  own fit's covariance) the projection uncertainty.

Files in DIR: ``index.html``, ``rig_calibration_report.json`` (the page's numbers; the file
that marks DIR as this command's result), ``layout.png`` and per camera ``cam<j>/``
``residuals.png``, ``field.png``, ``radius.png``, ``rms.png``, ``coverage.png``,
``density.png``, ``mask.png``, ``poses.png``, ``uncertainty.png`` and ``views/NN.png`` (each
used view at full resolution; ``j`` from 0 in ``--camera`` order).
Written atomically (:func:`scenes.outputs.atomic_dir`); inside
:func:`scenes.outputs.all_or_nothing` it is committed with the rig JSON.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from calibrate.fit import board_points
from omnistereo.calibration.report import (
    CALIB_CSS,
    _draw_view,
    _short,
    camera_figures,
    camera_figures_html,
    close_pictures,
    linked,
    mask_data,
    projection_sigma,
    rejected_html,
    reprojected,
    residual_figures,
    residual_stats,
    swatch,
    views_table,
    write_pictures,
)
from omnistereo.html import document, esc, fmt, header, img, pyplot, table

#: the file that holds the page's numbers and marks DIR as this command's result
DATA_FILE = "rig_calibration_report.json"
#: the sections before the per-camera ones, in order: (id, title)
SECTIONS = (
    ("summary", "Summary"),
    ("uncertainty", "Rig uncertainty"),
    ("layout", "Layout"),
)
INTRINSICS = ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def camera_sections(names) -> list:
    """The per-camera sections, (id, title), in ``--camera`` order."""
    return [(f"cam{j}", f"Camera {n}") for j, n in enumerate(names)]


def _pose(T, std):
    """One camera's pose relative to the first (``T_c1->cj``) with its 1-sigma."""
    rvec = cv2.Rodrigues(T[:3, :3])[0].ravel()
    t = T[:3, 3]
    return {
        "translation_m": {"value": [float(x) for x in t], "std": std["translation_m"]},
        "baseline_m": {"value": float(np.linalg.norm(t)), "std": std["baseline_m"]},
        "rotation_deg": {
            "value": [float(math.degrees(x)) for x in rvec],
            "std": std["rotation_deg"],
        },
        "angle_deg": float(math.degrees(np.linalg.norm(rvec))),
        "centre_in_first_m": [float(x) for x in -T[:3, :3].T @ t],
    }


def _joint(rc, j, image_names):
    """Camera ``j``'s calibration at the joint fit's state: its joint camera (already in
    ``rc.calibrations``) and each used view's joint board pose ``T_c1->cj T_b->c1``."""
    cal = rc.calibrations[j]
    ks = [image_names.index(v["image"]) for v in cal.views]
    poses = []
    for k in ks:
        T = rc.relative[j] @ rc.boards[k]
        poses.append((cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3].copy()))
    return replace(cal, poses=poses), ks


def report_data(rc, gray_sets, image_names, rows, cols, square, world_board=None):
    """The page's numbers and pictures: (data dict, {file name: BGR image or figure});
    ``gray_sets[j]`` camera j's images in the order of ``image_names[j]``."""
    shared = set(rc.shared_views)
    cams, pictures = [], {}
    for j, (name, own) in enumerate(zip(rc.names, rc.calibrations, strict=True)):
        cal, ks = _joint(rc, j, image_names[j])
        pairs = reprojected(cal, rows, cols, square)
        res, med, mag_view, mag_field = residual_stats(pairs)
        gray = gray_sets[j]
        mean = np.mean(np.stack([g.astype(np.float32) for g in gray]), axis=0)
        grid = projection_sigma(cal) if cal.cov is not None else None
        figs, sd = residual_figures(res, grid, cal.camera.size)
        for fname, fig in figs.items():
            pictures[f"cam{j}/{fname}"] = fig
        views = []
        for i, (v, k, (o, p)) in enumerate(zip(own.views, ks, pairs, strict=True)):
            pictures[f"cam{j}/views/{i:02d}.png"] = _draw_view(gray[k], o, p, mag_view)
            d2 = np.sum((o - p) ** 2, axis=1)
            ok = np.isfinite(d2)
            views.append(
                {
                    "image": v["image"],
                    "view": k,
                    "shared": k in shared,
                    "rms_px": float(math.sqrt(d2[ok].sum() / max(1, ok.sum()))),
                    "own_rms_px": v["rms_px"],
                    "corners": int(ok.sum()),
                    "max_px": float(np.sqrt(d2[ok].max())) if ok.any() else None,
                    "picture": f"cam{j}/views/{i:02d}.png",
                }
            )
        pics, extra = camera_figures(
            f"cam{j}/", cal, pairs, views, mean, mag_field, rows, cols, square
        )
        pictures.update(pics)
        sig = grid[2] if grid is not None else np.full(1, np.nan)
        n = sum(v["corners"] for v in views)
        ss = sum(v["rms_px"] ** 2 * v["corners"] for v in views)
        c = cal.camera
        si = rc.std[j]["intrinsics"]
        cams.append(
            {
                "name": name,
                "model": cal.model,
                "image_size": list(c.size),
                "rms_px": float(math.sqrt(ss / max(1, n))),
                "own_rms_px": own.rms_px,
                "intrinsics": {
                    k: {"value": float(getattr(c, k)), "std": si.get(k)} for k in INTRINSICS
                },
                "pose": None if j == 0 else _pose(rc.relative[j], rc.std[j]),
                "views": views,
                "views_rejected": own.rejected,
                "warnings": own.warnings,
                "residual_sigma_px": sd,
                "residual_median_px": med,
                "magnification": mag_field,
                "magnification_views": mag_view,
                "views_worst_first": sorted(range(len(views)), key=lambda k: -views[k]["rms_px"]),
                "view_colours": extra["colours"],
                "radius_bins": extra["radius_bins"],
                "density": extra["density"],
                "mask": mask_data(c.mask),
                "projection_sigma_px": None
                if grid is None
                else {
                    "step_px": float(grid[0][1] - grid[0][0]),
                    "min": float(np.nanmin(sig)) if np.isfinite(sig).any() else None,
                    "median": float(np.nanmedian(sig)) if np.isfinite(sig).any() else None,
                    "max": float(np.nanmax(sig)) if np.isfinite(sig).any() else None,
                },
            }
        )
    boards = [  # board -> camera 1 -> world
        {"view": k, "board_to_world": (rc.cam2world[0] @ rc.boards[k]).tolist()}
        for k in rc.shared_views
    ]
    data = {
        "kind": "rig-calibration-report",
        "world": "camera 1" if world_board is None else f"board of view {world_board}",
        "rms_px": rc.rms_px,
        "views": len(image_names[0]),
        "views_per_camera": [len(c.views) for c in rc.calibrations],
        "shared_views": list(rc.shared_views),
        "warnings": list(rc.warnings or []),
        "cameras": cams,
        "cam2world": [np.asarray(T).tolist() for T in rc.cam2world],
        "boards": boards,
    }
    pictures["layout.png"] = _layout(data, rows, cols, square)
    return data, pictures


def _layout(data, rows, cols, square):
    """A plan (world x-y) and a 3-D view of the cameras (their axes drawn) and the boards of
    the shared views (their corner grid's outline, labelled with the view index)."""
    plt = pyplot()
    obj = board_points(rows, cols, square)
    outline = obj[[0, cols - 1, rows * cols - 1, (rows - 1) * cols, 0]]
    cams = [np.asarray(T) for T in data["cam2world"]]
    pos = np.array([T[:3, 3] for T in cams])
    quads = []
    for b in data["boards"]:
        T = np.asarray(b["board_to_world"])
        quads.append((b["view"], outline @ T[:3, :3].T + T[:3, 3]))
    pts = np.concatenate([pos, *[q for _, q in quads]]) if quads else pos
    span = float(np.max(np.ptp(pts, axis=0))) if len(pts) > 1 else 1.0
    axis_len = 0.12 * max(span, 1e-3)
    fig = plt.figure(figsize=(11.0, 5.0), dpi=100)
    ax2 = fig.add_subplot(1, 2, 1)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    colours = ("tab:red", "tab:green", "tab:blue")
    for k, q in quads:
        ax2.plot(q[:, 0], q[:, 1], "-", color="0.45", lw=1)
        ax3.plot(q[:, 0], q[:, 1], q[:, 2], "-", color="0.45", lw=1)
        m = q[:4].mean(axis=0)
        ax2.text(m[0], m[1], str(k), fontsize=8, color="0.3", ha="center", va="center")
        ax3.text(m[0], m[1], m[2], str(k), fontsize=8, color="0.3")
    for cam, T in zip(data["cameras"], cams, strict=True):
        p = T[:3, 3]
        for a, col in enumerate(colours):
            e = p + axis_len * T[:3, a]
            ax2.plot([p[0], e[0]], [p[1], e[1]], "-", color=col, lw=1.5)
            ax3.plot([p[0], e[0]], [p[1], e[1]], [p[2], e[2]], "-", color=col, lw=1.5)
        ax2.plot(p[0], p[1], "ko", ms=5)
        ax3.scatter([p[0]], [p[1]], [p[2]], color="k", s=16)
        ax2.annotate(cam["name"], (p[0], p[1]), textcoords="offset points", xytext=(5, 5))
        ax3.text(p[0], p[1], p[2], " " + cam["name"], fontsize=9)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("world x (m)")
    ax2.set_ylabel("world y (m)")
    ax2.set_title("plan (world x-y)", fontsize=10)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3)
    ax3.set_xlim(mid[0] - half, mid[0] + half)
    ax3.set_ylim(mid[1] - half, mid[1] + half)
    ax3.set_zlim(mid[2] - half, mid[2] + half)
    ax3.set_box_aspect((1, 1, 1))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("3-D", fontsize=10)
    fig.tight_layout()
    return fig


def _pm(value, std, digits=6, sd_digits=2):
    return f"{fmt(value, digits)} &plusmn; {fmt(std, sd_digits)}" if std is not None else "-"


def _vec_pm(v, digits=5):
    return ", ".join(_pm(x, s, digits) for x, s in zip(v["value"], v["std"], strict=True))


def _camera_section(j, cam) -> str:
    rej = cam["views_rejected"]
    figs = camera_figures_html(f"cam{j}/", cam, cam["magnification"])
    warn = "".join(f"<li>{esc(w)}</li>" for w in cam["warnings"])
    return (
        f"<p class='note'>Model <b>{esc(cam['model'])}</b>, image {cam['image_size'][0]} x "
        f"{cam['image_size'][1]} px, {len(cam['views'])} views used, {len(rej)} not used; "
        f"joint-fit rms over this camera's corners <b>{fmt(cam['rms_px'])} px</b> (its own "
        f"fit before the joint adjustment: {fmt(cam['own_rms_px'])} px).</p>"
        + (
            f"<p class='note'>Its own fit's warnings:</p><ul class='note'>{warn}</ul>"
            if warn
            else ""
        )
        + "<h3>Views, worst first</h3>"
        + img(
            f"cam{j}/rms.png",
            f"{cam['name']} per-view rms",
            "Per-view rms of the joint fit, worst first, in the views' colours (dashed: the "
            "median).",
        )
        + views_table(
            cam["views"],
            cam["views_worst_first"],
            cam["view_colours"],
            ["rig view", "shared", "own fit rms (px)"],
            lambda v: [str(v["view"]), fmt(v["shared"]), fmt(v["own_rms_px"])],
        )
        + "<p class='note'>view: the index in this camera's figures (legend colour); rig view: "
        "the synchronized view's index. rms and max: the joint fit's residuals (the joint "
        "camera at the joint board pose); a view not shared by every camera still enters the "
        "joint fit (its board is posed through this camera).</p>"
        + rejected_html(rej)
        + "".join(
            f"<h3>{esc(title)}</h3>" + body
            for title, body in (
                ("Residuals", figs["residuals"]),
                ("Residual against radius", figs["radius"]),
                ("Coverage", figs["coverage"]),
                ("Rim and dead disc", figs["mask"]),
                ("Board poses (this camera's frame)", figs["poses"]),
            )
        )
        + _uncertainty_html(j, cam)
        + "<h3>Each view</h3><div class='cam'>"
        + "".join(
            linked(
                v["picture"],
                f"{cam['name']} {v['image']}",
                f"{swatch(cam['view_colours'][i])}{i}: {esc(_short(v['image']))}: rms "
                f"{fmt(v['rms_px'])} px (joint fit); detected corners green, reprojected red, "
                f"residuals yellow x{fmt(cam['magnification_views'], 3)}; click for full size",
                "omni",
            )
            for i, v in enumerate(cam["views"])
        )
        + "</div>"
    )


def _uncertainty_html(j, cam) -> str:
    ps = cam.get("projection_sigma_px")
    if not ps:
        return ""
    return "<h3>Projection uncertainty</h3>" + img(
        f"cam{j}/uncertainty.png",
        f"{cam['name']} projection uncertainty",
        "1-sigma of the pixel a fixed ray projects to (worst direction) from this camera's own "
        "fit's covariance (the joint adjustment's 1-sigma of each intrinsic is in the table "
        f"above), log colour scale, {fmt(ps['step_px'], 2)} px cells, inside the valid region "
        f"only: min {fmt(ps['min'], 3)} px, median {fmt(ps['median'], 3)} px, max "
        f"{fmt(ps['max'], 3)} px.",
        "pano",
    )


def render_html(data) -> str:
    """index.html from :func:`report_data`'s numbers."""
    cams = data["cameras"]
    names = [c["name"] for c in cams]
    warn = data["warnings"]
    warn_html = (
        "<div class='warn'><b>Warnings</b><ul>"
        + "".join(f"<li>{esc(w)}</li>" for w in warn)
        + "</ul></div>"
        if warn
        else "<p class='note'>Warnings: none</p>"
    )
    sections = {
        "summary": warn_html
        + f"<p class='note'>{len(cams)} cameras ({esc(', '.join(names))}), {data['views']} "
        f"synchronized views each; <b>{len(data['shared_views'])} shared</b> (the board "
        f"found by every camera: views {esc(', '.join(map(str, data['shared_views'])))}); "
        f"joint reprojection rms <b>{fmt(data['rms_px'])} px</b> over every camera's used "
        f"corners. World frame: {esc(data['world'])}.</p>"
        + table(
            ["camera", "model", "views used", "not used", "joint rms (px)"],
            [
                [
                    esc(c["name"]),
                    esc(c["model"]),
                    str(n),
                    str(len(c["views_rejected"])),
                    fmt(c["rms_px"]),
                ]
                for c, n in zip(cams, data["views_per_camera"], strict=True)
            ],
        ),
        "uncertainty": "<h3>Intrinsics (joint fit) &plusmn; 1 sigma</h3>"
        + table(
            ["parameter", *names],
            [
                [esc(k)]
                + [_pm(c["intrinsics"][k]["value"], c["intrinsics"][k]["std"], 7) for c in cams]
                for k in INTRINSICS
            ],
        )
        + "<p class='note'>1 sigma from sigma<sup>2</sup> (J<sup>T</sup>J)<sup>+</sup> of the "
        "joint adjustment (all cameras' intrinsics, the relative poses and the boards): noise, "
        "not detection bias. A parameter the model does not fit shows -.</p>"
        + f"<h3>Poses relative to {esc(names[0])} (T {esc(names[0])} &rarr; camera)</h3>"
        + table(
            [
                "camera",
                "baseline |t| (m)",
                "t (m)",
                "rotation vector (deg)",
                "angle (deg)",
                f"centre in {names[0]}'s frame (m)",
            ],
            [
                [
                    esc(c["name"]),
                    _pm(c["pose"]["baseline_m"]["value"], c["pose"]["baseline_m"]["std"]),
                    _vec_pm(c["pose"]["translation_m"]),
                    _vec_pm(c["pose"]["rotation_deg"]),
                    fmt(c["pose"]["angle_deg"], 5),
                    ", ".join(fmt(x, 5) for x in c["pose"]["centre_in_first_m"]),
                ]
                for c in cams[1:]
            ],
        )
        + "<p class='note'>t and the rotation vector are those of the transform from the first "
        "camera's frame to this camera's, each component &plusmn; 1 sigma; the baseline's sigma "
        "is along t.</p>",
        "layout": img(
            "layout.png",
            "rig layout",
            "The cameras (axes x red, y green, z blue) and the boards of the shared views "
            "(outline of the corner grid, labelled with the view index) in the world frame: "
            "plan and 3-D.",
            "pano",
        ),
    }
    order = list(SECTIONS) + camera_sections(names)
    for j, c in enumerate(cams):
        sections[f"cam{j}"] = _camera_section(j, c)
    banner = header(
        "Rig calibration report",
        f"omnistereo calibrate-rig: {len(cams)} cameras, {len(data['shared_views'])} "
        f"shared views, joint rms {fmt(data['rms_px'])} px"
        + (f", <b>{len(warn)} warning{'s' if len(warn) != 1 else ''}</b>" if warn else ""),
    )
    return document("Rig calibration report", banner, order, sections, css=CALIB_CSS)


def write_report(dest, rc, gray_sets, image_names, rows, cols, square, world_board=None):
    """The report in directory ``dest`` (atomic: whole or not at all; inside
    :func:`scenes.outputs.all_or_nothing` it is committed with the rig JSON). Returns its
    data."""
    from scenes.outputs import atomic_dir, json_bytes, write_bytes

    data, pictures = report_data(rc, gray_sets, image_names, rows, cols, square, world_board)
    try:
        with atomic_dir(dest, kind="rig-calibration-report") as tmp:
            for j in range(len(data["cameras"])):
                (tmp / f"cam{j}" / "views").mkdir(parents=True)
            write_pictures(tmp, pictures)
            write_bytes(tmp / "index.html", render_html(data).encode())
            write_bytes(tmp / DATA_FILE, json_bytes(data))
    finally:
        close_pictures(pictures)
    return data
