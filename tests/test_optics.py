"""The dataset's optics and sensor realism keys (docs/datasets-optics.md): each effect does what
it states (measured on synthetic images), is off by default and bit-identical to off at zero
amplitude, fixed-pattern noise is the camera's (the same in every sample, different between
cameras), and the denoiser brings a low-spp path trace closer to a long-spp one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnistereo.dataset.frame import Circle
from omnistereo.dataset.sensor import (
    CAMERA_KEYS,
    apply_sensor,
    bloom,
    bloom_kernel,
    camera_params,
    chromatic,
    housing_level,
    lens_vignetting,
    mirror_dust,
    polar_blur,
    sensor_params,
)
from omnistereo.dataset.spec import SensorSection, parse_spec, spec_dict
from scenes.errors import InputError
from tests.tolerances import TOL

C = Circle(160, 120, 79.5, 59.5, 56.0)  # a frame cutting nothing, an off-integer centre


def _base(**kw) -> dict:
    p = sensor_params(np.random.default_rng(0), SensorSection())
    return {**p, **kw}


def _dot(x0, y0, shape=(120, 160), ch=None):
    """A Gaussian blob of sigma 1 px at pixel (x0, y0) (a resampled single pixel would
    measure the resampling, not the blur)."""
    import cv2

    img = np.zeros(shape)
    img[y0, x0] = 1.0
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    return np.repeat(img[..., None], ch, axis=-1) if ch else img


def _moments(img, cx, cy):
    """Centroid and the second moments along the radius and the circle about (cx, cy)."""
    y, x = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    w = img / img.sum()
    mx, my = float((w * x).sum()), float((w * y).sum())
    th = math.atan2(my - cy, mx - cx)
    u = (x - mx) * math.cos(th) + (y - my) * math.sin(th)
    v = -(x - mx) * math.sin(th) + (y - my) * math.cos(th)
    return mx, my, float(np.sqrt((w * u * u).sum())), float(np.sqrt((w * v * v).sum()))


ALL = dict(
    mirror_blur_px=[1.0, 2.0],
    dust=20,
    smudges=2,
    cos4_fov_deg=60.0,
    mech_vignetting=0.2,
    mech_vignetting_start=0.7,
    bloom=0.02,
    bloom_radius_px=3.0,
    chromatic_px=0.5,
    prnu=0.01,
    dsnu_dn=0.5,
    motion_blur_deg=1.0,
    housing_dn=120.0,
    housing_width_px=1000.0,
    rim_soft_px=4.0,
    housing_outer_dn=180.0,
    housing_grade_px=30.0,
    housing_texture=0.1,
    housing_reflect=0.2,
    holder_dn=220.0,
    holder_width_px=3.0,
    pattern_seed=11,
)


def test_deterministic_and_zero_amplitude_is_off():
    """Same parameters and noise seed: the same bytes; every effect at zero amplitude gives
    the bytes of the effect left out (the spec default), and a spec without the keys
    records none of them (its hash and samples keep their bytes)."""
    rng = np.random.default_rng(5)
    img = rng.uniform(0.0, 0.8, (120, 160, 3))
    p = _base(photons=300.0, noise_sigma=0.01, **ALL)
    a = apply_sensor(img, p, np.random.default_rng(1), C.inside(), C)
    b = apply_sensor(img, p, np.random.default_rng(1), C.inside(), C)
    assert np.array_equal(a, b)
    off = _base(photons=300.0, noise_sigma=0.01)
    ref = apply_sensor(img, off, np.random.default_rng(1), C.inside(), C)
    zeros = dict(
        mirror_blur_px=[0.0, 0.0], dust=0, smudges=0, bloom=0.0, chromatic_px=0.0, prnu=0.0,
        dsnu_dn=0.0, motion_blur_deg=0.0, pattern_seed=3,
    )  # fmt: skip
    for k, v in zeros.items():
        got = apply_sensor(img, {**off, k: v, "pattern_seed": 3}, np.random.default_rng(1),
                           C.inside(), C)  # fmt: skip
        assert np.array_equal(got, ref), k
    assert camera_params(SensorSection(), 0, 0) == {}
    d = spec_dict(parse_spec({"dataset": {"samples": 1}}, "t"))
    assert not set(CAMERA_KEYS) & set(d["sensor"]) and "denoise" not in d["dataset"]


def test_fixed_pattern_noise_is_the_cameras():
    """PRNU and DSNU: a flat field through two samples (different temporal noise seeds) of
    one camera gives the same pattern; another camera of the rig a different one. Their
    spread is the stated one."""
    s = SensorSection(prnu=0.02, dsnu_dn=1.0)
    flat = np.full((120, 160, 3), 0.5)
    inside = np.ones((120, 160), bool)

    def frame(k, sample):
        p = {**_base(), **camera_params(s, 7, k)}
        return apply_sensor(flat, p, np.random.default_rng(sample), inside, C)

    a0, a1, b0 = frame(0, 100), frame(0, 101), frame(1, 100)
    assert np.array_equal(a0, a1)
    assert not np.array_equal(a0, b0)
    want = math.hypot(0.02 * 0.5, 1.0 / 255)
    assert a0.std() == pytest.approx(want, rel=0.05)  # 57600 values: ~0.3 % of sigma
    assert camera_params(s, 8, 0)["pattern_seed"] != camera_params(s, 7, 0)["pattern_seed"]


def test_bloom_conserves_energy_and_spreads_far():
    k = bloom_kernel(3.0, 1000)
    assert k.sum() == pytest.approx(1.0, rel=TOL["bloom_energy_rel"])
    img = np.zeros((400, 400))
    img[200, 200], img[190, 215] = 50.0, 3.0  # saturating lights, far from the frame's edge
    out = bloom(img, 0.05, 3.0)
    assert out.sum() == pytest.approx(img.sum(), rel=TOL["bloom_energy_rel"])
    assert out[200, 200] == pytest.approx(50.0 * (0.95 + 0.05 * k[k.shape[0] // 2] * 1.0), rel=1e-3)
    # a long tail: 40 px from the light (13 radii) still lit, as a 1/r^3 glare
    h = k.shape[0] // 2
    assert out[200, 240] >= 50.0 * 0.05 * k[h, h + 40] and out[200, 240] < out[200, 210]


def test_chromatic_aberration_zero_at_centre_and_stated_at_rim():
    cx, cy = 79, 59
    c = Circle(160, 120, float(cx), float(cy), 56.0)
    centre = chromatic(_dot(cx, cy, ch=3), 0.6, c)
    for ch in range(3):  # no shift at the centre
        m = _moments(centre[..., ch], cx + 0.3, cy + 0.2)
        assert math.hypot(m[0] - cx, m[1] - cy) < 1e-6
    x0 = cx + 50
    rim = chromatic(_dot(x0, cy, ch=3), 0.6, c)
    shift = [_moments(rim[..., ch], cx, cy)[0] - x0 for ch in range(3)]
    want = 0.6 * 50 / 56.0  # the stated 0.6 px at the rim, in proportion to the radius
    assert shift[0] == pytest.approx(want, abs=TOL["optics_centroid_px"])
    assert shift[2] == pytest.approx(-want, abs=TOL["optics_centroid_px"])
    assert shift[1] == 0.0


def test_mirror_blur_is_astigmatic_and_grows_to_the_rim():
    """A blob at 0.9 R: the radial and tangential spreads it gains are the stated sigmas x
    0.81; its centroid stays along the circle and moves outward by about half the radial
    gradient of sigma_r^2 (a blur that grows with the radius spreads more light outward:
    physics, not a label error; 0.06 px predicted here, 0.08 measured); at the centre
    nothing."""
    cx, cy, R = 79.5, 59.5, 56.0
    d = _dot(130, 60)
    m0 = _moments(d, cx, cy)
    mx, my, sr, st = _moments(polar_blur(d, C, (1.5, 3.0)), cx, cy)
    rho2 = (math.hypot(130 - cx, 60 - cy) / R) ** 2
    assert math.sqrt(sr**2 - m0[2] ** 2) == pytest.approx(1.5 * rho2, rel=TOL["optics_sigma_rel"])
    assert math.sqrt(st**2 - m0[3] ** 2) == pytest.approx(3.0 * rho2, rel=TOL["optics_sigma_rel"])
    r = math.hypot(130 - cx, 60 - cy)
    outward = ((mx - 130) * (130 - cx) + (my - 60) * (60 - cy)) / r
    along = (-(mx - 130) * (60 - cy) + (my - 60) * (130 - cx)) / r
    grad = 0.5 * 4 * 1.5**2 * r**3 / R**4  # d(sigma_r^2)/dr / 2
    assert (
        0.0 < outward < grad + TOL["optics_centroid_px"]
        and abs(along) < TOL["optics_centroid_px"] / 2
    )
    inner = polar_blur(_dot(80, 60), C, (1.5, 3.0))
    assert np.abs(inner - _dot(80, 60)).max() < 1e-3  # 0.5 px from the centre: no blur


def test_motion_blur_turns_about_the_axis():
    """The rig turning by 4 degrees: a dot 40 px out is smeared along the circle over
    40 x 4 pi / 180 = 2.8 px (a box: sigma = L / sqrt(12)), not along the radius."""
    cx, cy = 79.5, 59.5
    d = _dot(120, 60)
    m0 = _moments(d, cx, cy)
    _, _, sr, st = _moments(polar_blur(d, C, (0.0, 0.0), 4.0), cx, cy)
    L = math.hypot(120 - cx, 60 - cy) * math.radians(4.0)
    assert math.sqrt(st**2 - m0[3] ** 2) == pytest.approx(
        L / math.sqrt(12), rel=TOL["optics_sigma_rel"]
    )
    assert sr == pytest.approx(m0[2], abs=0.02)


def test_vignetting_dust_and_housing_levels():
    lens = camera_params(SensorSection(cos4_fov_deg="camera"), 0, 0, 55.0)
    assert lens["cos4_fov_deg"] == 55.0  # each camera's own lens
    with pytest.raises(InputError):
        camera_params(SensorSection(cos4_fov_deg="camera"), 0, 0, None)
    p = {"cos4_fov_deg": 60.0}
    v = lens_vignetting(p, C)
    assert v[60, 80] == pytest.approx(1.0, abs=1e-3)
    assert v.min() == pytest.approx(math.cos(math.radians(30.0)) ** 4, rel=1e-9)  # at the rim
    t = mirror_dust({"dust": 30, "smudges": 2, "pattern_seed": 4}, C)
    assert t.min() < 0.9 and t.max() <= 1.0 and np.all(t[C.radius_map() > C.radius] == 1.0)
    assert np.array_equal(t, mirror_dust({"dust": 30, "smudges": 2, "pattern_seed": 4}, C))
    h = {"housing_dn": 100.0, "housing_outer_dn": 200.0, "housing_grade_px": 20.0,
         "holder_dn": 250.0, "holder_width_px": 4.0, "encoding": "linear"}  # fmt: skip
    lev = housing_level(np.zeros((120, 160)), h, C, 0.0) * 255
    r = C.radius_map() - C.radius
    assert np.all(np.abs(lev[(r > 1.5) & (r < 2.5)] - 250.0) < 10.0)  # the holder ring
    assert np.all(np.abs(lev[(r > 22.0) & (r < 40.0)] - 200.0) < 0.5)  # graded to outer
    u = np.clip(r / 20.0, 0, 1)
    band = (r > 8.0) & (r < 18.0)  # past the holder: the smoothstep grade
    assert np.allclose(lev[band], (100.0 + 100.0 * u * u * (3 - 2 * u))[band], atol=1e-6)


@pytest.mark.parametrize(
    "sensor",
    [
        {"mirror_blur_px": "wide"},
        {"mirror_blur_px": [1.0]},
        {"dust": 2.5},
        {"bloom": 0.9},
        {"bloom_radius_px": 3.0},  # without bloom
        {"chromatic_px": 0.5, "monochrome": True},
        {"holder_dn": 200.0},  # without housing_dn
        {"prnu": "1%"},
        {"motion_blur_deg": -1.0},
        {"vignette_cos4": 60.0},  # unknown key
    ],
)
def test_strict_keys(sensor):
    with pytest.raises(InputError):
        parse_spec({"dataset": {"samples": 1}, "sensor": sensor}, "t")


def test_denoise_key_strict():
    for ds, extra in (
        ({"denoise": True}, {"lighting": {"mode": "path"}}),
        ({"denoise": "fast"}, {}),  # emitter lighting: nothing to denoise
        ({"denoise": "fast", "mode": "mesh"}, {"lighting": {"mode": "path"}}),
    ):
        with pytest.raises(InputError):
            parse_spec({"dataset": {"samples": 1, **ds}, **extra}, "t")


@pytest.mark.slow
def test_denoiser_brings_a_low_spp_render_closer_to_the_reference(monkeypatch):
    """A 64 px path-traced sample: one round of 4 spp denoised (albedo and normal guides
    from the render) against the mean of 31 further rounds (124 spp): its error is at most
    :data:`TOL` ``denoise_gain`` of the noisy round's (measured 0.67; 0.47 at 128 px). One
    scene load: the rounds come from the renderer's ``more`` (captured here), and the sample
    itself goes through the denoiser (its labels say so)."""
    pytest.importorskip("pyoidn")
    import render.engine as engine
    from omnistereo.dataset.denoise import denoise_radiance
    from omnistereo.dataset.sample import make_sample

    orig, got = engine.render_camera, {}

    def capture(*a, **kw):
        if got:  # the other camera: as it is
            return orig(*a, **kw)
        rounds = got.setdefault("rounds", [])

        def more(img):
            rounds.append(np.array(img, dtype=np.float64))
            return len(rounds) < 32

        got["r"] = r = orig(*a, **{**kw, "more": more})
        return r

    monkeypatch.setattr(engine, "render_camera", capture)
    spec = {
        "dataset": {"samples": 1, "seed": 3, "image_size": 64, "spp": 4, "denoise": "high"},
        "lighting": {"mode": "path", "lights": 2, "max_depth": 3},
    }
    files = make_sample(parse_spec(spec, "t"), 0)
    assert b'"denoise"' in files["labels.json"]
    r, rounds = got["r"], got["rounds"]
    noisy, ref = rounds[0], np.mean(rounds[1:], axis=0)
    den = denoise_radiance(noisy.astype(np.float32), r.albedo, r.normal)
    lit = (ref.mean(-1) > 0.02) & (ref.max(-1) < 1.0)  # lights left out
    e_noisy = np.sqrt(np.mean((noisy - ref)[lit] ** 2))
    e_den = np.sqrt(np.mean((den - ref)[lit] ** 2))
    assert e_den < TOL["denoise_gain"] * e_noisy, (e_den, e_noisy)
