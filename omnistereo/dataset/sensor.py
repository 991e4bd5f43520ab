"""The sensor model: vignetting, blur or radial defocus, photon and additive noise, sRGB or
linear encoding, quantization (linear radiance in, sensor signal and integer images out);
with the optics keys (docs/datasets-optics.md) also the mirror's figure error and dust,
natural and mechanical vignetting, bloom, lateral chromatic aberration, fixed-pattern noise,
motion blur and a graded, textured housing with its rim holder."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from omnistereo.dataset.spec import SensorSection, _i, _u
from scenes.errors import InputError

# --- sensor model ----------------------------------------------------------------------


def srgb_encode(x: np.ndarray) -> np.ndarray:
    """Linear [0, 1] -> sRGB-encoded [0, 1] (IEC 61966-2-1)."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(y: float) -> float:
    """sRGB-encoded [0, 1] -> linear (the inverse of :func:`srgb_encode`)."""
    y = min(max(float(y), 0.0), 1.0)
    return y / 12.92 if y <= 0.04045 else ((y + 0.055) / 1.055) ** 2.4


def encode(x: np.ndarray, encoding: str, gamma: float | None = None) -> np.ndarray:
    """Linear [0, 1] -> the written image's encoding: ``linear`` (as is), ``srgb``
    (IEC 61966-2-1) or ``gamma`` (a plain power law, x^(1/gamma): a camera's tone curve)."""
    if encoding == "srgb":
        return srgb_encode(x)
    if encoding == "gamma":
        return np.power(np.clip(x, 0.0, 1.0), 1.0 / float(gamma))
    return x


def decode_array(y: np.ndarray, encoding: str, gamma: float | None = None) -> np.ndarray:
    """:func:`decode` of an array (values in [0, 1])."""
    y = np.clip(np.asarray(y, dtype=np.float64), 0.0, 1.0)
    if encoding == "srgb":
        return np.where(y <= 0.04045, y / 12.92, ((y + 0.055) / 1.055) ** 2.4)
    if encoding == "gamma":
        return y ** float(gamma)
    return y


def decode(y: float, encoding: str, gamma: float | None = None) -> float:
    """The inverse of :func:`encode` for one value in [0, 1]."""
    if encoding == "srgb":
        return srgb_decode(y)
    if encoding == "gamma":
        return min(max(float(y), 0.0), 1.0) ** float(gamma)
    return float(y)


def sensor_params(rng, s: SensorSection) -> dict:
    p = {
        "noise_sigma": _u(rng, s.noise_sigma),
        "photons": None if s.photons is None else _u(rng, s.photons),
        "blur_sigma_px": _u(rng, s.blur_sigma_px),
        "vignetting": _u(rng, s.vignetting),
        "encoding": s.encoding,
    }
    exposure = _u(rng, s.exposure)  # drawn last: specs without them keep their draws
    if exposure != 1.0:
        p["exposure"] = exposure
    if s.gain_dn is not None:  # Poisson: 255 / gain electrons at full scale
        p["gain_dn"] = _u(rng, s.gain_dn)
        p["photons"] = 255.0 / p["gain_dn"]
    if s.read_noise_dn is not None:  # Gaussian read noise, DN of 255
        p["read_noise_dn"] = _u(rng, s.read_noise_dn)
        p["noise_sigma"] = p["read_noise_dn"] / 255.0
    if s.monochrome:
        p["monochrome"] = True
    if s.rim_soft_px is not None:
        p["rim_soft_px"] = _u(rng, s.rim_soft_px)
    if s.housing_dn is not None:
        p["housing_dn"] = _u(rng, s.housing_dn)
        p["housing_width_px"] = _u(rng, s.housing_width_px)
    if s.defocus_px is not None:
        p["defocus_px"] = _u(rng, s.defocus_px)
    if s.encoding == "gamma":
        p["gamma"] = _u(rng, s.gamma)
    if s.motion_blur_deg is not None:  # the rig's motion: per sample (drawn last)
        p["motion_blur_deg"] = _u(rng, s.motion_blur_deg)
    return p


#: entropy word of each camera's fixed properties (``SeedSequence([seed, this, k])`` for the
#: rig's camera ``k``): its mirror, lens, sensor and housing do not change between samples
CAMERA_ENTROPY = (1 << 40) + 1
#: the spec keys that are properties of a camera (drawn by :func:`camera_params`)
CAMERA_KEYS = (
    "mirror_blur_px",
    "dust",
    "smudges",
    "cos4_fov_deg",
    "mech_vignetting",
    "bloom",
    "chromatic_px",
    "prnu",
    "dsnu_dn",
    "housing_outer_dn",
    "housing_texture",
    "housing_reflect",
    "holder_dn",
)


def camera_params(s: SensorSection, seed: int, k: int, fov_deg: float | None = None) -> dict:
    """The fixed properties of the rig's camera ``k`` (its place in the rig) in a dataset of
    seed ``seed``: the optics keys that are set, drawn from their ranges once per camera (the
    same in every sample, different between cameras), and ``pattern_seed``, the seed of its
    fixed patterns (PRNU/DSNU maps, dust, housing texture). Empty when no such key is set.
    ``fov_deg``: the camera's ``perspective_fov_deg``, for ``cos4_fov_deg = "camera"``."""
    if all(getattr(s, n) is None for n in CAMERA_KEYS):
        return {}
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), CAMERA_ENTROPY, int(k)]))
    p: dict = {"pattern_seed": int(rng.integers(0, 2**62))}
    if s.mirror_blur_px is not None:
        p["mirror_blur_px"] = [_u(rng, s.mirror_blur_px[0]), _u(rng, s.mirror_blur_px[1])]
    for n in ("dust", "smudges"):
        if getattr(s, n) is not None:
            p[n] = _i(rng, getattr(s, n))
    for n in ("cos4_fov_deg", "chromatic_px", "prnu", "dsnu_dn", "housing_texture"):
        v = getattr(s, n)
        if v == "camera":  # the lens's own viewing angle
            if fov_deg is None:
                raise InputError('cos4_fov_deg = "camera" needs a designed camera (its fov)')
            p[n] = float(fov_deg)
        elif v is not None:
            p[n] = _u(rng, v)
    if s.mech_vignetting is not None:
        p["mech_vignetting"] = _u(rng, s.mech_vignetting)
        p["mech_vignetting_start"] = float(s.mech_vignetting_start)
    if s.bloom is not None:
        p["bloom"] = _u(rng, s.bloom)
        p["bloom_radius_px"] = _u(rng, s.bloom_radius_px)
    for n in ("housing_outer_dn", "housing_reflect"):
        if getattr(s, n) is not None:
            p[n] = _u(rng, getattr(s, n))
    if s.housing_outer_dn is not None or s.housing_reflect is not None:
        p["housing_grade_px"] = _u(rng, s.housing_grade_px)
    if s.holder_dn is not None:
        p["holder_dn"] = _u(rng, s.holder_dn)
        p["holder_width_px"] = _u(rng, s.holder_width_px)
    return p


#: blur levels between the centre's and the rim's sigma that radial defocus blends
DEFOCUS_LEVELS = 6


def _blur(x, sigma):
    import cv2

    if sigma <= 0:
        return x
    return cv2.GaussianBlur(x, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)


def _defocus(x, base, extra, circle):
    """Radially varying Gaussian blur, a stated approximation of a mirror's defocus (field
    curvature): sigma(r) = ``base`` + ``extra`` (r / R)^2 about the circle's centre (R its
    radius; beyond the rim ``base + extra``), blended linearly between
    :data:`DEFOCUS_LEVELS` uniformly blurred copies."""
    t = np.clip(_radius2_open(circle), 0.0, 1.0) * (DEFOCUS_LEVELS - 1)  # (r/R)^2 levels
    k = np.minimum(np.floor(t).astype(int), DEFOCUS_LEVELS - 2)
    w = t - k
    if x.ndim == 3:
        w = w[..., None]
    out = np.zeros_like(x)
    for j in range(DEFOCUS_LEVELS):
        sel = (k == j)[..., None] if x.ndim == 3 else k == j
        sel_next = (k == j - 1)[..., None] if x.ndim == 3 else k == j - 1
        if not (sel.any() or sel_next.any()):
            continue
        b = _blur(x, base + extra * j / (DEFOCUS_LEVELS - 1))
        out += np.where(sel, (1.0 - w) * b, 0.0) + np.where(sel_next, w * b, 0.0)
    return out


#: Rec. 709 luma weights (linear RGB -> one channel) of ``monochrome`` sensors
LUMA = (0.2126, 0.7152, 0.0722)


def apply_sensor(img: np.ndarray, p: dict, rng, inside: np.ndarray, circle=None) -> np.ndarray:
    """Linear radiance (H, W, 3) -> linear sensor signal in [0, 1] ((H, W) when
    ``monochrome``: Rec. 709 luma first): exposure (a gain), vignetting, Gaussian blur, photon
    (Poisson; ``gain_dn`` sets the count) and additive Gaussian noise (``read_noise_dn``), in
    that order; outside the rim stays 0. The optics keys, where ``p`` holds them (with
    :func:`camera_params`' fixed ones), come in physical order: mirror dust, the mirror's
    figure error and the rig's motion, lens vignetting, blur, chromatic aberration, the rim
    and housing, bloom (before clipping), PRNU (a gain before the shot noise), DSNU (an
    offset after the read noise). ``circle``: the mirror circle
    (:class:`omnistereo.dataset.frame.Circle`; None: the square image's inscribed circle),
    about which vignetting, the soft rim and the housing ring are drawn."""
    import cv2

    from omnistereo.dataset.frame import Circle

    x = np.array(img, dtype=np.float64)  # a copy: the steps below work in place
    if p.get("monochrome"):
        x = x @ np.array(LUMA)
    if circle is None:
        W = x.shape[0]
        circle = Circle(W, W, (W - 1) / 2.0, (W - 1) / 2.0, W / 2.0)
    if p.get("exposure", 1.0) != 1.0:
        x *= p["exposure"]
    if p.get("dust") or p.get("smudges"):
        x *= _per_channel(x, mirror_dust(p, circle))
    if p.get("mirror_blur_px") or p.get("motion_blur_deg"):
        x = polar_blur(x, circle, p.get("mirror_blur_px", (0.0, 0.0)), p.get("motion_blur_deg"))
    if p["vignetting"] > 0:
        v = 1.0 - p["vignetting"] * _radius2(circle)
        x *= v if x.ndim == 2 else v[..., None]
    if "cos4_fov_deg" in p or "mech_vignetting" in p:
        x *= _per_channel(x, lens_vignetting(p, circle))
    if p.get("defocus_px", 0.0) > 0:
        x = _defocus(x, p["blur_sigma_px"], p["defocus_px"], circle)
    elif p["blur_sigma_px"] > 0:
        x = cv2.GaussianBlur(x, (0, 0), p["blur_sigma_px"], borderType=cv2.BORDER_REPLICATE)
    if p.get("chromatic_px") and x.ndim == 3:
        x = chromatic(x, p["chromatic_px"], circle)
    keep = inside
    if "rim_soft_px" in p or "housing_dn" in p:
        x, keep = _rim_and_housing(x, p, inside, circle)
    if p.get("bloom"):
        x = bloom(x, p["bloom"], p["bloom_radius_px"])
    if p.get("prnu"):
        x *= 1.0 + p["prnu"] * fixed_normal(p["pattern_seed"], 1, x.shape)
    if p["photons"] is not None:
        x = rng.poisson(np.clip(x, 0, None) * p["photons"]) / p["photons"]
    if p["noise_sigma"] > 0:
        x += rng.normal(0.0, p["noise_sigma"], x.shape)
    if p.get("dsnu_dn"):
        x += p["dsnu_dn"] / 255.0 * fixed_normal(p["pattern_seed"], 2, x.shape)
    np.clip(x, 0.0, 1.0, out=x)
    x[~keep] = 0.0
    return x


#: a Gaussian edge's 10-90 % width over its sigma (2 x 1.2816)
EDGE_10_90 = 2.5631

#: the scene's least weight in a valid pixel near a soft rim (the rim's 10-90 % band's inner
#: end: pixels the housing blends into by more than 10 % are not valid)
RIM_VALID_WEIGHT = 0.9


def rim_sigma(p: dict) -> float:
    """The soft rim's Gaussian sigma (px) from its stated 10-90 % width (0: a hard edge)."""
    return float(p.get("rim_soft_px", 0.0)) / EDGE_10_90


def rim_valid_radius(p: dict, circle) -> float:
    """Pixels further than this from the circle's centre are not valid (px): the soft rim's
    band where the scene's weight falls below :data:`RIM_VALID_WEIGHT` (the circle's radius
    for a hard rim)."""
    from scipy.special import ndtri

    sig = rim_sigma(p)
    return circle.radius - (float(ndtri(RIM_VALID_WEIGHT)) * sig if sig > 0 else 0.0)


def _rim_and_housing(x, p, inside, circle):
    """The mirror's edge as a defocused step between the scene inside the rim circle and the
    housing ring outside it (``housing_dn`` out to ``housing_width_px``, black beyond): with
    ``rim_soft_px`` (the 10-90 % width; sigma = width / 2.563) the scene's weight falls as a
    Gaussian edge, Phi((R - r) / sigma), half-way on the rim circle (where
    :func:`calibrate.rim.find_rim` and a calibration's mask put it), and the ring's weight
    rises as its complement. A stated approximation: the scene is not blurred (its texture
    and noise stay as rendered), and beyond the rim, where nothing is rendered, it is the
    scene's value 1.5 px inside the rim on the same radius. Returns (signal, pixels kept by
    the noise steps)."""
    import cv2
    from scipy.special import ndtr

    R = circle.radius
    r = circle.radius_map()
    level = p.get("housing_dn", 0.0) / 255.0 if "housing_dn" in p else 0.0
    level = decode(level, p.get("encoding", "linear"), p.get("gamma"))  # stated encoded
    hw = p.get("housing_width_px", 0.0) if "housing_dn" in p else 0.0
    sig = rim_sigma(p)
    if any(k in p for k in ("housing_outer_dn", "housing_texture", "housing_reflect", "holder_dn")):
        level = housing_level(x, p, circle, sig)
    if sig <= 0:  # the hard edge
        ring = (r <= R + hw) & ~inside
        w_scene, w_ring = inside.astype(float), ring.astype(float)
        keep = inside | ring
    else:
        w_scene = ndtr((R - r) / sig)
        w_ring = ndtr((r - R) / sig) - ndtr((r - R - hw) / sig)
        keep = inside | (r <= R + max(hw, 4.0 * sig))
        out = keep & ~inside  # the scene extended outward along its radius
        if out.any():
            mu, mv = _inward_maps(circle)
            ext = cv2.remap(x.astype(np.float32), mu, mv, cv2.INTER_LINEAR)
            x = np.where(out[..., None] if x.ndim == 3 else out, ext, x)
    if x.ndim == 3:
        w_scene, w_ring = w_scene[..., None], w_ring[..., None]
        if np.ndim(level) == 2:
            level = level[..., None]
    return x * w_scene + level * w_ring, keep


@lru_cache(maxsize=8)
def _inward_maps(circle) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) float32 maps for ``cv2.remap``: each pixel's point 1.5 px inside the rim on
    its own radius (read-only; once per circle)."""
    yy, xx = np.mgrid[0 : circle.height, 0 : circle.width]
    k = (circle.radius - 1.5) / np.maximum(circle.radius_map(), 1e-9)
    mu = (circle.cx + (xx - circle.cx) * k).astype(np.float32)
    mv = (circle.cy + (yy - circle.cy) * k).astype(np.float32)
    mu.flags.writeable = mv.flags.writeable = False
    return mu, mv


@lru_cache(maxsize=8)
def _radius2_open(circle) -> np.ndarray:
    """(H, W) squared distance from the circle's centre in units of its radius (read-only)."""
    y, xx = np.mgrid[0 : circle.height, 0 : circle.width]
    r2 = ((xx - circle.cx) ** 2 + (y - circle.cy) ** 2) / circle.radius**2
    r2.flags.writeable = False
    return r2


@lru_cache(maxsize=8)
def _radius2(circle) -> np.ndarray:
    """(H, W) squared distance from the circle's centre in units of its radius, clipped to
    [0, 1] (read-only; once per circle)."""
    y, xx = np.mgrid[0 : circle.height, 0 : circle.width]
    r2 = np.clip(((xx - circle.cx) ** 2 + (y - circle.cy) ** 2) / circle.radius**2, 0, 1)
    r2.flags.writeable = False
    return r2


@lru_cache(maxsize=4)
def _rim(W: int) -> np.ndarray:
    """:func:`render.engine.rim_mask` once per image size (read-only)."""
    from render.engine import rim_mask

    m = rim_mask(W)
    m.flags.writeable = False
    return m


def quantize(x: np.ndarray, encoding: str, bits: int, gamma: float | None = None) -> np.ndarray:
    """Linear signal -> ``bits``-bit integers in ``encoding`` (:func:`encode`)."""
    y = encode(x, encoding, gamma)
    top = (1 << bits) - 1
    z = y * top
    np.rint(z, out=z)
    np.clip(z, 0, top, out=z)
    return z.astype(np.uint8 if bits == 8 else np.uint16)


# --- optics and sensor realism (docs/datasets-optics.md) ------------------------------------


def _per_channel(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    return m[..., None] if x.ndim == 3 and m.ndim == 2 else m


@lru_cache(maxsize=8)
def _fixed_normal(seed: int, j: int, shape: tuple) -> np.ndarray:
    a = np.random.default_rng([int(seed), int(j)]).standard_normal(shape, dtype=np.float32)
    a.flags.writeable = False  # float32: a 3-camera rig's two patterns in ~20 MB
    return a


def fixed_normal(seed: int, j: int, shape) -> np.ndarray:
    """A camera's fixed pattern ``j`` (1: PRNU, 2: DSNU): standard normal per pixel and
    channel from its ``pattern_seed`` alone, so every frame of the camera has the same one
    (read-only; cached)."""
    return _fixed_normal(int(seed), int(j), tuple(int(n) for n in shape))


def lens_vignetting(p: dict, circle) -> np.ndarray:
    """(H, W) relative illumination of the camera's lens: natural vignetting cos^4 of the
    field angle (the rim circle at half ``cos4_fov_deg``: 1 / (1 + rho^2 tan^2)^2, rho = r / R)
    times mechanical vignetting, a loss of ``mech_vignetting`` at the rim rising as a
    smoothstep from ``mech_vignetting_start`` R (1 beyond the rim stays at the rim's)."""
    rho2 = _radius2(circle)
    v = np.ones(circle.shape)
    if "cos4_fov_deg" in p:
        t = np.tan(np.radians(p["cos4_fov_deg"]) / 2.0)
        v = v / (1.0 + rho2 * t * t) ** 2
    if "mech_vignetting" in p:
        s0 = p["mech_vignetting_start"]
        u = np.clip((np.sqrt(rho2) - s0) / (1.0 - s0), 0.0, 1.0)
        v = v * (1.0 - p["mech_vignetting"] * u * u * (3.0 - 2.0 * u))
    return v


def mirror_dust(p: dict, circle) -> np.ndarray:
    """(H, W) transmission of the dust on the mirror: ``dust`` specks (defocused dark blobs,
    sigma 0.6-2 px, 10-50 % deep) and ``smudges`` (elliptic, sigma 8-30 px, 2-6 % deep),
    uniform over the mirror's disc, from the camera's ``pattern_seed`` (fixed)."""
    rng = np.random.default_rng([int(p["pattern_seed"]), 3])
    H, W = circle.shape
    logt = np.zeros((H, W))
    blobs = []
    for n, sig, depth, aspect in (
        (p.get("dust", 0), (0.6, 2.0), (0.1, 0.5), (0.7, 1.0)),
        (p.get("smudges", 0), (8.0, 30.0), (0.02, 0.06), (0.3, 1.0)),
    ):
        for _ in range(int(n)):
            rr = circle.radius * 0.98 * np.sqrt(rng.uniform())
            th = rng.uniform(0.0, 2.0 * np.pi)
            s = rng.uniform(*sig)
            blobs.append(
                (circle.cx + rr * np.cos(th), circle.cy + rr * np.sin(th), s,
                 s * rng.uniform(*aspect), rng.uniform(0.0, np.pi), rng.uniform(*depth))
            )  # fmt: skip
    for bx, by, sa, sb, ang, depth in blobs:  # one window per blob (not per pixel)
        h = int(np.ceil(3.5 * sa))
        x0, x1 = max(int(bx) - h, 0), min(int(bx) + h + 2, W)
        y0, y1 = max(int(by) - h, 0), min(int(by) + h + 2, H)
        if x0 >= x1 or y0 >= y1:
            continue
        yy, xx = np.mgrid[y0:y1, x0:x1]
        c, s_ = np.cos(ang), np.sin(ang)
        u = (xx - bx) * c + (yy - by) * s_
        w = -(xx - bx) * s_ + (yy - by) * c
        g = np.exp(-0.5 * ((u / sa) ** 2 + (w / sb) ** 2))
        logt[y0:y1, x0:x1] += np.log1p(-depth * g)
    logt[circle.radius_map() > circle.radius] = 0.0  # dust lies on the mirror
    return np.exp(logt)


#: blur levels between the centre and the rim that the mirror's figure-error blur blends
MIRROR_LEVELS = 6


@lru_cache(maxsize=8)
def _polar_maps(circle):
    """Maps between the image and a polar image of the mirror's disc (rows: angle, n_t of
    them, ~1 px apart at the rim; columns: radius, 1 px apart, 0..R): the forward maps
    (n_t, n_r) and the inverse maps (H, W) into the polar image with its first row repeated
    at the end (the angle wraps). Read-only, once per circle."""
    R = circle.radius
    n_r = int(np.ceil(R)) + 1
    n_t = int(4 * np.ceil(2.0 * np.pi * R / 4.0))
    dr = R / (n_r - 1)
    th = 2.0 * np.pi * np.arange(n_t) / n_t
    rr = dr * np.arange(n_r)
    fu = (circle.cx + np.cos(th)[:, None] * rr[None, :]).astype(np.float32)
    fv = (circle.cy + np.sin(th)[:, None] * rr[None, :]).astype(np.float32)
    yy, xx = np.mgrid[0 : circle.height, 0 : circle.width]
    dx, dy = xx - circle.cx, yy - circle.cy
    iu = (np.hypot(dx, dy) / dr).astype(np.float32)
    iv = (np.mod(np.arctan2(dy, dx), 2.0 * np.pi) * n_t / (2.0 * np.pi)).astype(np.float32)
    for a in (fu, fv, iu, iv):
        a.flags.writeable = False
    return fu, fv, iu, iv, n_t, n_r


def _wrap_rows(P, pad):
    return np.concatenate([P[-pad:], P, P[:pad]], axis=0) if pad else P


def polar_blur(x: np.ndarray, circle, mirror_px=(0.0, 0.0), motion_deg=None) -> np.ndarray:
    """Blur over the mirror's disc in polar coordinates: the rig's rotation about the optical
    axis by ``motion_deg`` during the exposure (a box along the circle, the same angle at
    every radius: the image of a central camera turning about its axis) and the mirror's
    figure error, a Gaussian of sigma ``mirror_px`` = (radial, tangential) at the rim times
    (r / R)^2 (astigmatic: the two differ), blended between :data:`MIRROR_LEVELS` levels.
    Normalized over the frame's pixels (a frame that cuts the circle does not darken its
    edge) and added as the blurred-minus-sharp difference, so the polar resampling's own
    smoothing does not reach the image; outside the disc nothing changes."""
    import cv2

    fu, fv, iu, iv, n_t, n_r = _polar_maps(circle)
    x32 = x.astype(np.float32)
    P = cv2.remap(x32, fu, fv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    ones = np.ones(circle.shape, np.float32)
    M = cv2.remap(ones, fu, fv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    PM = P * (M[..., None] if P.ndim == 3 else M)  # the frame's pixels, weighted
    sr, st = (float(v) for v in mirror_px)
    box = 0 if not motion_deg else float(motion_deg) / 360.0 * n_t  # rows
    pad = int(np.ceil(box / 2 + 4.0 * st * n_t / (2.0 * np.pi * circle.radius))) + 2

    def motion(a):
        if box <= 0:
            return a
        h = int(np.ceil(box / 2))
        k = np.ones(2 * h + 1)
        k[[0, -1]] = 0.5 * (box - (2 * h - 1)) if box > 2 * h - 1 else 0.0
        k = (k / k.sum()).astype(np.float32)
        b = _wrap_rows(a, pad)
        b = cv2.sepFilter2D(b, -1, np.ones(1, np.float32), k, borderType=cv2.BORDER_REFLECT)
        return b[pad:-pad] if pad else b

    num, den = motion(PM), motion(M)
    if sr > 0 or st > 0:
        rho = np.arange(n_r) / (n_r - 1)
        t = rho * (MIRROR_LEVELS - 1)
        kk = np.minimum(np.floor(t).astype(int), MIRROR_LEVELS - 2)
        w = t - kk
        outs = []
        for a in (num, den):
            acc = np.zeros_like(a)
            for j in range(MIRROR_LEVELS):
                f = j / (MIRROR_LEVELS - 1)  # rho of level j
                s_r = sr * f * f
                s_rows = st * f * n_t / (2.0 * np.pi * circle.radius)  # st f^2 / (2 pi r / n_t)
                if s_r > 0.05 or s_rows > 0.05:
                    b = cv2.GaussianBlur(
                        _wrap_rows(a, pad), (0, 0), sigmaX=max(s_r, 1e-3),
                        sigmaY=max(s_rows, 1e-3), borderType=cv2.BORDER_REFLECT,
                    )[pad : pad + n_t]  # fmt: skip
                else:
                    b = a
                wj = np.where(kk == j, 1.0 - w, 0.0) + np.where(kk == j - 1, w, 0.0)
                wj = wj.astype(np.float32)
                acc += b * (wj[None, :, None] if a.ndim == 3 else wj[None, :])
            outs.append(acc)
        num, den = outs
    if P.ndim == 3:
        M, den = M[..., None], den[..., None]
    ok = M > 0.5
    delta = np.where(ok, num / np.maximum(den, 1e-6) - PM / np.maximum(M, 1e-6), 0.0)
    delta = np.concatenate([delta, delta[:1]], axis=0).astype(np.float32)
    d = cv2.remap(delta, iu, iv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    return x + d


def chromatic(x: np.ndarray, px: float, circle) -> np.ndarray:
    """Lateral chromatic aberration: the red channel imaged ``px`` further out at the rim,
    the blue as much further in, a radial scale about the mirror's centre (0 at the
    centre); green untouched. Bilinear resampling of red and blue."""
    import cv2

    out = x.copy()
    yy, xx = np.mgrid[0 : circle.height, 0 : circle.width].astype(np.float64)
    for c, sgn in ((0, 1.0), (2, -1.0)):
        k = 1.0 / (1.0 + sgn * px / circle.radius)  # output at r reads input at r k
        mu = (circle.cx + (xx - circle.cx) * k).astype(np.float32)
        mv = (circle.cy + (yy - circle.cy) * k).astype(np.float32)
        out[..., c] = cv2.remap(
            np.ascontiguousarray(x[..., c], dtype=np.float32), mu, mv, cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )  # fmt: skip
    return out


#: the bloom PSF's support: this many ``bloom_radius_px`` (at most the image's larger side)
BLOOM_EXTENT = 40.0


def bloom_kernel(radius_px: float, max_half: int) -> np.ndarray:
    """The long-tailed glare PSF (1 + (r / radius_px)^2)^-1.5, out to :data:`BLOOM_EXTENT`
    radii (or ``max_half`` px), normalized to sum 1."""
    h = int(min(np.ceil(BLOOM_EXTENT * radius_px), max_half))
    yy, xx = np.mgrid[-h : h + 1, -h : h + 1]
    k = (1.0 + (xx * xx + yy * yy) / float(radius_px) ** 2) ** -1.5
    return k / k.sum()


def bloom(x: np.ndarray, amount: float, radius_px: float) -> np.ndarray:
    """Glare around bright light on the linear radiance, before clipping: a fraction
    ``amount`` of every pixel's light spread by :func:`bloom_kernel`, the rest kept
    ((1 - a) delta + a PSF: energy conserving; what falls off the frame is lost, as on a
    sensor). FFT convolution, zero outside the frame."""
    from scipy import fft

    H, W = x.shape[:2]
    K, h, shape = _bloom_otf(float(radius_px), H, W)
    X = fft.rfft2(x, s=shape, axes=(0, 1))
    spread = fft.irfft2(X * (K[..., None] if x.ndim == 3 else K), s=shape, axes=(0, 1))
    return (1.0 - amount) * x + amount * spread[h : h + H, h : h + W]


@lru_cache(maxsize=8)
def _bloom_otf(radius_px: float, H: int, W: int):
    """The bloom kernel's FFT on a zero-padded grid (linear, not circular, convolution),
    its half size and the grid's shape (once per radius and image size)."""
    from scipy import fft

    k = bloom_kernel(radius_px, max(H, W))
    h = k.shape[0] // 2
    shape = (fft.next_fast_len(H + 2 * h, real=True), fft.next_fast_len(W + 2 * h, real=True))
    K = fft.rfft2(k, s=shape)
    K.flags.writeable = False
    return K, h, shape


def _smooth_loop(n: int, sigma: float, rng) -> np.ndarray:
    """A smooth periodic zero-mean, unit-std 1D noise of ``n`` samples (correlation ``sigma``)."""
    f = np.fft.rfft(rng.standard_normal(n))
    k = np.arange(len(f))
    f *= np.exp(-0.5 * (2.0 * np.pi * k * sigma / n) ** 2)
    a = np.fft.irfft(f, n)
    return (a - a.mean()) / max(a.std(), 1e-12)


@lru_cache(maxsize=8)
def housing_texture(circle, seed: int) -> np.ndarray:
    """(H, W) zero-mean, unit-std texture of the housing: streaks along the radius (fine and
    coarse angular variation, as a machined or glass housing shows) modulated slowly along
    the radius, from the camera's ``pattern_seed`` (fixed)."""
    rng = np.random.default_rng([int(seed), 4])
    n = 2048
    ang = 0.15 * _smooth_loop(n, 6.0, rng) + _smooth_loop(n, 30.0, rng)
    m = _smooth_loop(1024, 40.0, rng)
    yy, xx = np.mgrid[0 : circle.height, 0 : circle.width]
    th = np.mod(np.arctan2(yy - circle.cy, xx - circle.cx), 2.0 * np.pi) * n / (2.0 * np.pi)
    s = np.clip(circle.radius_map() - circle.radius, 0.0, 1023.0)
    a = np.interp(th, np.arange(n + 1), np.append(ang, ang[0]))
    t = a * (1.0 + 0.4 * np.interp(s, np.arange(1024), m))
    t = (t - t.mean()) / max(t.std(), 1e-12)
    t.flags.writeable = False  # cached: a camera's housing is the same in every sample
    return t


def housing_level(x: np.ndarray, p: dict, circle, rim_sig: float) -> np.ndarray:
    """The housing's linear level per pixel ((H, W), or (H, W, 3) with a colour reflection):
    ``housing_dn`` at the rim graded smoothly (a smoothstep over ``housing_grade_px``) to
    ``housing_outer_dn``, times (1 + ``housing_texture`` x :func:`housing_texture`), the rim
    holder's ring of ``holder_dn`` over the first ``holder_width_px`` (edges as soft as the
    rim, at least 0.7 px), levels stated encoded (8-bit DN); plus ``housing_reflect`` of the
    scene at the rim on the same radius (a glass tube's smeared reflection,
    :func:`_rim_reflection`), fading as exp(-(r - R) / housing_grade_px)."""
    from scipy.special import ndtr

    enc, gam = p.get("encoding", "linear"), p.get("gamma")
    s = circle.radius_map() - circle.radius  # px beyond the rim
    dn = np.full(circle.shape, float(p["housing_dn"]))
    grade = p.get("housing_grade_px", 120.0)
    if "housing_outer_dn" in p:
        u = np.clip(s / grade, 0.0, 1.0)
        dn = dn + (p["housing_outer_dn"] - p["housing_dn"]) * u * u * (3.0 - 2.0 * u)
    if p.get("housing_texture"):
        dn = dn * (1.0 + p["housing_texture"] * housing_texture(circle, p["pattern_seed"]))
    if "holder_dn" in p:
        sh = max(rim_sig, 0.7)
        w = ndtr(s / sh) - ndtr((s - p["holder_width_px"]) / sh)
        dn = dn * (1.0 - w) + p["holder_dn"] * w
    lin = decode_array(dn / 255.0, enc, gam)
    if p.get("housing_reflect"):
        ext = _rim_reflection(x, circle, grade)
        fade = np.where(s > 0, np.exp(-np.maximum(s, 0.0) / grade), 0.0) * p["housing_reflect"]
        if ext.ndim == 3:
            lin, fade = lin[..., None], fade[..., None]
        lin = lin + fade * ext
    return lin


#: samples round the rim of :func:`_rim_reflection`'s profile
RIM_SAMPLES = 2048


def _rim_reflection(x, circle, grade):
    """The scene at the rim (1.5 px inside it) as a function of the angle, smeared out
    along the radius and ever more along the circle: smoothed over 4 px of the rim's arc at
    the rim, over ``grade`` / 4 px at ``grade`` out, blended linearly between the two."""
    import cv2

    n = RIM_SAMPLES
    th = 2.0 * np.pi * np.arange(n) / n
    R = circle.radius - 1.5
    mu = (circle.cx + R * np.cos(th)).astype(np.float32)[None, :]
    mv = (circle.cy + R * np.sin(th)).astype(np.float32)[None, :]
    prof = cv2.remap(x.astype(np.float32), mu, mv, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)[0]  # fmt: skip
    prof = prof.reshape(n, -1).astype(np.float64)
    per_px = n / (2.0 * np.pi * circle.radius)  # samples per px of arc at the rim
    k = np.fft.rfftfreq(n) * n
    F = np.fft.rfft(prof, axis=0)

    def smooth(sig_px):
        g = np.exp(-0.5 * (2.0 * np.pi * k * sig_px * per_px / n) ** 2)
        return np.fft.irfft(F * g[:, None], n, axis=0)

    near, far = smooth(4.0), smooth(max(grade / 4.0, 4.0))
    yy, xx = np.mgrid[0 : circle.height, 0 : circle.width]
    t = np.mod(np.arctan2(yy - circle.cy, xx - circle.cx), 2.0 * np.pi) * n / (2.0 * np.pi)
    u = np.clip((circle.radius_map() - circle.radius) / grade, 0.0, 1.0)
    out = []
    for c in range(prof.shape[1]):
        a = np.interp(t, np.arange(n + 1), np.append(near[:, c], near[0, c]))
        b = np.interp(t, np.arange(n + 1), np.append(far[:, c], far[0, c]))
        out.append(a + (b - a) * u)
    return out[0] if x.ndim == 2 else np.stack(out, -1)
