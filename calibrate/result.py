"""The result of an intrinsic calibration (:class:`Calibration`, written as ``CALIB.json``)
and its assembly from the final fit (:func:`_result`: per-view rms, rejected views, the
uncertainties and the warnings)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calibrate.fit import PARAMS, _per_view, _uncertainty, fitted_camera, intrinsics_of
from calibrate.rim import Rim
from scenes.camera import MeiCamera, eccentricity_from_xi, focal_from_gamma

#: a principal point known worse than this (1 sigma, px) is flagged in the result
CENTRE_WARN_PX = 0.2
#: xi (so eps and f) and k1 with a correlation beyond this are reported as not determined:
#: the fit moves along their valley at almost no cost (the detector's bias, not the camera,
#: then picks the point), so a value with its sigma would be a confident wrong answer
XI_K1_CORR = 0.99
#: the parameters that move along the xi - k1 valley (the projection stays determined)
VALLEY = ("xi", "eccentricity", "f", "k1")


@dataclass
class Calibration:
    camera: MeiCamera
    model: str
    rms_px: float
    std: dict
    views: list  # [{"image", "rms_px", "corners"}]
    rejected: list = field(default_factory=list)  # [{"image", "rms_px" or None, "reason"}]
    rim: Rim | None = None
    warnings: list = field(default_factory=list)
    poses: list = field(default_factory=list)  # (rvec, tvec) board -> camera per used view
    #: the intrinsics' covariance (PARAMS[model] order, sigma^2 (J^T J)^+), not in CALIB.json
    cov: np.ndarray | None = None
    #: parameters the images do not determine -> why (empty: all determined)
    not_determined: dict = field(default_factory=dict)
    #: ``auto``'s choice: each nested model's rms and held-out rms, the tests, the rule
    model_choice: dict | None = None

    @property
    def xi(self) -> float:
        return self.camera.xi

    @property
    def gamma(self) -> float:
        return 0.5 * (self.camera.fx + self.camera.fy)

    @property
    def cx(self) -> float:
        return self.camera.cx

    @property
    def cy(self) -> float:
        return self.camera.cy

    @property
    def size(self) -> tuple[int, int]:
        return self.camera.size

    @property
    def eccentricity(self) -> float | None:
        """The hyperbolic mirror's eccentricity (None for ``xi >= 1``: no hyperbola)."""
        return float(eccentricity_from_xi(self.xi)) if 0 < self.xi < 1 else None

    @property
    def f(self) -> float | None:
        e = self.eccentricity
        return float(focal_from_gamma(self.gamma, e)) if e is not None else None

    def to_dict(self) -> dict:
        c = self.camera
        W, H = c.size
        K = c.K.tolist()
        nd = self.not_determined

        def known(name, value):
            return None if name in nd else value

        return {
            "model": self.model,
            "camera": c.to_dict(),
            "eccentricity": known("eccentricity", self.eccentricity),
            "xi": known("xi", c.xi),
            "gamma": self.gamma,
            "f": known("f", self.f),
            "not_determined": {
                "params": [k for k in VALLEY if k in nd],
                "reason": next(iter(nd.values()), None),
            }
            if nd
            else None,
            "model_choice": self.model_choice,
            "principal_point": [c.cx, c.cy],
            "radial": [c.k1, c.k2],
            "distortion": {"k1": c.k1, "k2": c.k2, "p1": c.p1, "p2": c.p2},
            "rms_px": self.rms_px,
            "std": self.std,
            "image_size": W if W == H else [W, H],
            "size": [W, H],
            "mask": None if c.mask is None else c.mask.to_dict(),
            "views": self.views,
            "views_rejected": self.rejected,
            "warnings": self.warnings,
            "opencv_omnidir": {
                "K": K,
                "xi": c.xi,
                "D": [c.k1, c.k2, c.p1, c.p2],
                "image_size": [W, H],
            },
        }


def _result(sol, ids, dets, obj, model, size, rim, rejected, names, choice=None, warnings=()):
    n_i = len(PARAMS[model])
    intr = intrinsics_of(sol.x, model)
    cam = fitted_camera(intr, size, rim)
    per = _per_view(sol, [dets[i] for i in ids])
    n_used = sum(int(np.isfinite(dets[i][:, 0]).sum()) for i in ids)
    rms = float(np.sqrt(np.sum(sol.fun**2) / max(1, n_used)))
    views = [
        {
            "image": names[i],
            "rms_px": float(r),
            "corners": [None if np.isnan(c[0]) else [float(c[0]), float(c[1])] for c in dets[i]],
        }
        for i, r in zip(ids, per, strict=True)
    ]
    used = {names[i] for i in ids}
    gone = {r["image"] for r in rejected}
    rejected = rejected + [
        {"image": n, "rms_px": None, "reason": "board not found"}
        for n in names
        if n not in used and n not in gone
    ]
    std, corr, cov = _uncertainty(sol, model, 2 * n_used)
    warnings = list(warnings)
    if rim is not None and not rim.found:
        warnings.append(
            f"mirror rim not measured in the images: the valid mask is the frame's inscribed "
            f"circle, centre ({rim.center[0]:.1f}, {rim.center[1]:.1f}) radius "
            f"{rim.radius:.1f} px; give --center X,Y --radius R to set it"
        )
    s_c = max(std["cx"], std["cy"])
    if s_c > CENTRE_WARN_PX:
        warnings.append(
            f"principal point poorly determined: +-({std['cx']:.2f}, {std['cy']:.2f}) px "
            "(1 sigma); add views spread all around the mirror, near its rim and its centre"
        )
    nd = {}
    if abs(corr.get("xi_k1", 0.0)) > XI_K1_CORR:
        why = (
            f"xi and k1 trade (correlation {corr['xi_k1']:.4f}): these images do not determine "
            "xi, eps, f or k1 apart (the projection they give together is determined); add "
            "views nearer the mirror's rim and centre, or fit --model ideal if the lens has "
            "no distortion"
        )
        nd = {k: why for k in VALLEY}
        std = {k: None if k in nd else v for k, v in std.items()}  # no sigma for a non-value
        warnings.append(f"not determined: {why}")
    poses = [(q[:3].tolist(), q[3:].tolist()) for q in sol.x[n_i:].reshape(-1, 6)]
    return Calibration(cam, model, rms, std, views, rejected, rim, warnings, poses, cov, nd, choice)
