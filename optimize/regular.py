r"""The regular case of Sec. V: box-shaped measurement and placement regions.

The problem is reduced to the plane of the cameras and normalized so that the near edge
``W1 W2`` of the measurement box runs from ``(-1, 0)`` to ``(1, 0)``; the cameras sit at
``O1 = (-D_x, -D_y)`` and ``O2 = (D_x, -D_y)``, each axis the bisector of its view of ``W1 W2``
and each mirror designed by Theorem 1 for exactly that view (eqs. 27-28).

* ``D_y* = min(xi_y, 0.6)`` (Claim 2), ``xi_y`` the distance from ``W`` to the far side of the
  placement box;
* Algorithm 1: ``D_x*`` is the sign change of ``E_opt = E(O) - E(W2)`` on ``(0, upper)``, found
  by bisection; ``upper`` (eq. 50) is where ``phi_max`` has shrunk to ``tau_max`` and the
  mirror's eccentricity diverges;
* Algorithm 2: ``D_x'`` from the closed form of Theorem 3 (eqs. 62-63), clipped to ``upper``.

Paper typos corrected here: eq. (27) needs ``atan2`` (angles to ``W1``, ``W2`` in ``(0, pi)``);
Algorithm 1 prints ``D_y*`` as ``xi_y`` in its output; its step 5.3 is implemented as the sign
bisection it means.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from optimize.error_model import CameraArrays, point_errors
from scenes.camera import OmniCamera, eccentricity_for_view, focal_from_tau
from scenes.errors import InputError

#: the cap on D_y of Claim 2 / eq. (41): cot(60 deg), printed as 0.6 in the paper
DY_CAP = 0.6


# --------------------------------------------------------------------------- normalized 2D
def view_of_edge(Dx, Dy):
    """Axis angle ``alpha_1`` and half view ``phi_max`` of the left camera (eq. 27, with atan2).

    Parameters
    ----------
    Dx, Dy : float or array, normalized units

    Returns
    -------
    alpha1, phi_max : arrays, radians; the right camera's axis angle is ``pi - alpha1``
    """
    Dx = np.asarray(Dx, dtype=float)
    Dy = np.asarray(Dy, dtype=float)
    to_w1 = np.arctan2(Dy, Dx - 1.0)  # direction O1 -> W1 = (-1, 0)
    to_w2 = np.arctan2(Dy, Dx + 1.0)  # direction O1 -> W2 = (1, 0)
    return 0.5 * (to_w1 + to_w2), 0.5 * (to_w1 - to_w2)


def upper_bound(Dy, tau_max):
    """Largest ``D_x`` at which the edge still needs ``phi_max >= tau_max`` (eq. 50)."""
    Dy = np.asarray(Dy, dtype=float)
    return np.sqrt(1.0 - Dy * (Dy - 2.0 / math.tan(2.0 * tau_max)))


def normalized_cameras(Dx, Dy, tau_max, f):
    """The two cameras of configuration ``(D_x, D_y)`` as :class:`CameraArrays` in the plane z=0.

    Vectorized over ``Dx`` (shape ``(k,)``); ``eps`` is NaN where ``phi_max <= tau_max``
    (no mirror can do it) and every error there is ``+inf``.
    """
    Dx = np.atleast_1d(np.asarray(Dx, dtype=float))
    Dy = np.broadcast_to(np.asarray(Dy, dtype=float), Dx.shape)
    alpha1, phi_max = view_of_edge(Dx, Dy)
    eps = eccentricity_for_view(phi_max, tau_max, check=False)
    zeros = np.zeros_like(Dx)
    fk = np.full_like(Dx, f)
    left = CameraArrays(
        np.stack([-Dx, -Dy, zeros], -1),
        np.stack([np.cos(alpha1), np.sin(alpha1), zeros], -1),
        eps,
        fk,
        np.where(np.isfinite(eps), phi_max, -1.0),  # phi_max < 0: nothing is in view
    )
    right = CameraArrays(
        np.stack([Dx, -Dy, zeros], -1),
        np.stack([-np.cos(alpha1), np.sin(alpha1), zeros], -1),
        eps,
        fk,
        left.phi_max,
    )
    return left, right


_O = np.array([[0.0, 0.0, 0.0]])
_W2 = np.array([[1.0, 0.0, 0.0]])


def edge_points(n: int = 2001) -> np.ndarray:
    """``n`` points evenly along ``W1 W2`` in normalized units, (n, 3) with z = 0."""
    x = np.linspace(-1.0, 1.0, n)
    return np.stack([x, np.zeros_like(x), np.zeros_like(x)], -1)


def e_mid_bound(Dx, Dy, tau_max, f):
    """``E_mid = E(O)`` and ``E_bound = E(W2)`` (eq. 44), full Theorem 2, shape ``(k,)`` each."""
    left, right = normalized_cameras(Dx, Dy, tau_max, f)
    E = point_errors(np.vstack([_O, _W2]), left, right)
    return E[:, 0], E[:, 1]


def edge_worst_error(Dx, Dy, tau_max, f, n: int = 2001):
    """``E_w`` over ``n`` points of ``W1 W2`` (eq. 25 without Claim 1), shape ``(k,)``."""
    left, right = normalized_cameras(Dx, Dy, tau_max, f)
    return point_errors(edge_points(n), left, right).max(axis=-1)


def bisection_dx(Dy, tau_max, f, delta: float = 1e-12, max_iter: int = 200) -> float:
    """Algorithm 1: ``D_x*``, the root of ``E_opt = E_mid - E_bound`` on ``(0, upper)``.

    ``E_opt`` tends to a negative value times ``1/D_x`` as ``D_x -> 0`` (both errors blow up,
    ``E_bound`` faster) and the paper evaluates it at the ends of the bracket; the ends here are
    pulled in by a relative 1e-9 because both ends are degenerate (zero baseline; infinite
    eccentricity). Without a sign change the answer is the end where ``E_w`` is smaller (step 6).
    """
    up = float(upper_bound(Dy, tau_max))
    lo_x, hi_x = up * 1e-9, up * (1.0 - 1e-9)

    def e_opt(x):
        m, b = e_mid_bound(x, Dy, tau_max, f)
        return float(m[0] - b[0])

    lo, hi = e_opt(lo_x), e_opt(hi_x)
    if np.sign(lo) == np.sign(hi):
        # Step 6: no crossing; E_w = max(E_mid, E_bound) is monotone, take its better end
        ends = np.array([lo_x, hi_x])
        m, b = e_mid_bound(ends, Dy, tau_max, f)
        return float(ends[np.argmin(np.maximum(m, b))])
    for _ in range(max_iter):
        mid = 0.5 * (lo_x + hi_x)
        new = e_opt(mid)
        if new == 0.0:
            return mid
        if np.sign(new) == np.sign(lo):
            lo_x, lo = mid, new
        else:
            hi_x = mid
        if hi_x - lo_x < delta:
            break
    return 0.5 * (lo_x + hi_x)


def analytic_dx_unclipped(Dy):
    r"""Theorem 3: the real root ``D_x'`` of eq. (61), from eqs. (62)-(63).

    .. math::
        D_x' = \sqrt{\frac{-4D_y^4 - (C-2)D_y^2 - C^2 + C + 5}{3C}},\quad
        C = \sqrt[3]{Q/2 - 8D_y^6 - 48D_y^4 - 46.5D_y^2 - 5.5},

        Q = \sqrt{27(1+D_y^2)(128D_y^8 + 352D_y^6 + 288D_y^4 + 75D_y^2 + 23)}
    """
    Dy = np.asarray(Dy, dtype=float)
    y2 = Dy * Dy
    Q = np.sqrt(27.0 * (1.0 + y2) * (128 * y2**4 + 352 * y2**3 + 288 * y2**2 + 75 * y2 + 23))
    C = np.cbrt(0.5 * Q - 8 * y2**3 - 48 * y2**2 - 46.5 * y2 - 5.5)
    return np.sqrt((-4 * y2**2 - (C - 2.0) * y2 - C * C + C + 5.0) / (3.0 * C))


def analytic_dx(Dy, tau_max) -> float:
    """Algorithm 2: ``D_x' = min(Theorem 3 root, upper)``; the upper end pulled in as in Alg. 1."""
    up = float(upper_bound(Dy, tau_max))
    return float(min(analytic_dx_unclipped(Dy), up * (1.0 - 1e-9)))


# --------------------------------------------------------------------------- rooms
@dataclass(frozen=True)
class RegularFrame:
    """How the room's boxes map to the normalized 2D problem.

    ``unit`` metres per normalized unit (half the near edge), ``x0`` world x of the edge's
    middle, ``y_edge`` world y of the near face, ``z`` the cameras' height, ``xi_y`` the
    normalized distance to the placement box's far side, ``Dy`` the chosen ``D_y*``,
    ``dx_limit`` the largest ``D_x`` the placement box allows.
    """

    unit: float
    x0: float
    y_edge: float
    z: float
    xi_y: float
    Dy: float
    dx_limit: float

    def to_world(self, xy_norm) -> np.ndarray:
        """Normalized plane points (..., 2) -> world (..., 3), metres."""
        p = np.asarray(xy_norm, dtype=float)
        x = self.x0 + self.unit * p[..., 0]
        y = self.y_edge + self.unit * p[..., 1]
        return np.stack([x, y, np.full_like(x, self.z)], -1)


def regular_frame(room) -> RegularFrame:
    """Normalize a room whose regions are boxes, placement in front of the near face (-Y side).

    Raises
    ------
    InputError
        when the placement box is not entirely on the cameras' side of the measurement box's
        near face (``y_max(placement) <= y_min(measurement)``), or the boxes are degenerate.
    """
    m = room.measurement.box
    p = room.placement.box
    if m is None or p is None:
        raise InputError("the regular methods need box-shaped measurement and placement regions")
    (mx0, my0, mz0), (mx1, _my1, mz1) = m.min, m.max
    (px0, py0, pz0), (px1, py1, pz1) = p.min, p.max
    if py1 > my0:
        raise InputError(
            f"placement box (y up to {py1:g}) is not in front of the measurement box's near face "
            f"y = {my0:g}: the regular methods need it at y <= {my0:g} (use --method search)"
        )
    if mx1 <= mx0:
        raise InputError("the measurement box has zero width along x")
    unit = 0.5 * (mx1 - mx0)
    x0 = 0.5 * (mx0 + mx1)
    xi_y = (my0 - py0) / unit
    if xi_y <= 0:
        raise InputError("the placement box touches the near face only: no room in front of it")
    near = (my0 - py1) / unit
    Dy = min(xi_y, max(DY_CAP, near))
    # cameras at the placement height nearest the measurement box's mid-height
    z = float(np.clip(0.5 * (mz0 + mz1), pz0, pz1))
    dx_limit = min(x0 - px0, px1 - x0) / unit
    if dx_limit <= 0:
        raise InputError("the placement box does not straddle the measurement box's middle in x")
    return RegularFrame(unit, x0, my0, z, xi_y, Dy, dx_limit)


@dataclass
class RegularResult:
    method: str
    frame: RegularFrame
    Dx: float
    Dx_unclipped: float
    cameras: list  # [(name, position (3,), axis (3,), OmniCamera)]
    E_w: float  # metres per pixel, over W1W2
    seconds: float
    notes: list


def design_regular(room, method: str = "bisection") -> RegularResult:
    """Optimize a two-camera rig for a regular room by Algorithm 1 or 2 and map it to world."""
    t0 = time.perf_counter()
    cam = room.camera
    if cam.eccentricity is not None:
        raise InputError(
            "the regular methods design the mirror; a fixed eccentricity needs --method search"
        )
    frame = regular_frame(room)
    tau = math.radians(cam.perspective_fov_deg) / 2.0
    f = focal_from_tau(cam.image_size, tau)
    if not 1.0 - frame.Dy * (frame.Dy - 2.0 / math.tan(2.0 * tau)) > 0:  # upper_bound's root
        raise InputError(
            f"the placement region is too far from the measurement region ({frame.Dy:.3g} "
            f"half-widths away) for a {cam.perspective_fov_deg:g} deg pinhole: no mirror sees "
            "the region's whole edge; move the placement closer or widen perspective_fov_deg"
        )
    if method == "bisection":
        dx = bisection_dx(frame.Dy, tau, f)
    elif method == "analytic":
        dx = analytic_dx(frame.Dy, tau)
    else:
        raise InputError(f"unknown regular method {method!r} (bisection or analytic)")
    notes = []
    dx_free = dx
    if dx > frame.dx_limit:
        dx = frame.dx_limit
        notes.append(f"D_x clipped from {dx_free:.4f} to the placement box's extent {dx:.4f}")
    alpha1, phi_max = view_of_edge(dx, frame.Dy)
    alpha1, phi_max = float(alpha1), float(phi_max)
    omni = OmniCamera.designed(
        phi_max, cam.perspective_fov_deg, cam.image_size, cam.mirror_rim_radius
    )
    left_pos = frame.to_world(np.array([-dx, -frame.Dy]))
    right_pos = frame.to_world(np.array([dx, -frame.Dy]))
    left_axis = np.array([math.cos(alpha1), math.sin(alpha1), 0.0])
    right_axis = np.array([-math.cos(alpha1), math.sin(alpha1), 0.0])
    Ew = float(edge_worst_error(dx, frame.Dy, tau, f)[0]) * frame.unit
    seconds = time.perf_counter() - t0
    return RegularResult(
        method,
        frame,
        dx,
        dx_free,
        [("left", left_pos, left_axis, omni), ("right", right_pos, right_axis, omni)],
        Ew,
        seconds,
        notes,
    )
