"""``design``: from a room to a rig, by one of the optimizers, with the numbers a designer reads."""

from __future__ import annotations

import math

import numpy as np

from optimize.error_model import CameraArrays, point_errors
from optimize.regular import design_regular
from scenes.errors import InputError
from scenes.rig import CameraEntry, Rig

REGULAR_METHODS = ("bisection", "analytic")
#: default spacing of measurement samples used to report 3D coverage, metres
DEFAULT_MEASUREMENT_STEP = 0.25


def rig_arrays(rig: Rig) -> CameraArrays:
    """All cameras of a rig as :class:`CameraArrays` with leading shape (N,)."""
    return CameraArrays.from_cameras(rig.omni_cameras(), rig.cam2worlds())


def coverage_3d(rig: Rig, room) -> dict:
    """How the rig does over the whole measurement box, not just the plane it was designed in.

    Returns the fraction of box samples inside both views, and E_w (metres per pixel) over
    the samples that are.
    """
    step = room.measurement.step or DEFAULT_MEASUREMENT_STEP
    P = room.measurement.box.grid(step)
    cams = rig_arrays(rig)
    E = point_errors(P, cams.take(0), cams.take(1))
    seen = np.isfinite(E)
    return {
        "step_m": step,
        "samples": len(P),
        "in_both_views": float(seen.mean()),
        "E_w_seen": float(E[seen].max()) if seen.any() else None,
    }


def design(room, method: str = "bisection") -> Rig:
    """Optimize a rig for ``room`` with ``method`` and return it in the rig file's form."""
    if method not in REGULAR_METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(REGULAR_METHODS)}")
    res = design_regular(room, method)
    cams = []
    for name, pos, axis, omni in res.cameras:
        cams.append(
            CameraEntry(
                name=name,
                position=tuple(float(x) for x in pos),
                axis=tuple(float(x) for x in axis),
                eccentricity=omni.eccentricity,
                perspective_fov_deg=float(room.camera.perspective_fov_deg),
                image_size=omni.image_size,
                phi_max_deg=math.degrees(omni.phi_max),
                mirror_rim_radius=omni.rim_radius,
            )
        )
    fr = res.frame
    rig = Rig(
        method=method,
        criterion={
            "name": "E_w",
            "value": res.E_w,
            "unit": "m/px",
            "over": "near edge W1W2 at the cameras' height",
            "normalized_value": res.E_w / fr.unit,
        },
        cameras=cams,
        regular={
            "unit_m": fr.unit,
            "xi_y": fr.xi_y,
            "D_y": fr.Dy,
            "D_x": res.Dx,
            "D_x_unclipped": res.Dx_unclipped,
            "notes": res.notes,
        },
        seconds=res.seconds,
    )
    rig.coverage_3d = coverage_3d(rig, room)
    return rig
