"""Sections of the dataset spec (:mod:`omnistereo.dataset.spec`): the strict base model and
the range check every section shares, and the two largest sections, ``[lighting]`` and
``[sensor]`` (see docs/datasets-lighting.md and docs/datasets-optics.md for every key)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from scenes.inputs import Bool, Int, Num

Range = Num | tuple[Num, Num]
IntRange = Int | tuple[Int, Int]


def _check_range(v, what, lo=None, hi=None):
    a, b = (v, v) if not isinstance(v, tuple) else v
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{what} must be finite")
    if a > b:
        raise ValueError(f"{what}: range [lo, hi] needs lo <= hi, got [{a}, {b}]")
    if lo is not None and a < lo:
        raise ValueError(f"{what} must be >= {lo}, got {a}")
    if hi is not None and b > hi:
        raise ValueError(f"{what} must be <= {hi}, got {b}")


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid")


class LightingSection(_S):
    mode: Literal["emitter", "path"] = "emitter"
    lights: IntRange = (1, 3)
    power: Range = (2.0, 5.0)
    max_depth: Int = Field(default=6, ge=1, le=64)
    #: ``emitter`` mode: render the ``lights`` (ceiling panels of radiance ``power``) as
    #: visible emitters too — bright, saturating patches as real ceiling lights give; the
    #: scene stays self-lit (``path`` mode always shows its lights)
    visible_lights: Bool = False
    #: each light's half side, a fraction of the room's smaller horizontal side
    light_size: tuple[Num, Num] = (0.1, 0.25)
    #: windows: bright panels in the side walls, part of the one light mesh (``power``)
    windows: IntRange = 0
    #: ``path`` mode: the Monte Carlo noise a sample is rendered to, the relative standard
    #: error of a pixel's radiance (median over the lit pixels); rounds of ``spp`` samples
    #: are added until the estimate (from the rounds' spread) is at most this, or
    #: ``max_spp`` is reached (None: one round of ``spp``)
    path_noise: Num | None = Field(default=None, gt=0.0, le=1.0)
    max_spp: Int = Field(default=1024, ge=1, le=65536)
    # --- physical light (``path`` mode; render.lights) ---
    #: the ceiling lights: ``flat`` (bare emitting panels) or ``troffer`` (the panel as an
    #: emitting diffuser recessed in a white housing below the ceiling)
    fixture: Literal["flat", "troffer"] = "flat"
    #: what a window is: ``panel`` (a bright panel in the wall) or ``sunsky`` (an opening
    #: cut in the wall with a reveal and a frame, Mitsuba's sunsky outside)
    outside: Literal["panel", "sunsky"] = "panel"
    #: pendant lamps (cord, conical shade, visible bulb and a ``spot`` aimed down), each
    #: of ``lamp_power`` on-axis intensity (W sr^-1 nm^-1; 0.01 is a 60 W bulb's)
    lamps: IntRange = 0
    lamp_power: Range = 0.01
    #: the sun for ``outside = "sunsky"``: elevation (azimuth uniform), sky turbidity, and
    #: scales of the sun's and the sky's radiance (sun_scale = 0: an overcast sky)
    sun_elevation_deg: Range = (15.0, 60.0)
    turbidity: Range = (2.0, 5.0)
    sun_scale: Range = 1.0
    sky_scale: Range = 1.0
    #: exposure of the rendered radiance before the sensor: ``none`` (as rendered),
    #: ``auto`` (a gain that puts the ``metering`` level of the valid pixels' luma at
    #: ``target``, per camera), ``ev100`` (stated: ``ev100`` at ISO 100, see
    #: render.lights.ev100_gain)
    exposure: Literal["none", "auto", "ev100"] = "none"
    target: float = Field(default=0.18, gt=0.0, le=1.0)
    metering: Literal["median", "mean"] = "median"
    ev100: Range = 7.0

    @model_validator(mode="after")
    def _ok(self):
        physical = {
            "fixture": self.fixture != "flat",
            "outside": self.outside != "panel",
            "lamps": self.lamps != 0,
            "exposure": self.exposure != "none",
        }
        used = [k for k, v in physical.items() if v]
        if used and self.mode != "path":
            raise ValueError(f"{', '.join(used)} apply to mode = 'path' (physical light)")
        if self.exposure != "ev100" and self.ev100 != 7.0:
            raise ValueError("ev100 applies to exposure = 'ev100'")
        if self.exposure != "auto" and (self.target != 0.18 or self.metering != "median"):
            raise ValueError("target and metering apply to exposure = 'auto'")
        _check_range(self.lamps, "lamps", 0, 16)
        _check_range(self.lamp_power, "lamp_power", 0.0, 1e6)
        _check_range(self.sun_elevation_deg, "sun_elevation_deg", 0.5, 90.0)
        _check_range(self.turbidity, "turbidity", 1.0, 10.0)
        _check_range(self.sun_scale, "sun_scale", 0.0, 1e3)
        _check_range(self.sky_scale, "sky_scale", 0.0, 1e3)
        _check_range(self.ev100, "ev100", -10.0, 25.0)
        if self.path_noise is not None and self.mode != "path":
            raise ValueError("path_noise applies to mode = 'path' (emitter renders are noise-free)")
        if self.max_spp != 1024 and self.path_noise is None:
            raise ValueError("max_spp applies with path_noise (it caps the rounds)")
        _check_range(self.lights, "lights", 0, 16)
        _check_range(self.power, "power", 0.0, 1e6)
        _check_range(self.light_size, "light_size", 0.001, 0.5)
        _check_range(self.windows, "windows", 0, 16)
        return self


class SensorSection(_S):
    noise_sigma: Range = 0.0  # additive Gaussian, fraction of full scale
    photons: Range | None = None  # full-scale photon count (Poisson noise); None: off
    blur_sigma_px: Range = 0.0
    #: radial defocus: the blur's sigma grows by this at the rim, as (r / R)^2 (None: off)
    defocus_px: Range | None = None
    vignetting: Range = 0.0  # relative loss of brightness at the rim
    exposure: Range = 1.0  # gain on the rendered radiance before noise and clipping
    #: Poisson-Gaussian sensor in 8-bit DN: ``gain_dn`` DN per electron (shot noise at
    #: 255 / gain_dn electrons full scale) and ``read_noise_dn`` DN of Gaussian read noise
    #: (the same steps as ``photons`` / ``noise_sigma``, stated as a camera's data sheet)
    gain_dn: Range | None = None
    read_noise_dn: Range | None = None
    monochrome: Bool = False  # one channel (Rec. 709 luma of the radiance), 1-channel images
    #: the mirror's edge as real frames show it: a defocused step between the scene and the
    #: housing, ``rim_soft_px`` (10-90 % width, px) wide, half-way on the rim circle; a
    #: housing ring of ``housing_dn`` (8-bit DN) ``housing_width_px`` wide outside it (None:
    #: a hard 1 px edge on black)
    rim_soft_px: Range | None = None
    housing_dn: Range | None = None
    housing_width_px: Range = 0.0
    jpeg_quality: Int = Field(default=95, ge=1, le=100)  # for outputs "jpeg"
    encoding: Literal["linear", "srgb", "gamma"] = "linear"
    #: ``encoding = "gamma"``: the tone curve's exponent (written value = signal^(1/gamma))
    gamma: Range = 2.2
    # --- optics and sensor realism (docs/datasets-optics.md); every key off by default.
    # Camera properties (mirror, lens, sensor, housing) are drawn once per camera from the
    # dataset seed and the camera's place in the rig, the same in every sample
    #: the mirror's figure error: Gaussian sigma (px) added at the rim along the radius and
    #: along the circle (tangential), growing as (r / R)^2 from 0 at the centre
    mirror_blur_px: tuple[Range, Range] | None = None
    dust: IntRange | None = None  # dust specks on the mirror (soft dark blobs, 1-4 px)
    smudges: IntRange | None = None  # faint large smudges on the mirror (15-60 px)
    #: natural vignetting of the camera's lens: cos^4 of the field angle, the rim circle
    #: seen at half this angle (the pinhole's viewing angle; ``"camera"``: each designed
    #: camera's own ``perspective_fov_deg``)
    cos4_fov_deg: Range | Literal["camera"] | None = None
    #: mechanical vignetting: the lens barrel clips the aperture, a loss of this fraction at
    #: the rim, rising smoothly from ``mech_vignetting_start`` (fraction of the radius)
    mech_vignetting: Range | None = None
    mech_vignetting_start: Num = Field(default=0.7, ge=0.0, lt=1.0)
    #: bloom / glare: this fraction of every pixel's light spread by a long-tailed PSF
    #: (1 / (1 + (r / bloom_radius_px)^2)^1.5), on the linear radiance before clipping
    bloom: Range | None = None
    bloom_radius_px: Range = 4.0
    #: lateral chromatic aberration: red imaged this many px further out at the rim, blue as
    #: much further in (a radial scale per channel; 0 at the centre; colour sensors)
    chromatic_px: Range | None = None
    prnu: Range | None = None  # fixed pixel gain non-uniformity, relative std
    dsnu_dn: Range | None = None  # fixed dark-signal non-uniformity, std in 8-bit DN
    #: motion blur: the rig turning about each camera's optical axis by this angle during
    #: the exposure (degrees, drawn per sample; an image rotation about the mirror's centre)
    motion_blur_deg: Range | None = None
    #: the housing graded: its level (8-bit DN) ``housing_grade_px`` out from the rim,
    #: reached smoothly from ``housing_dn`` at the rim
    housing_outer_dn: Range | None = None
    housing_grade_px: Range = 120.0
    #: the housing textured: relative amplitude of a fixed, radially streaked texture
    housing_texture: Range | None = None
    #: a glass tube's reflection: this fraction of the scene at the rim smeared radially
    #: out into the housing (fading over ``housing_grade_px``)
    housing_reflect: Range | None = None
    #: the rim holder: a ring of ``holder_dn`` (8-bit DN) ``holder_width_px`` wide just
    #: outside the mirror
    holder_dn: Range | None = None
    holder_width_px: Range = 6.0

    @model_validator(mode="after")
    def _ok(self):
        self._optics_ok()
        _check_range(self.noise_sigma, "noise_sigma", 0.0, 1.0)
        if self.photons is not None:
            _check_range(self.photons, "photons", 1.0, 1e9)
        _check_range(self.blur_sigma_px, "blur_sigma_px", 0.0, 50.0)
        if self.defocus_px is not None:
            _check_range(self.defocus_px, "defocus_px", 0.0, 50.0)
        _check_range(self.vignetting, "vignetting", 0.0, 1.0)
        _check_range(self.exposure, "exposure", 1e-3, 1e3)
        if self.gain_dn is not None:
            if self.photons is not None:
                raise ValueError("give photons or gain_dn (both set the shot noise), not both")
            _check_range(self.gain_dn, "gain_dn", 1e-6, 255.0)
        if self.rim_soft_px is not None:
            _check_range(self.rim_soft_px, "rim_soft_px", 0.0, 1000.0)
        if self.housing_dn is not None:
            _check_range(self.housing_dn, "housing_dn", 0.0, 255.0)
        _check_range(self.housing_width_px, "housing_width_px", 0.0, 1000.0)
        _check_range(self.gamma, "gamma", 0.2, 5.0)
        if self.gamma != 2.2 and self.encoding != "gamma":
            raise ValueError("gamma applies to encoding = 'gamma'")
        if self.read_noise_dn is not None:
            if self.noise_sigma != 0.0:
                raise ValueError("give noise_sigma or read_noise_dn, not both")
            _check_range(self.read_noise_dn, "read_noise_dn", 0.0, 255.0)
        return self

    def _optics_ok(self):
        if self.mirror_blur_px is not None:
            for k, r in zip(("radial", "tangential"), self.mirror_blur_px, strict=True):
                _check_range(r, f"mirror_blur_px {k}", 0.0, 50.0)
        for k, lo, hi in (
            ("dust", 0, 10_000),
            ("smudges", 0, 100),
            ("cos4_fov_deg", 0.0, 170.0),
            ("mech_vignetting", 0.0, 1.0),
            ("bloom", 0.0, 0.5),
            ("chromatic_px", -10.0, 10.0),
            ("prnu", 0.0, 0.5),
            ("dsnu_dn", 0.0, 50.0),
            ("motion_blur_deg", 0.0, 90.0),
            ("housing_outer_dn", 0.0, 255.0),
            ("housing_texture", 0.0, 1.0),
            ("housing_reflect", 0.0, 1.0),
            ("holder_dn", 0.0, 255.0),
        ):
            if getattr(self, k) not in (None, "camera"):
                _check_range(getattr(self, k), k, lo, hi)
        _check_range(self.bloom_radius_px, "bloom_radius_px", 0.1, 200.0)
        _check_range(self.housing_grade_px, "housing_grade_px", 1.0, 5000.0)
        _check_range(self.holder_width_px, "holder_width_px", 0.0, 1000.0)
        set_ = self.model_fields_set
        for k, needs in (
            ("bloom_radius_px", "bloom"),
            ("mech_vignetting_start", "mech_vignetting"),
            ("housing_grade_px", "housing_outer_dn' or 'housing_reflect"),
            ("holder_width_px", "holder_dn"),
        ):
            if k in set_ and all(getattr(self, n) is None for n in needs.split("' or '")):
                raise ValueError(f"{k} applies with {needs}")
        for k in ("housing_outer_dn", "housing_texture", "housing_reflect", "holder_dn"):
            if getattr(self, k) is not None and self.housing_dn is None:
                raise ValueError(f"{k} needs housing_dn (the housing it grades)")
        if self.chromatic_px is not None and self.monochrome:
            raise ValueError("chromatic_px applies to colour sensors (monochrome = false)")
