"""A real camera's frame: a designed (hyperbolic) camera as a calibrated camera would describe
it — Mei's unified model on a rectangular sensor, the mirror circle off-centre and possibly cut
by the frame's edges, with radial-tangential lens distortion (the spec's ``[frame]`` table).

The designed camera and its Mei form see the same rays: ``xi = 2 eps / (1 + eps^2)`` (the
mirror), the focal length chosen so that the rim ray (``phi_max``) lands ``rim_px`` from the
circle's centre *after* the radial distortion, the circle's centre the principal point. The
camera body's blind cone (``scenes.rig.Body``) becomes the mask's ``dead_radius`` (the dark
disc). Everything downstream — the render (``omni_mei``), the labels, the valid mask, the
OpenCV and Kalibr files — goes through that one :class:`scenes.camera.MeiCamera`.

A fixed rig's cameras keep their frame for the whole dataset (a real rig does not change
between samples): it is drawn from a stream of the dataset seed and the camera's place in the
rig; a random rig's from the sample's own stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.camera import MeiCamera, OmniCamera, xi_from_eccentricity
from scenes.errors import InputError
from scenes.rig import CameraEntry

#: entropy word of the fixed rigs' frame stream (sample indices stay below 10^7)
FRAME_ENTROPY = 1 << 40
#: the stream of a random rig's frames within a sample: ``SeedSequence([seed, i])``'s child 7
#: (children 0-6 are the sample's other streams, see :func:`omnistereo.dataset.scene`)
FRAME_CHILD = 7
#: least slope of the radial distortion ``d(r g(r))/dr`` allowed up to the rim (else the image
#: folds over: two rays on one pixel)
MIN_RADIAL_SLOPE = 0.2


@dataclass(frozen=True)
class Circle:
    """Where a camera's mirror lies in its image: frame ``width x height`` px, the circle's
    centre (image convention, pixel centres at integers) and radius, px."""

    width: int
    height: int
    cx: float
    cy: float
    radius: float

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def radius_map(self) -> np.ndarray:
        """(H, W) distance of each pixel centre from the circle's centre, px."""
        return _radius_map(self)

    def inside(self) -> np.ndarray:
        """(H, W) bool: pixel centres inside the rim circle (boundary included)."""
        return _inside(self)


def _cached(fn):
    from functools import lru_cache

    f = lru_cache(maxsize=8)(fn)

    def get(c: Circle) -> np.ndarray:
        a = f(c)
        a.flags.writeable = False
        return a

    return get


@_cached
def _radius_map(c: Circle) -> np.ndarray:
    y, x = np.mgrid[0 : c.height, 0 : c.width]
    return np.hypot(x - c.cx, y - c.cy)


@_cached
def _inside(c: Circle) -> np.ndarray:
    if c.width == c.height and c.cx == c.cy == (c.width - 1) / 2.0 and c.radius == c.width / 2:
        from scenes.camera import rim_mask

        return rim_mask(c.width)  # the designed camera's own rule, bit for bit
    return _radius_map(c) <= c.radius


def circle_of(cam) -> Circle:
    """The mirror circle of a camera: a designed camera's inscribed circle of its square
    image, a calibrated camera's mask circle (no mask: the frame's circumscribed circle about
    the principal point)."""
    if isinstance(cam, MeiCamera):
        if cam.mask is not None:
            (cx, cy), r = cam.mask.center, cam.mask.radius
        else:
            cx, cy = cam.cx, cam.cy
            r = max(math.hypot(x - cx, y - cy) for x in (-0.5, cam.width - 0.5)
                    for y in (-0.5, cam.height - 0.5))  # fmt: skip
        return Circle(cam.width, cam.height, float(cx), float(cy), float(r))
    W = int(cam.image_size)
    c = (W - 1) / 2.0
    return Circle(W, W, c, c, W / 2.0)


def _radial(m, k1, k2):
    """``m g(m)``, the radially distorted normalized radius."""
    m2 = m * m
    return m * (1.0 + k1 * m2 + k2 * m2 * m2)


def _m_of_phi(phi, xi):
    """Undistorted normalized radius of a ray at ``phi`` from the axis (Mei's lift)."""
    return math.sin(phi) / (math.cos(phi) + xi)


def rim_m(cam: OmniCamera) -> float:
    """Undistorted normalized radius of a designed camera's rim ray."""
    return _m_of_phi(cam.phi_max, float(xi_from_eccentricity(cam.eccentricity)))


def check_distortion(m_rim: float, k1: float, k2: float, what: str = "frame") -> None:
    """Refuse a radial distortion that folds (or nearly folds) the image inside the rim."""
    for m in np.linspace(0.0, m_rim, 65):
        m2 = m * m
        if 1.0 + 3.0 * k1 * m2 + 5.0 * k2 * m2 * m2 < MIN_RADIAL_SLOPE:
            raise InputError(
                f"{what}: the distortion k1 = {k1:g}, k2 = {k2:g} folds the image inside the "
                f"mirror's rim (normalized radius {m_rim:.3f}): use a smaller |k1|, |k2|"
            )


def draw_frame(rng, fr) -> dict:
    """One camera's frame parameters from the spec's ``[frame]`` table (ranges sampled)."""
    from omnistereo.dataset.draw import _u

    return {
        "rim_px": _u(rng, fr.rim_px),
        "offset_px": [_u(rng, fr.offset_px[0]), _u(rng, fr.offset_px[1])],
        "k1": _u(rng, fr.k1),
        "k2": _u(rng, fr.k2),
        "p1": _u(rng, fr.p1),
        "p2": _u(rng, fr.p2),
    }


def real_frame_entry(entry: CameraEntry, width: int, height: int, p: dict) -> CameraEntry:
    """The designed camera ``entry`` on a real frame (:func:`draw_frame`'s ``p``): a Mei
    camera entry of the same pose and rays, its mask the mirror circle and the body's disc."""
    cam = entry.camera()
    if not isinstance(cam, OmniCamera):
        raise InputError(f"camera {entry.name!r}: [frame] applies to designed cameras")
    if entry.body is not None and entry.body.struts:  # a circle mask cannot hold them
        raise InputError(f"camera {entry.name!r}: [frame] does not take body.struts")
    xi = float(xi_from_eccentricity(cam.eccentricity))
    k1, k2, p1, p2 = (float(p[k]) for k in ("k1", "k2", "p1", "p2"))
    m_r = rim_m(cam)
    check_distortion(m_r, k1, k2, f"camera {entry.name!r} [frame]")
    R = float(p["rim_px"])
    gamma = R / _radial(m_r, k1, k2)
    cx = (width - 1) / 2.0 + float(p["offset_px"][0])
    cy = (height - 1) / 2.0 + float(p["offset_px"][1])
    dead = 0.0
    if entry.body is not None:
        dead = gamma * _radial(_m_of_phi(entry.blind_phi(), xi), k1, k2)
    d = {
        "name": entry.name,
        "position": entry.position,
        "axis": entry.axis,
        "model": "mei",
        "xi": xi,
        "fx": gamma,
        "fy": gamma,
        "skew": 0.0,
        "cx": cx,
        "cy": cy,
        "k1": k1,
        "k2": k2,
        "p1": p1,
        "p2": p2,
        "width": int(width),
        "height": int(height),
        "mask": {"center": [cx, cy], "radius": R, "dead_radius": dead},
    }
    if entry.rotation is not None:
        d["rotation"] = entry.rotation
    return CameraEntry(**d)


def calibrated_entry(entry: CameraEntry, camera: dict) -> CameraEntry:
    """The designed camera ``entry``'s pose with a given calibrated camera (Mei dict, e.g. a
    ``calibrate`` result's ``camera``): what that real camera would see from there."""
    d = {"name": entry.name, "position": entry.position, "axis": entry.axis, **camera}
    if entry.rotation is not None:
        d["rotation"] = entry.rotation
    return CameraEntry(**d)


def hardware_label(entry: CameraEntry) -> dict:
    """What a real-frame camera is made of (the designed mirror and its body), for labels."""
    cam = entry.camera()
    out = {
        "eccentricity": float(cam.eccentricity),
        "perspective_fov_deg": float(cam.perspective_fov_deg),
        "phi_max_deg": math.degrees(cam.phi_max),
        "mirror_rim_radius": float(cam.rim_radius),
    }
    if entry.body is not None:
        out["body"] = entry.body.model_dump(mode="json")
        out["blind_phi_deg"] = math.degrees(entry.blind_phi())
    return out
