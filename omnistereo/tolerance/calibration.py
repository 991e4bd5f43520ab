"""Calibration **from renders** of built (misassembled) cameras: how much of the assembly
error a real calibration absorbs (``omnistereo tolerance --calibrate-renders K``).

For the ideal rig (trial 0: what calibrating from renders costs by itself, the detection and
the model's own error) and each of K rigs drawn from the spec (rng ``[seed, 4]``), for each
camera:

1. :data:`VIEWS` calibration views of a checkerboard (:data:`BOARD`) around the camera, placed
   in its nominal frame (two rings: near the axis and near the rim, 0.9-1.2 m away, tilted
   at random, seeded) and rendered physically through the built camera (the non-central
   sensor: the pinhole off the focus, the tilted camera, the manufactured mirror, ...);
2. ``calibrate`` on those images (:func:`calibrate.intrinsics.calibrate`, ``mei-radtan``:
   rim, corners, the central model's intrinsics);
3. the calibrated model's frame in the nominal camera frame from the same detected corners
   and the boards' known places (:func:`optimize.tolerance.fit_pose`: what an extrinsic /
   rig calibration against a known board gives), each detected corner matched to its board
   corner by the forward model's projection (nearest within :data:`MATCH_PX`);
4. the region's points imaged by the built cameras (forward model) and triangulated through
   the calibrated models: the 3D error beside the nominal model's (no calibration) and the
   ideal calibration's (:meth:`optimize.tolerance.Study.calibrated`: the central model fitted
   to perfect pixels of every region point, the bound of what calibration can absorb); and,
   to tell the intrinsics from the frame, through the calibrated intrinsics in the frame
   fitted to the region's exact pixels (what a rig calibration with boards all over the
   measurement region would approach).

The calibration images stay under ``DIR/calibration/<trial>/<camera>/``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from scenes.errors import InputError

#: calibration views per camera
VIEWS = 12
#: rings of board directions: from RING_LO rad off the axis to RING_RIM rad inside phi_max
RINGS = 3
RING_LO = 0.55
RING_RIM = 0.15
#: board distances from the viewpoint, metres (uniform)
DISTANCE_M = (0.9, 1.8)
#: (rows, cols, square m) of the calibration board (inner corners)
BOARD = (7, 10, 0.08)
#: a detected corner is its board corner if the forward model puts that within this, px
MATCH_PX = 2.0
#: calibration model
MODEL = "mei-radtan"


def board_poses(entry, seed: int) -> list:
    """:data:`VIEWS` boards around camera ``entry`` (world frame; seeded): alternately near
    the axis (0.55 rad) and 0.45 rad inside the mirror's phi_max, all around it."""
    from scenes.targets import Checkerboard

    cam, T = entry.camera(), entry.cam2world()
    rows, cols, sq = BOARD
    rng = np.random.default_rng([seed, 5])
    out = []
    rings = np.linspace(RING_LO, cam.phi_max - RING_RIM, RINGS)
    for k in range(VIEWS):
        phi = rings[k % RINGS]
        az = 2 * math.pi * k / VIEWS + rng.uniform(-0.1, 0.1)
        d_cam = np.array(
            [math.sin(phi) * math.cos(az), math.sin(phi) * math.sin(az), math.cos(phi)]
        )
        d = T[:3, :3] @ d_cam
        out.append(
            Checkerboard(
                f"calib{k:02d}",
                rows,
                cols,
                sq,
                tuple(T[:3, 3] + d * rng.uniform(*DISTANCE_M)),
                tuple(-d + rng.normal(0, 0.2, 3)),
                tuple(rng.normal(0, 1, 3)),
            )
        )
    return out


def calibrate_camera(entry, nominal, T, spp: int, seed: int, work: Path | None = None):
    """Render :data:`VIEWS` views through the built camera ``entry`` (a rig entry with its
    ``assembly``), calibrate them and place the calibrated model in the nominal frame.

    Returns ``((MeiCamera, R, t), info)``: the model and its frame (``X_nominal = R X_model +
    t``) and the numbers (views used, rms px, corners matched, pose rms px)."""
    from calibrate.intrinsics import calibrate
    from optimize.tolerance import fit_pose, model_px
    from render.engine import render_camera, to_png8
    from scenes.camera import rotate
    from scenes.outputs import write_png

    boards = board_poses(entry, seed)
    built = entry.built_camera()
    images, names = [], []
    for k, b in enumerate(boards):
        img = to_png8(render_camera(entry, [b], mode="analytic", spp=spp, seed=seed + k).image)
        images.append(img)
        names.append(f"{b.name}.png")
        if work is not None:
            write_png(work / names[-1], img)
    rows, cols, sq = BOARD
    cal = calibrate(images, rows, cols, sq, model=MODEL, names=names)
    by_name = {b.name + ".png": b for b in boards}
    Y, uv = [], []
    for v in cal.views:
        b = by_name[v["image"]]
        Pc = rotate(T[:3, :3].T, b.corners_world() - T[:3, 3])
        truth, seen = built.project(Pc)
        det = np.array([[np.nan, np.nan] if c is None else c for c in v["corners"]], float)
        good = np.isfinite(det).all(axis=1)
        if not good.any() or not seen.any():
            continue
        d = np.linalg.norm(det[good, None, :] - truth[None, seen, :], axis=2)
        j = d.argmin(axis=1)
        near = d[np.arange(len(j)), j] <= MATCH_PX
        Y.append(Pc[seen][j[near]])
        uv.append(det[good][near])
    if not Y:
        raise InputError(f"camera {entry.name!r}: no calibration corner matched its board")
    Y, uv = np.vstack(Y), np.vstack(uv)
    R, t = fit_pose(cal.camera, Y, uv)
    res = np.linalg.norm(model_px(cal.camera, R, t, Y) - uv, axis=1)
    info = {
        "views_used": len(cal.views),
        "views_rejected": len(cal.rejected),
        "rms_px": cal.rms_px,
        "xi": cal.camera.xi,
        "corners_matched": len(Y),
        "pose_rms_px": float(np.sqrt(np.mean(res**2))),
        "frame_offset_mm": [1e3 * float(x) for x in t],
    }
    return (cal.camera, R, t), info


def calibrate_renders(rig, P, spec, trials: int, seed: int, spp: int, work: Path) -> dict:
    """The study (see the module docstring); ``work``: where the calibration images go."""
    from optimize import tolerance as tl
    from scenes.camera import AssemblyErrors, BuiltCamera

    st = tl.Study(rig, P)
    rng = np.random.default_rng([seed, 4])
    out = []
    for trial in range(trials + 1):
        built = st.draw(spec, rng)[1] if trial else {}  # trial 0: the ideal rig (the floor)
        drawn = tl.with_errors(rig, built)
        fits, region_fits, infos = {}, {}, {}
        for k, entry in enumerate(drawn.cameras):
            d = work / "calibration" / f"{trial:04d}" / entry.name
            d.mkdir(parents=True)
            fits[k], infos[entry.name] = calibrate_camera(
                entry, st.cams[k], st.T[k], spp, seed + 100 * trial + 10 * k, d
            )
            # the calibrated model on the region's exact pixels (what it is used for): in the
            # frame from the boards, and in the frame that fits the region best
            Pc = st._to_cam(st.P, st.T[k])
            uvb, seen = BuiltCamera(st.cams[k], built.get(k, AssemblyErrors())).project(Pc)
            mei = fits[k][0]
            region_fits[k] = (mei, *tl.fit_pose(mei, Pc[seen], uvb[seen]))
            for key, f in (("region_px", fits[k]), ("region_px_frame_fitted", region_fits[k])):
                px = np.linalg.norm(tl.model_px(*f, Pc[seen]) - uvb[seen], axis=1)
                infos[entry.name][key] = {"mean": float(px.mean()), "max": float(px.max())}
        nominal = np.linalg.norm(st.triangulate(built) - st.P, axis=1)
        ideal = np.linalg.norm(st.calibrated(built) - st.P, axis=1)
        rendered = np.linalg.norm(st.triangulate_models(built, fits) - st.P, axis=1)
        framed = np.linalg.norm(st.triangulate_models(built, region_fits) - st.P, axis=1)
        out.append(
            {
                "trial": trial,
                "assembly": {
                    e.name: built.get(k, AssemblyErrors()).to_dict()
                    for k, e in enumerate(rig.cameras)
                },
                "cameras": infos,
                "nominal_model_mm": tl.mm_stats(nominal),
                "ideal_calibration_mm": tl.mm_stats(ideal),
                "calibrated_from_renders_mm": tl.mm_stats(rendered),
                "intrinsics_from_renders_frame_fitted_mm": tl.mm_stats(framed),
            }
        )
    floor = out[0]["calibrated_from_renders_mm"]
    return {
        "trials": trials,
        "ideal_rig_calibrated_mm": floor,
        "seed": seed,
        "spp": spp,
        "views_per_camera": VIEWS,
        "board": {"rows": BOARD[0], "cols": BOARD[1], "square_m": BOARD[2]},
        "model": MODEL,
        "points": len(st.P),
        "per_trial": out,
    }
