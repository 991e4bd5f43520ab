r"""Tolerance analysis: how precisely a rig must be built for the accuracy its design promised.

Each camera of a rig may be misassembled (:class:`scenes.camera.AssemblyErrors`: pinhole off
the focus, tilted camera, decentred/tilted mirror, another eccentricity, mounting error). The
built camera images a world point where :class:`scenes.camera.BuiltCamera` (the exact
reflection) puts it; whoever measures with the **nominal** (designed) model back-projects
that pixel along the wrong ray, so the triangulated point moves. This module measures that
3D error over the measurement region.

First-order budget
------------------
For every camera ``k`` and every scalar tolerance ``p`` (one component of one error, see
:data:`PARAMETERS`) the triangulated point's derivative is taken by central differences,

.. math:: \frac{\partial \hat P}{\partial \delta_p} \approx
          \frac{\hat P(+h_p) - \hat P(-h_p)}{2 h_p}

with every other error zero (``h_p`` in :data:`PARAMETERS`; linear to 1 % between ``h`` and
``h/4``, tested). Its length ``s_p(P)`` (metres of 3D error per unit of tolerance) gives,
over the region's points seen by all cameras, the worst and mean sensitivity; the largest
value of ``p`` that keeps the worst error within a budget ``B`` is ``B / max_P s_p(P)``.
With a spec (``TOL.toml``: +-half-widths ``t_p``) the errors add up, to first order, to at
most ``sum_p s_p t_p`` per point (the worst combination) and to a standard deviation of
``sqrt(sum_p (s_p t_p)^2 / 3)`` for independent uniform errors; both are reported per
camera and for the whole rig.

Monte Carlo
-----------
``trials`` rigs drawn from the spec (every component uniform in ``[-t_p, t_p]``, seeded),
each camera as built through the forward model (no rendering), triangulated with the
nominal model: the measured worst and mean 3D error per trial beside the first-order
prediction of the same draw (``|sum_p dP/d delta_p * delta_p|``). Rendering the drawn rigs
and detecting their corners is not part of this module.

The report's numbers
--------------------
:func:`per_parameter` / :func:`per_key` fold the table over cameras (and components: what a
drawing states); :func:`key_error_maps` gives each spec key's first-order worst case at every
point (the error maps); :func:`curves` the 3D error against each key alone, the first-order
worst-case line beside rigs drawn at :data:`CURVE_FACTORS` times its value (forward model);
:func:`trial_errors` replays one Monte Carlo trial (the worst one's map). :func:`fit_pose` and
:meth:`Study.triangulate_models` serve the calibration from renders
(:mod:`omnistereo.tolerance.calibration`).

Triangulation is the least-squares point of all cameras' rays
(:func:`scenes.triangulation.midpoint_many`; for two cameras the paper's mid-point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from scenes.camera import AssemblyErrors, BuiltCamera, OmniCamera, rotate
from scenes.errors import InputError
from scenes.rig import Rig
from scenes.room import Num, read_toml, validate
from scenes.triangulation import midpoint_many


@dataclass(frozen=True)
class Parameter:
    """One scalar tolerance: a component of an :class:`AssemblyErrors` field."""

    name: str  # row name in the table
    field: str  # AssemblyErrors field
    index: int | None  # component (None: the scalar eccentricity, relative)
    unit: str  # "mm", "deg" or "rel"
    spec: str  # key of the tolerance spec that bounds it
    step: float  # finite-difference half step, in ``unit``


#: every scalar tolerance of a camera (the rim radius moves only the image's rim, not a ray)
PARAMETERS = (
    Parameter("pinhole_x", "pinhole_offset_mm", 0, "mm", "pinhole_across_mm", 0.01),
    Parameter("pinhole_y", "pinhole_offset_mm", 1, "mm", "pinhole_across_mm", 0.01),
    Parameter("pinhole_z", "pinhole_offset_mm", 2, "mm", "pinhole_along_mm", 0.01),
    Parameter("camera_tilt_x", "camera_tilt_deg", 0, "deg", "camera_tilt_deg", 0.01),
    Parameter("camera_tilt_y", "camera_tilt_deg", 1, "deg", "camera_tilt_deg", 0.01),
    Parameter("mirror_decentre_x", "mirror_decentre_mm", 0, "mm", "mirror_decentre_mm", 0.01),
    Parameter("mirror_decentre_y", "mirror_decentre_mm", 1, "mm", "mirror_decentre_mm", 0.01),
    Parameter("mirror_tilt_x", "mirror_tilt_deg", 0, "deg", "mirror_tilt_deg", 0.01),
    Parameter("mirror_tilt_y", "mirror_tilt_deg", 1, "deg", "mirror_tilt_deg", 0.01),
    Parameter("eccentricity", "eccentricity", None, "rel", "eccentricity_rel", 1e-4),
    Parameter("mount_x", "mount_offset_mm", 0, "mm", "mount_position_mm", 0.01),
    Parameter("mount_y", "mount_offset_mm", 1, "mm", "mount_position_mm", 0.01),
    Parameter("mount_z", "mount_offset_mm", 2, "mm", "mount_position_mm", 0.01),
    Parameter("mount_tilt_x", "mount_rotation_deg", 0, "deg", "mount_tilt_deg", 0.01),
    Parameter("mount_tilt_y", "mount_rotation_deg", 1, "deg", "mount_tilt_deg", 0.01),
    Parameter("mount_roll", "mount_rotation_deg", 2, "deg", "mount_roll_deg", 0.01),
)

#: most trials of a Monte Carlo study
MAX_TRIALS = 100_000

#: the spec's keys that move a ray (one or more :data:`PARAMETERS` each), in table order
SPEC_KEYS = tuple(dict.fromkeys(p.spec for p in PARAMETERS))

#: the documented example spec (typical machining and mounting values, with sources)
#: the 3D error (cm) the assembly may add, by default: ``omnistereo tolerance --budget-cm``
#: and the preview's build-tolerance table use this one value
DEFAULT_BUDGET_CM = 1.0
DEFAULT_SPEC = Path(__file__).resolve().parents[1] / "scenes" / "examples" / "tolerances.toml"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ToleranceSpec(_Strict):
    """``[tolerances]`` of a TOL.toml: +-half-widths of each error, per camera (uniform)."""

    pinhole_across_mm: Num = Field(default=0.0, ge=0, le=5.0)
    pinhole_along_mm: Num = Field(default=0.0, ge=0, le=5.0)
    camera_tilt_deg: Num = Field(default=0.0, ge=0, le=5.0)
    mirror_decentre_mm: Num = Field(default=0.0, ge=0, le=5.0)
    mirror_tilt_deg: Num = Field(default=0.0, ge=0, le=5.0)
    eccentricity_rel: Num = Field(default=0.0, ge=0, le=0.1)
    rim_radius_mm: Num = Field(default=0.0, ge=0, le=5.0)
    mount_position_mm: Num = Field(default=0.0, ge=0, le=100.0)
    mount_tilt_deg: Num = Field(default=0.0, ge=0, le=5.0)
    mount_roll_deg: Num = Field(default=0.0, ge=0, le=5.0)

    @field_validator("*", mode="before")
    @classmethod
    def _finite(cls, v):
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError("must be a finite number")
        return v


class ToleranceFile(_Strict):
    tolerances: ToleranceSpec


def parse_spec(data: dict, source: str = "tolerance spec") -> ToleranceSpec:
    return validate(ToleranceFile, data, source).tolerances


def load_spec(path) -> ToleranceSpec:
    return parse_spec(read_toml(path), str(path))


# --------------------------------------------------------------------------- the model
def _errors(param: Parameter | None, value: float, nominal: OmniCamera) -> AssemblyErrors:
    """Errors with only ``param`` set to ``value`` (in its unit)."""
    if param is None:
        return AssemblyErrors()
    if param.index is None:
        return AssemblyErrors(eccentricity=nominal.eccentricity * (1.0 + value))
    n = AssemblyErrors.VECTORS[param.field]
    v = [0.0] * n
    v[param.index] = value
    return AssemblyErrors(**{param.field: tuple(v)})


def _draw_errors(values: dict, nominal: OmniCamera) -> AssemblyErrors:
    """Errors from ``{parameter name: value}`` (several at once)."""
    kw: dict = {}
    for p in PARAMETERS:
        x = values.get(p.name, 0.0)
        if p.index is None:
            if x:
                kw["eccentricity"] = nominal.eccentricity * (1.0 + x)
            continue
        v = list(kw.get(p.field, [0.0] * AssemblyErrors.VECTORS[p.field]))
        v[p.index] = x
        kw[p.field] = tuple(v)
    return AssemblyErrors(**kw)


class Study:
    """The rig's nominal cameras, the region's points seen by all of them, their pixels."""

    def __init__(self, rig: Rig, P_world):
        for e in rig.cameras:
            if e.model == "mei":
                raise InputError(
                    f"camera {e.name!r} is a calibrated (Mei) camera: the tolerance analysis "
                    "needs designed (hyperbolic) cameras"
                )
            if e.assembly is not None:
                raise InputError(
                    f"camera {e.name!r} already carries assembly errors: the analysis starts "
                    "from the designed rig"
                )
        self.rig = rig
        self.cams = [e.camera() for e in rig.cameras]
        self.T = [e.cam2world() for e in rig.cameras]
        P = np.asarray(P_world, dtype=float)
        seen = np.ones(len(P), bool)
        uv = []
        for cam, T in zip(self.cams, self.T, strict=True):
            u, ok = cam.project(self._to_cam(P, T))
            seen &= ok
            uv.append(u)
        if seen.sum() < 1:
            raise InputError("no point of the measurement region is seen by every camera")
        self.seen = seen  # (n,) bool over the points given: those seen by every camera
        self.P = P[seen]
        self.uv0 = [u[seen] for u in uv]
        self._J: dict = {}  # (camera, parameter name) -> dP/d delta at the parameter's step

    @staticmethod
    def _to_cam(P, T):
        return rotate(T[:3, :3].T, P - T[:3, 3])

    def triangulate(self, built: dict):
        """Points triangulated with the nominal model from the pixels the built cameras
        (``{camera index: AssemblyErrors}``) produce; (n, 3), NaN where a built camera does
        not see a point."""
        O, D = [], []
        ok = np.ones(len(self.P), bool)
        for k, (cam, T) in enumerate(zip(self.cams, self.T, strict=True)):
            if k in built:
                uv, seen = BuiltCamera(cam, built[k]).project(self._to_cam(self.P, T))
                ok &= seen
            else:
                uv = self.uv0[k]
            rays, seen = cam.unproject(uv)
            ok &= seen
            O.append(np.broadcast_to(T[:3, 3], self.P.shape))
            D.append(rotate(T[:3, :3], rays))
        D = [np.where(ok[:, None], d, 1.0) for d in D]
        P, good = midpoint_many(np.stack(O), np.stack(D))
        ok &= good
        return np.where(ok[:, None], P, np.nan)

    def draw(self, spec: ToleranceSpec, rng, factor: float = 1.0) -> tuple[dict, dict]:
        """One rig from the spec: ``({camera: {parameter: value}}, {camera: AssemblyErrors})``,
        every active component uniform in ``[-t, t]`` (cameras in order, parameters in
        :data:`PARAMETERS` order: the draw is a function of the rng state only)."""
        sd = {k: factor * v for k, v in spec.model_dump().items()}
        active = [p for p in PARAMETERS if sd[p.spec] > 0]
        draws = {
            k: {p.name: float(rng.uniform(-sd[p.spec], sd[p.spec])) for p in active}
            for k in range(len(self.cams))
        }
        return draws, {k: _draw_errors(v, self.cams[k]) for k, v in draws.items()}

    def jacobians(self, spec: ToleranceSpec) -> dict:
        """``{(camera, parameter name): dP/d delta (n, 3)}`` for the spec's active tolerances."""
        sd = spec.model_dump()
        return {
            (k, p.name): self.derivative(k, p)
            for k in range(len(self.cams))
            for p in PARAMETERS
            if sd[p.spec] > 0
        }

    def linear(self, J: dict, draws: dict):
        """First-order displacement ``sum_p dP/d delta_p delta_p`` of a draw, (n, 3)."""
        out = np.zeros_like(self.P)
        for k, v in draws.items():
            for name, x in v.items():
                out += J[(k, name)] * x
        return out

    def calibrated(self, built: dict):
        """Points triangulated after an **ideal calibration** of each built camera: the central
        model (Mei's unified model with radial-tangential distortion, :class:`MeiCamera`) and
        the pose that best fit (least squares in pixels) the built camera's own pixels of the
        region's points -- what a calibration with perfect corners everywhere can absorb.
        What remains is the non-centrality (pinhole off the focus, tilts). (n, 3)."""
        fits = {}
        for k in built:
            Pc = self._to_cam(self.P, self.T[k])
            uv, seen = BuiltCamera(self.cams[k], built[k]).project(Pc)
            fits[k] = _fit_central(self.cams[k], Pc[seen], uv[seen])
        return self.triangulate_models(built, fits)

    def triangulate_models(self, built: dict, fits: dict):
        """Points triangulated from the built cameras' pixels, back-projected through
        ``fits`` (``{camera: (MeiCamera, R, t)}``: a central model and its frame in the nominal
        camera frame, ``X_nominal = R X_model + t``) where given, else through the nominal
        model; (n, 3), NaN where a camera does not see a point."""
        O, D = [], []
        ok = np.ones(len(self.P), bool)
        for k, (cam, T) in enumerate(zip(self.cams, self.T, strict=True)):
            Pc = self._to_cam(self.P, T)
            if k in built:
                uv, seen = BuiltCamera(cam, built[k]).project(Pc)
                ok &= seen
            else:
                uv = self.uv0[k]
            if k in fits:
                mei, R, t = fits[k]
                rays = np.full_like(Pc, np.nan)
                good = np.isfinite(uv).all(axis=1)
                rays[good] = rotate(R, mei.unproject(uv[good])[0])
                origin = T[:3, 3] + T[:3, :3] @ t
            else:
                rays, seen = cam.unproject(uv)
                ok &= seen
                origin = T[:3, 3]
            ok &= np.isfinite(rays).all(axis=1)
            O.append(np.broadcast_to(origin, self.P.shape))
            D.append(rotate(T[:3, :3], rays))
        D = [np.where(ok[:, None], d, 1.0) for d in D]
        P, good = midpoint_many(np.stack(O), np.stack(D))
        ok &= good
        return np.where(ok[:, None], P, np.nan)

    def derivative(self, k: int, p: Parameter, scale: float = 1.0):
        """dP/d(delta_p) of camera ``k``, (n, 3), metres per unit (central differences at
        ``scale * p.step``)."""
        key = (k, p.name)
        if scale == 1.0 and key in self._J:
            return self._J[key]
        h = p.step * scale
        up = self.triangulate({k: _errors(p, h, self.cams[k])})
        dn = self.triangulate({k: _errors(p, -h, self.cams[k])})
        J = (up - dn) / (2.0 * h)
        if scale == 1.0:
            self._J[key] = J
        return J


#: parameters of the central model fitted by :meth:`Study.calibrated`
_FIT = ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def _fit_central(cam: OmniCamera, P_cam, uv):
    """Mei camera + pose (rotation R, origin t in the nominal camera frame) whose projections
    of ``P_cam`` best match ``uv`` (Levenberg-Marquardt from the nominal camera)."""
    from scipy.optimize import least_squares

    from scenes.camera import MeiCamera, rotation_from_vector_deg

    m0 = cam.as_mei()
    x0 = np.array([*(getattr(m0, k) for k in _FIT), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    W = cam.image_size
    # scales: pixels for the focal lengths and centre, unit-ish for the rest, 1 mm, 0.1 deg
    scale = np.array([0.01, W, W, W, W, 0.01, 0.01, 0.001, 0.001, 0.1, 0.1, 0.1, 1e-3, 1e-3, 1e-3])

    def model(x):
        kw = dict(zip(_FIT, x[:9], strict=True))
        return MeiCamera(**kw, width=W, height=W), rotation_from_vector_deg(x[9:12]), x[12:]

    def residual(x):
        try:  # LM is unbounded: a trial step may leave Mei's domain (xi < 0, fx <= 0)
            mei, R, t = model(x)
        except InputError:
            return np.full(uv.size, 1e3)  # as far off as a missed point: the step is refused
        q = rotate(R.T, P_cam - t)
        return np.nan_to_num(_mei_px(mei, q) - uv, nan=1e3).ravel()

    sol = least_squares(residual, x0, x_scale=scale, method="lm", xtol=1e-12, ftol=1e-12)
    try:
        return model(sol.x)
    except InputError:
        raise InputError(
            f"calibration from renders did not converge on {len(uv)} corners (a finer --step "
            "gives it more)"
        ) from None


def fit_pose(mei, P_cam, uv):
    """The frame ``(R, t)`` of a calibrated camera ``mei`` in the nominal camera frame
    (``X_nominal = R X_model + t``) whose projections of the points ``P_cam`` (nominal frame)
    best match the pixels ``uv`` (Levenberg-Marquardt from the identity): the extrinsic
    calibration against known points (boards whose place is known)."""
    from scipy.optimize import least_squares

    from scenes.camera import rotation_from_vector_deg

    P_cam, uv = np.asarray(P_cam, dtype=float), np.asarray(uv, dtype=float)

    def residual(x):
        R = rotation_from_vector_deg(x[:3])
        return np.nan_to_num(_mei_px(mei, rotate(R.T, P_cam - x[3:])) - uv, nan=1e3).ravel()

    scale = np.array([0.1, 0.1, 0.1, 1e-3, 1e-3, 1e-3])
    sol = least_squares(residual, np.zeros(6), x_scale=scale, method="lm", xtol=1e-12, ftol=1e-12)
    return rotation_from_vector_deg(sol.x[:3]), sol.x[3:]


def model_px(mei, R, t, P_cam):
    """Pixels of nominal-frame points through a calibrated camera in frame ``(R, t)``."""
    return _mei_px(mei, rotate(R.T, np.asarray(P_cam, dtype=float) - t))


def _mei_px(mei, P):
    """Mei's projection without the image-bounds test (the fit must see every residual)."""
    from scenes.camera import mei_distort

    r = np.sqrt(np.einsum("...k,...k->...", P, P))
    with np.errstate(divide="ignore", invalid="ignore"):
        w = P[..., 2] + mei.xi * r
        x, y = P[..., 0] / w, P[..., 1] / w
    xd, yd = mei_distort(x, y, *mei.distortion)
    return np.stack([mei.fx * xd + mei.skew * yd + mei.cx, mei.fy * yd + mei.cy], -1)


def with_errors(rig: Rig, built: dict) -> Rig:
    """The rig with ``{camera index: AssemblyErrors}`` written into its entries."""
    from scenes.rig import parse_rig

    data = rig.model_dump(mode="json", exclude_none=True)
    for k, e in built.items():
        asm = e.to_dict()
        if asm:
            data["cameras"][k]["assembly"] = asm
    return parse_rig(data, "drawn rig")


def mm_stats(x) -> dict:
    """Mean and max of finite metres, in mm (None: no finite value)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"mean": None, "max": None}
    return {"mean": float(1e3 * x.mean()), "max": float(1e3 * x.max())}


def _stat(x) -> dict:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"worst": None, "mean": None}
    return {"worst": float(x.max()), "mean": float(x.mean())}


#: region ahead of a rig given without a room: x over the cameras, y 0.5..2.5 m in front of
#: the foremost camera, z within +-0.5 m of the cameras' mean height
RIG_REGION_AHEAD = (0.5, 2.5, 0.5)


def region(rig: Rig, room, step=None):
    """The study's points and their description: a room's measurement region (its own step,
    else the design's default), or without a room a box ahead of the rig
    (:data:`RIG_REGION_AHEAD`); ``(P (n, 3) metres, {"source", "step_m", ...})``."""
    from optimize.design import DEFAULT_MEASUREMENT_STEP

    if room is not None:
        s = step or room.measurement.step or DEFAULT_MEASUREMENT_STEP
        return room.measurement.samples(s, getattr(room, "base_dir", None)), {
            "source": "room measurement region",
            "step_m": s,
        }
    from scenes.room import Box

    P = np.array([c.position for c in rig.cameras], dtype=float)
    near, far, dz = RIG_REGION_AHEAD
    cz = float(P[:, 2].mean())
    lo = (float(P[:, 0].min()), float(P[:, 1].max() + near), cz - dz)
    hi = (float(P[:, 0].max()), float(P[:, 1].max() + far), cz + dz)
    s = step or DEFAULT_MEASUREMENT_STEP
    box = Box.model_validate({"min": lo, "max": hi})
    return box.grid(s), {"source": "box ahead of the rig", "min": lo, "max": hi, "step_m": s}


def point_E(rig: Rig, P_world):
    """E of Theorem 2 at each point (first two cameras; metres per pixel; NaN: not seen)."""
    from optimize.error_model import CameraArrays, point_errors

    cams = CameraArrays.from_cameras(rig.omni_cameras()[:2], rig.cam2worlds()[:2])
    return point_errors(np.asarray(P_world, dtype=float), cams.take(0), cams.take(1))


def nominal_errors(rig: Rig, P_world) -> dict:
    """E of Theorem 2 over the points (first two cameras; metres per pixel)."""
    E = point_E(rig, P_world)
    seen = np.isfinite(E)
    return {
        "E_w": float(E[seen].max()) if seen.any() else None,
        "E_mean": float(E[seen].mean()) if seen.any() else None,
        "unit": "m/px",
        "points": int(seen.sum()),
    }


def first_order(
    rig: Rig, P_world, spec: ToleranceSpec | None, budget_m: float, study: Study | None = None
) -> dict:
    """The first-order budget table (see the module docstring).

    Parameters
    ----------
    rig : a designed rig (no assembly errors, hyperbolic cameras)
    P_world : (n, 3) float, metres: the measurement region's samples
    spec : the tolerances (+-half-widths) or None
    budget_m : float, metres: the largest 3D error the assembly may add
    study : the :class:`Study` of ``rig`` and ``P_world`` (its derivatives are kept), or None

    Returns
    -------
    dict with ``points`` (seen by all cameras), ``budget_m``, ``rows`` (one per camera and
    parameter: sensitivity worst/mean in mm per unit, error at the spec's value, the largest
    value within the budget) and ``combined`` (per camera and for the rig: the worst-case sum
    and the standard deviation of uniform errors, mm)
    """
    if not (math.isfinite(budget_m) and budget_m > 0):
        raise InputError(f"the error budget must be a finite number > 0 m, got {budget_m!r}")
    st = study or Study(rig, P_world)
    sd = spec.model_dump() if spec is not None else {}
    rows = []
    lin = np.zeros(len(st.P))  # sum_p s_p t_p over every camera
    var = np.zeros(len(st.P))
    combined = {}
    for k, entry in enumerate(rig.cameras):
        lin_k = np.zeros(len(st.P))
        var_k = np.zeros(len(st.P))
        for p in PARAMETERS:
            s = np.linalg.norm(st.derivative(k, p), axis=1)  # m per unit
            worst = float(np.nanmax(s)) if np.isfinite(s).any() else float("nan")
            t = float(sd.get(p.spec, 0.0))
            row = {
                "camera": entry.name,
                "parameter": p.name,
                "unit": p.unit,
                "sensitivity_mm_per_unit": {k2: _mm(v) for k2, v in _stat(s).items()},
                "spec": t if spec is not None else None,
                "error_at_spec_mm": {k2: _mm(v) for k2, v in _stat(s * t).items()}
                if spec is not None
                else None,
                "max_within_budget": (budget_m / worst) if worst > 0 else None,
            }
            rows.append(row)
            st_ = np.nan_to_num(s * t, nan=0.0)
            lin_k += st_
            var_k += st_**2 / 3.0
        combined[entry.name] = _combined(lin_k, var_k)
        lin += lin_k
        var += var_k
    combined["rig"] = _combined(lin, var)
    return {
        "points": len(st.P),
        "budget_m": budget_m,
        "rows": rows,
        "combined": combined if spec is not None else None,
        "within_budget": bool(lin.max() <= budget_m) if spec is not None else None,
    }


def _mm(v):
    return None if v is None else 1e3 * v


def _combined(lin, var) -> dict:
    return {
        "worst_case_sum_mm": {k: _mm(v) for k, v in _stat(lin).items()},
        "std_uniform_mm": {k: _mm(v) for k, v in _stat(np.sqrt(var)).items()},
    }


def monte_carlo(
    rig: Rig,
    P_world,
    spec: ToleranceSpec,
    trials: int,
    seed: int,
    calibrated: bool = False,
    study: Study | None = None,
) -> dict:
    """``trials`` rigs drawn from ``spec`` (seeded), measured through the forward model and
    compared with the first-order prediction of each draw (see the module docstring);
    ``calibrated``: also the error left after an ideal calibration (:meth:`Study.calibrated`)."""
    if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= MAX_TRIALS:
        raise InputError(f"--trials must be an integer in [1, {MAX_TRIALS}], got {trials!r}")
    st = study or Study(rig, P_world)
    J = st.jacobians(spec)
    worst, mean, pred_worst, pred_mean, miss = [], [], [], [], []
    cal = []
    for draws, built in trial_draws(st, spec, seed, trials):
        if calibrated:
            c = np.linalg.norm(st.calibrated(built) - st.P, axis=1)
            cal.append(_stat(c))
        Phat = st.triangulate(built)
        err = np.linalg.norm(Phat - st.P, axis=1)
        perr = np.linalg.norm(st.linear(J, draws), axis=1)
        ok = np.isfinite(err) & np.isfinite(perr)
        miss.append(float(1.0 - ok.mean()))
        worst.append(float(err[ok].max()) if ok.any() else math.nan)
        mean.append(float(err[ok].mean()) if ok.any() else math.nan)
        pred_worst.append(float(perr[ok].max()) if ok.any() else math.nan)
        pred_mean.append(float(perr[ok].mean()) if ok.any() else math.nan)
    w, m, pw, pm = (np.asarray(x) for x in (worst, mean, pred_worst, pred_mean))
    rel = np.abs(w - pw) / np.maximum(w, 1e-300)
    out = {
        "trials": trials,
        "seed": seed,
        "model": "forward model (BuiltCamera), no rendering",
        "worst_mm": _dist(1e3 * w),
        "mean_mm": _dist(1e3 * m),
        "predicted_worst_mm": _dist(1e3 * pw),
        "predicted_mean_mm": _dist(1e3 * pm),
        "worst_vs_prediction_rel": _dist(rel),
        "points_lost_frac": _dist(np.asarray(miss)),
        "per_trial": [
            {"worst_mm": 1e3 * a, "mean_mm": 1e3 * b, "predicted_worst_mm": 1e3 * c}
            for a, b, c in zip(worst, mean, pred_worst, strict=True)
        ],
    }
    out["where_first_order_parts"] = _scaling(st, spec, J, seed)
    if calibrated:
        cw = np.array([np.nan if c["worst"] is None else c["worst"] for c in cal])
        cm = np.array([np.nan if c["mean"] is None else c["mean"] for c in cal])
        out["calibrated_worst_mm"] = _dist(1e3 * cw)
        out["calibrated_mean_mm"] = _dist(1e3 * cm)
        for t, a, b in zip(out["per_trial"], cw, cm, strict=True):
            t["calibrated_worst_mm"], t["calibrated_mean_mm"] = 1e3 * a, 1e3 * b
    return out


def trial_draws(st: Study, spec: ToleranceSpec, seed: int, trials: int):
    """The Monte Carlo study's rigs, in order (rng ``seed``): ``(draws, built)`` per trial;
    replaying it gives any trial again (the error maps of the worst one)."""
    rng = np.random.default_rng(seed)
    for _ in range(trials):
        yield st.draw(spec, rng)


def trial_errors(st: Study, spec: ToleranceSpec, seed: int, index: int):
    """The 3D error (n,) metres of Monte Carlo trial ``index`` (0-based; NaN: lost from view)."""
    *_, (_draws, built) = trial_draws(st, spec, seed, index + 1)
    return np.linalg.norm(st.triangulate(built) - st.P, axis=1)


#: spec multiples and trials per multiple of the first-order validity scan
SCALING = (1.0, 3.0, 10.0, 30.0)
SCALING_TRIALS = 5


def _scaling(st: Study, spec: ToleranceSpec, J: dict, seed: int) -> list:
    """Worst error measured vs predicted for the spec scaled by :data:`SCALING` (rng
    ``[seed, 2]``): where the first order parts from the forward model."""
    rng = np.random.default_rng([seed, 2])
    rows = []
    for f in SCALING:
        rel = []
        for _ in range(SCALING_TRIALS):
            draws, built = st.draw(spec, rng, f)
            err = np.linalg.norm(st.triangulate(built) - st.P, axis=1)
            lin = np.linalg.norm(st.linear(J, draws), axis=1)
            ok = np.isfinite(err) & np.isfinite(lin)
            if ok.any():
                rel.append(abs(err[ok].max() - lin[ok].max()) / max(err[ok].max(), 1e-300))
        rows.append({"factor": f, "worst_vs_prediction_rel": _dist(np.asarray(rel))})
    return rows


def _dist(x) -> dict:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"mean": None, "p50": None, "p95": None, "max": None}
    return {
        "mean": float(x.mean()),
        "p50": float(np.percentile(x, 50)),
        "p95": float(np.percentile(x, 95)),
        "max": float(x.max()),
    }


# --------------------------------------------------------------------------- the report's numbers
def per_parameter(fo: dict) -> dict:
    """The first-order table over cameras: ``{parameter: {unit, spec, sensitivity_worst_mm,
    error_at_spec_worst_mm, max_within_budget}}`` (the worst camera's sensitivity and error,
    the smallest camera's largest value)."""
    out: dict = {}
    for r in fo["rows"]:
        s = r["sensitivity_mm_per_unit"]["worst"]
        at = (r["error_at_spec_mm"] or {}).get("worst")
        m = r["max_within_budget"]
        d = out.setdefault(
            r["parameter"],
            {
                "unit": r["unit"],
                "spec": r["spec"],
                "sensitivity_worst_mm": None,
                "error_at_spec_worst_mm": None,
                "max_within_budget": None,
            },
        )
        for k, v, pick in (
            ("sensitivity_worst_mm", s, max),
            ("error_at_spec_worst_mm", at, max),
            ("max_within_budget", m, min),
        ):
            if v is not None:
                d[k] = v if d[k] is None else pick(d[k], v)
    return out


def per_key(fo: dict) -> dict:
    """The same per spec key (what a drawing or an order states: ``pinhole_across_mm`` covers
    pinhole_x and pinhole_y): ``{key: {unit, spec, parameters, max_within_budget,
    error_at_spec_worst_mm}}``."""
    params = per_parameter(fo)
    out: dict = {}
    for p in PARAMETERS:
        if p.name not in params:
            continue
        d = params[p.name]
        k = out.setdefault(
            p.spec,
            {
                "unit": p.unit,
                "spec": d["spec"],
                "parameters": [],
                "max_within_budget": None,
                "error_at_spec_worst_mm": None,
            },
        )
        k["parameters"].append(p.name)
        for name, pick in (("max_within_budget", min), ("error_at_spec_worst_mm", max)):
            v = d[name]
            if v is not None:
                k[name] = v if k[name] is None else pick(k[name], v)
    return out


def key_value(key: str, spec: ToleranceSpec | None, keys: dict) -> float | None:
    """The half-width a key's map and curve show: the spec's, else (zero or no spec) the
    largest value within the budget."""
    t = float(getattr(spec, key, 0.0)) if spec is not None else 0.0
    return t if t > 0 else keys.get(key, {}).get("max_within_budget")


def key_error_maps(st: Study, spec: ToleranceSpec | None, keys: dict) -> dict:
    """Per spec key, the first-order worst-case added error at each point (n,) metres with
    every component of that key, on every camera, at the value :func:`key_value` gives
    (``sum s_p(P) t``; NaN where a step of the derivative leaves the view);
    ``{key: (t, values)}``."""
    out = {}
    for key in SPEC_KEYS:
        t = key_value(key, spec, keys)
        if t is None:
            continue
        v = np.zeros(len(st.P))
        for k in range(len(st.cams)):
            for p in PARAMETERS:
                if p.spec == key:  # NaN where a derivative is: the point leaves the view
                    v += np.linalg.norm(st.derivative(k, p), axis=1) * t
        out[key] = (t, v)
    return out


#: multiples of each key's value (:func:`key_value`) on the 3D-error-vs-tolerance curves,
#: and Monte Carlo rigs drawn at each
CURVE_FACTORS = (0.3, 1.0, 3.0, 10.0, 30.0)
CURVE_TRIALS = 2


def curves(st: Study, spec: ToleranceSpec | None, keys: dict, seed: int) -> dict:
    """3D error against each tolerance alone (rng ``[seed, 3]``): per spec key, the
    first-order worst-case line (worst and median over the region of ``sum s_p t`` per unit
    of ``t``) and, at each of :data:`CURVE_FACTORS` times its value, :data:`CURVE_TRIALS` rigs
    drawn with only that key (uniform in +-t on every camera) measured through the forward
    model beside the first-order prediction of the same draw (worst and median, mm)."""
    rng = np.random.default_rng([seed, 3])
    out = {}
    maps = key_error_maps(st, spec, keys)
    for key, (t, v) in maps.items():
        one = ToleranceSpec.model_construct(**{key: t})  # the key alone (t may pass a bound)
        J = st.jacobians(one)
        points = []
        for f in CURVE_FACTORS:
            for _ in range(CURVE_TRIALS):
                draws, built = st.draw(one, rng, f)
                err = np.linalg.norm(st.triangulate(built) - st.P, axis=1)
                lin = np.linalg.norm(st.linear(J, draws), axis=1)
                ok = np.isfinite(err) & np.isfinite(lin)
                if not ok.any():
                    continue
                points.append(
                    {
                        "t": f * t,
                        "worst_mm": 1e3 * float(err[ok].max()),
                        "median_mm": 1e3 * float(np.median(err[ok])),
                        "predicted_worst_mm": 1e3 * float(lin[ok].max()),
                        "predicted_median_mm": 1e3 * float(np.median(lin[ok])),
                    }
                )
        out[key] = {
            "unit": next(p.unit for p in PARAMETERS if p.spec == key),
            "value": t,
            "from": "spec" if spec is not None and getattr(spec, key) > 0 else "budget",
            "bound_worst_mm_per_unit": 1e3 * float(np.nanmax(v)) / t,
            "bound_median_mm_per_unit": 1e3 * float(np.nanmedian(v)) / t,
            "trials": points,
        }
    return out
