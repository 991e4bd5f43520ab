r"""The catadioptric omni-camera: a hyperboloidal mirror watched by a pinhole at its outer focus.

This is the one camera model of omnistereo; every stage (optimizer, renderer, detector,
triangulation, calibration) goes through it.

Frames
------
**Camera frame** (paper Fig. 3). Origin at the mirror's inner focus ``O``, the single
effective viewpoint. ``+z`` is the optical axis, pointing from ``O`` toward the pinhole and
the scene. The mirror is the sheet

.. math:: \frac{(z-c)^2}{a^2} - \frac{x^2+y^2}{b^2} = 1,\quad z < c,\quad c=\sqrt{a^2+b^2},
          \quad \varepsilon = c/a > 1

and the pinhole sits at ``(0, 0, 2c)`` looking down ``-z`` at it. ``phi`` is the angle between
a viewing ray (from ``O`` toward a scene point) and ``+z``; ``tau`` is the angle between the
reflected ray and the pinhole's axis.

**Image**. ``u`` along ``x_c``, ``v`` along ``y_c``; OpenCV's pixel-centre convention (integer
coordinates are pixel centres, a ``W``-pixel image spans ``[-0.5, W-0.5]``); principal point
``((W-1)/2, (W-1)/2)``. The mirror rim fills the image's inscribed circle:
``f = (W/2) / tan(tau_max)``. The physical pinhole image is the mirror image of this one; the
renderer stores images in the model's orientation, so ``project`` is where a point appears.

**World pose**. ``cam2world`` is built from the optical axis ``a`` and world up ``U = (0,0,1)``
(``U = (0,1,0)`` when ``a`` is parallel to it): ``x_c = normalize(a x U)``,
``y_c = a x x_c``, ``z_c = a`` (x right, y down, z forward, as OpenCV).

Equivalence
-----------
The projection is Mei's unified model with :math:`\xi = 2\varepsilon/(1+\varepsilon^2)` and
:math:`\gamma = f(\varepsilon^2-1)/(\varepsilon^2+1)`, no distortion:

.. math:: u = \gamma\,\frac{x}{z + \xi\,\|P\|} + c_x,\qquad
          v = \gamma\,\frac{y}{z + \xi\,\|P\|} + c_y

which is what ``cv2.omnidir.projectPoints`` computes with the export of
:meth:`OmniCamera.opencv_omnidir`.

References
----------
S.-E. Shih and W.-H. Tsai, "Optimal design and placement of omni-cameras in binocular vision
systems for accurate 3D data measurement": eq. (1) mirror, eq. (2)-(3) projection, Theorem 1
eq. (4) eccentricity, eq. (10) resolution.

Package
-------
:mod:`~scenes.camera.frames` (poses and rotations), :mod:`~scenes.camera.mei` (Mei's unified
model, the calibrated camera), :mod:`~scenes.camera.hyperbolic` (the designed camera,
:class:`OmniCamera`), :mod:`~scenes.camera.built` (assembly errors, the non-central
:class:`BuiltCamera`). Every camera offers :class:`CameraModel`; every name is importable
from ``scenes.camera`` itself.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from scenes.camera.built import AssemblyErrors, BuiltCamera, built_camera, mirror_hit
from scenes.camera.frames import (
    axis_rotation,
    cam2world_from_axis,
    camera_to_world_dirs,
    rotate,
    rotation_from_vector_deg,
    world_to_camera,
    world_to_camera_dirs,
)
from scenes.camera.hyperbolic import (
    DEFAULT_RIM_RADIUS,
    OmniCamera,
    eccentricity_for_view,
    eccentricity_from_xi,
    focal_from_gamma,
    focal_from_tau,
    gamma_from_focal,
    phi_from_tau,
    rays_from_offsets,
    resolution,
    resolution_cos,
    rim_mask,
    tau_from_phi,
    xi_from_eccentricity,
)
from scenes.camera.mei import (
    MeiCamera,
    ValidMask,
    mei_distort,
    mei_distort_jacobian,
    mei_lift,
    mei_project,
    mei_project_jacobian,
    mei_ray_jacobian,
    mei_rays_from_pixels,
    mei_undistort,
)
from scenes.camera.ops import NumpyOps

__all__ = [
    "DEFAULT_RIM_RADIUS",
    "AssemblyErrors",
    "BuiltCamera",
    "CameraModel",
    "MeiCamera",
    "NumpyOps",
    "OmniCamera",
    "ValidMask",
    "axis_rotation",
    "built_camera",
    "cam2world_from_axis",
    "camera_from_dict",
    "camera_to_world_dirs",
    "eccentricity_for_view",
    "eccentricity_from_xi",
    "focal_from_gamma",
    "focal_from_tau",
    "gamma_from_focal",
    "mei_distort",
    "mei_distort_jacobian",
    "mei_lift",
    "mei_project",
    "mei_project_jacobian",
    "mei_ray_jacobian",
    "mei_rays_from_pixels",
    "mei_undistort",
    "mirror_hit",
    "phi_from_tau",
    "rays_from_offsets",
    "resolution",
    "resolution_cos",
    "rim_mask",
    "rotate",
    "rotation_from_vector_deg",
    "tau_from_phi",
    "world_to_camera",
    "world_to_camera_dirs",
    "xi_from_eccentricity",
]


@runtime_checkable
class CameraModel(Protocol):
    """What every camera of the model offers (:class:`OmniCamera`, :class:`MeiCamera`,
    :class:`BuiltCamera`): the stages call only these.

    Coordinates are in the camera frame (metres) and the image (pixels, OpenCV's pixel-centre
    convention); arrays are float64, one row per point.
    """

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``, pixels."""
        ...

    def project(self, P_cam) -> tuple[np.ndarray, np.ndarray]:
        """``(uv (n, 2), ok (n,))``: pixels of (n, 3) points, NaN rows where ``ok`` is False."""
        ...

    def unproject(self, uv) -> tuple[np.ndarray, ...]:
        """Rays of (n, 2) pixels: ``(rays (n, 3), ok (n,))`` for a central camera (unit rays
        from the viewpoint), ``(origins, rays, ok)`` for :class:`BuiltCamera` (non-central)."""
        ...

    def project_jacobian(self, P_cam) -> np.ndarray:
        """``d(u, v)/d(P_cam)``, (n, 2, 3), pixels per metre."""
        ...

    def in_view(self, P_cam) -> np.ndarray:
        """(n,) bool: the points the camera sees (before the image bounds)."""
        ...

    def valid_mask(self) -> np.ndarray:
        """(H, W) bool: the pixels the camera defines."""
        ...


def camera_from_dict(d: dict):
    """The camera of a rig entry / calibration dict: ``"model": "mei"`` -> :class:`MeiCamera`,
    otherwise the designed hyperbolic :class:`OmniCamera` (eccentricity, FOV, size)."""
    if d.get("model", "hyperbolic") == "mei":
        return MeiCamera.from_dict(d)
    return OmniCamera.from_fov(
        d["eccentricity"], d["perspective_fov_deg"], d["image_size"], d.get("mirror_rim_radius")
    )
