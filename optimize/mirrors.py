r"""Mirrors a user can buy: manufacturable limits and catalogues, as design constraints.

A hyperboloidal mirror is fixed by its eccentricity ``eps``, its rim radius ``r`` and the
vertex-to-focus scale ``c`` (the pinhole sits at ``2c`` from the inner focus). With the
pinhole seeing the rim at ``tau_max`` (the lens fills the image with the mirror, as
:mod:`scenes.camera` assumes), ``c`` is ``r`` times a factor of ``eps`` and ``tau_max``:

.. math:: c = \varepsilon a,\qquad
          a = \frac{r\,(1 + \varepsilon\cos\phi_{max})}{(\varepsilon^2 - 1)\sin\phi_{max}}

(:attr:`scenes.camera.OmniCamera.a`). E (Theorem 2) does not depend on the size, only on
``eps``, ``tau_max`` and the image; the size matters to whoever machines or orders the
mirror and mounts the camera.

**Limits** (:class:`MirrorLimits`, on by default): ``eps`` in ``[eps_min, eps_max]``, the rim
radius in ``[rim_min, rim_max]`` and ``2c`` in ``[two_c_min, two_c_max]`` (metres). Theorem 1
designs the largest ``eps`` whose view holds a placement's cone; a smaller one holds it too
(a wider view, coarser pixels), so the search takes the largest ``eps`` within the limits
whose size can be met (the room's rim radius when it can, else the nearest that can), and
drops the placement if none can. A design method that cannot honour them (the regular
methods design ``eps`` in closed form) refuses a design outside them with one line.

**Catalogue** (:func:`load_catalogue`): mirrors that exist, each ``name``, ``eccentricity``,
``rim_radius`` and ``c`` (metres), ``price`` optional. A catalogue mirror fixes
``tau_max`` too (the lens is chosen so that the rim fills the image):
``tan tau_max = r / (2c - z_rim)``. Each placement becomes one candidate per catalogue
mirror whose view holds its cone, so every search picks from what exists.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from scenes.camera import phi_from_tau
from scenes.errors import InputError


@dataclass(frozen=True)
class MirrorLimits:
    """What can be made: eccentricity, rim radius (m) and pinhole distance 2c (m) ranges.

    The defaults hold every shipped room's design (eps 1.6-2.1, rim 30 mm, 2c 47-59 mm)
    and refuse what nobody builds for an omni-camera: a nearly flat mirror (eps 10 views
    only 6 deg beyond a bare 60 deg lens; the held-back point-file room asked for 330) or
    one under 5 mm or over 250 mm in rim radius, or with the pinhole under 10 mm or over
    1 m from the focus.
    """

    eps_min: float = 1.05
    eps_max: float = 10.0
    rim_min: float = 0.005
    rim_max: float = 0.25
    two_c_min: float = 0.01
    two_c_max: float = 1.0

    def __post_init__(self):
        for lo, hi, what in (
            (self.eps_min, self.eps_max, "eccentricity"),
            (self.rim_min, self.rim_max, "rim radius"),
            (self.two_c_min, self.two_c_max, "2c"),
        ):
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise InputError(f"mirror limits: {what} range must be 0 < min <= max")
        if self.eps_min <= 1.0:
            raise InputError("mirror limits: eccentricity must stay above 1 (a hyperbola)")

    def as_dict(self) -> dict:
        return {
            "eccentricity": [self.eps_min, self.eps_max],
            "rim_radius_m": [self.rim_min, self.rim_max],
            "two_c_m": [self.two_c_min, self.two_c_max],
        }


def c_per_rim(eps, tau):
    """c / rim radius of the mirror ``eps`` whose rim the pinhole sees at ``tau`` (array)."""
    eps = np.asarray(eps, dtype=float)
    phi = np.asarray(phi_from_tau(eps, tau), dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = (1.0 + eps * np.cos(phi)) / ((eps * eps - 1.0) * np.sin(phi))
    return eps * a


def tau_of_mirror(eps: float, rim: float, c: float) -> float:
    """The pinhole half-angle at which a mirror (eps, rim radius, c) shows its rim from 2c."""
    a = c / eps
    b = a * math.sqrt(eps * eps - 1.0)
    z_rim = c - a * math.sqrt(1.0 + (rim / b) ** 2)
    return math.atan2(rim, 2.0 * c - z_rim)


def limit_eps(eps_view, tau: float, rim0: float, lim: MirrorLimits):
    """The mirror each placement gets under ``lim``: from Theorem 1's ``eps_view`` (the view
    that just holds its cone), the largest eps <= it within the limits whose size fits,
    with its rim radius (the room's ``rim0`` when it fits). Returns ``(eps, rim, reason)``,
    arrays over placements; NaN and a reason string where none fits (``""`` where one does)."""
    ev = np.asarray(eps_view, dtype=float)
    k_lo = lim.two_c_min / (2.0 * lim.rim_max)  # c / rim must lie in [k_lo, k_hi]
    k_hi = lim.two_c_max / (2.0 * lim.rim_min)
    # the smallest eps the pinhole can use at all: its edge ray must meet the mirror
    e_floor = max(lim.eps_min, (1.0 + 1e-9) / math.cos(tau))
    hi = np.minimum(ev, lim.eps_max)
    reason = np.full(ev.shape, "", dtype=object)
    reason[~np.isfinite(ev)] = "no mirror"
    reason[np.isfinite(ev) & (ev < e_floor)] = "eccentricity below the limit"
    ok = reason == ""
    k = np.where(ok, c_per_rim(np.where(ok, hi, 2.0), tau), np.nan)
    # c / rim grows with eps (0 at eps = 1 / cos tau): too large a c / rim needs a smaller
    # eps (bisection), too small a one cannot be helped
    reason[ok & (k < k_lo)] = "mirror size outside the limits"
    need_lower = ok & (k > k_hi)
    if need_lower.any():
        idx = np.nonzero(need_lower)[0]
        if c_per_rim(e_floor, tau) > k_hi:
            reason[idx] = "mirror size outside the limits"
        else:
            lo_e = np.full(len(idx), e_floor)
            hi_e = hi[idx].copy()
            for _ in range(80):
                mid = 0.5 * (lo_e + hi_e)
                small = c_per_rim(mid, tau) <= k_hi
                lo_e, hi_e = np.where(small, mid, lo_e), np.where(small, hi_e, mid)
            hi[idx] = lo_e
            reason[idx[lo_e < lim.eps_min]] = "mirror size outside the limits"
    ok = reason == ""
    eps = np.where(ok, hi, np.nan)
    k = c_per_rim(np.where(ok, eps, 2.0), tau)
    with np.errstate(invalid="ignore", divide="ignore"):
        r_lo = np.maximum(lim.rim_min, lim.two_c_min / (2.0 * k))
        r_hi = np.minimum(lim.rim_max, lim.two_c_max / (2.0 * k))
    rim = np.where(ok, np.clip(rim0, r_lo, r_hi), np.nan)
    return eps, rim, reason


# ------------------------------------------------------------------ catalogues
class _Entry(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    name: str = Field(min_length=1)
    eccentricity: float = Field(gt=1.0)
    rim_radius: float = Field(gt=0.0)
    c: float = Field(gt=0.0)
    price: float | None = Field(default=None, ge=0.0)
    source: str | None = None


class _Catalogue(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    source: str | None = None
    mirror: list[_Entry] = Field(min_length=1)


@dataclass(frozen=True)
class CatalogueMirror:
    """One mirror that exists: eccentricity, rim radius and c (metres), the lens half-angle
    that shows its rim from 2c, its view, and its price (None if not given)."""

    name: str
    eccentricity: float
    rim_radius: float
    c: float
    tau_max: float
    phi_max: float
    price: float | None = None


def load_catalogue(path) -> list[CatalogueMirror]:
    """A mirror catalogue (TOML: ``[[mirror]]`` tables with ``name``, ``eccentricity``,
    ``rim_radius``, ``c``, optional ``price`` and ``source``); one-line error otherwise."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"cannot read mirror catalogue {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"mirror catalogue {path}: {exc}") from None
    try:
        cat = _Catalogue.model_validate(_ints_to_floats(data))
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(x) for x in err["loc"])
        raise InputError(f"mirror catalogue {path}: {where}: {err['msg']}") from None
    names = [m.name for m in cat.mirror]
    if len(set(names)) != len(names):
        raise InputError(f"mirror catalogue {path}: mirror names must be unique")
    out = []
    for m in cat.mirror:
        tau = tau_of_mirror(m.eccentricity, m.rim_radius, m.c)
        if m.eccentricity <= 1.0 / math.cos(tau):
            raise InputError(f"mirror catalogue {path}: {m.name}: no pinhole at 2c sees its rim")
        phi = float(phi_from_tau(m.eccentricity, tau))
        out.append(CatalogueMirror(m.name, m.eccentricity, m.rim_radius, m.c, tau, phi, m.price))
    return out


def _ints_to_floats(data):
    """TOML integers where floats are meant (``c = 1``) are floats; strict types otherwise."""
    if isinstance(data, dict):
        return {k: _ints_to_floats(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_ints_to_floats(v) for v in data]
    if isinstance(data, int) and not isinstance(data, bool):
        return float(data)
    return data


@dataclass(frozen=True)
class MirrorSpec:
    """The mirror constraints of a design: the limits (always) and, optionally, a catalogue
    to pick every camera's mirror from."""

    limits: MirrorLimits = MirrorLimits()
    catalogue: tuple[CatalogueMirror, ...] | None = None

    def as_dict(self) -> dict:
        d = {"limits": self.limits.as_dict()}
        if self.catalogue is not None:
            d["catalogue"] = [m.name for m in self.catalogue]
        return d
