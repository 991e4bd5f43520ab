"""The sensor model: vignetting, blur or radial defocus, photon and additive noise, sRGB or
linear encoding,
quantization (linear radiance in, sensor signal and integer images out)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from omnistereo.dataset.spec import SensorSection, _u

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
    that order; outside the rim stays 0. ``circle``: the mirror circle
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
    if p["vignetting"] > 0:
        v = 1.0 - p["vignetting"] * _radius2(circle)
        x *= v if x.ndim == 2 else v[..., None]
    if p.get("defocus_px", 0.0) > 0:
        x = _defocus(x, p["blur_sigma_px"], p["defocus_px"], circle)
    elif p["blur_sigma_px"] > 0:
        x = cv2.GaussianBlur(x, (0, 0), p["blur_sigma_px"], borderType=cv2.BORDER_REPLICATE)
    keep = inside
    if "rim_soft_px" in p or "housing_dn" in p:
        x, keep = _rim_and_housing(x, p, inside, circle)
    if p["photons"] is not None:
        x = rng.poisson(np.clip(x, 0, None) * p["photons"]) / p["photons"]
    if p["noise_sigma"] > 0:
        x += rng.normal(0.0, p["noise_sigma"], x.shape)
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
