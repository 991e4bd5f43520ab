"""Physical light (render.lights): troffers, lamps, windows open to Mitsuba's sunsky, the
exposure model, the camera's lens in the mirror's centre. Small renders; same seed -> same
bytes; labels do not depend on the lighting; self-lit specs keep their bytes."""

from __future__ import annotations

import json
import math
import tomllib

import cv2
import numpy as np
import pytest

from omnistereo.dataset.loader import read_exr
from omnistereo.dataset.sample import LUMA, make_sample
from omnistereo.dataset.spec import parse_spec, spec_hash
from render import lights as L

SPEC = """
[dataset]
samples = 1
seed = 5
image_size = 40
spp = 2
outputs = ["exr", "png8"]
[rig]
cameras = 2
body = {{ diameter = 0.05 }}
[scene]
size = [[4.0, 5.0], [4.0, 5.0], [2.5, 3.0]]
[scene.boards]
rows = 4
cols = 5
square = 0.12
distance = [1.3, 1.8]
[lighting]
lights = 2
{lighting}
"""

PHYSICAL = """mode = "path"
power = [0.05, 0.1]
max_depth = 3
fixture = "troffer"
outside = "sunsky"
windows = 1
lamps = 1
exposure = "auto"
"""


def spec_of(lighting: str):
    text = SPEC.format(lighting=lighting)
    return parse_spec(tomllib.loads(text), "test", None)


SELF_LIT = 'mode = "emitter"\nwindows = 1\nvisible_lights = true'


@pytest.fixture(scope="module")
def lit():
    return make_sample(spec_of(PHYSICAL), 0)


@pytest.fixture(scope="module")
def selflit():
    return make_sample(spec_of(SELF_LIT), 0)


def test_sunsky_is_z_up_with_the_sun_where_it_is_drawn():
    """Mitsuba 3.9's sunsky: its sun direction in world coordinates, Z up, black below the
    horizon; ``sky_dict`` keeps it so in a rotated render frame."""
    import drjit as dr
    import mitsuba as mi

    from omnistereo.dataset.sample import ensure_variant
    from render.world import random_rotation

    ensure_variant("analytic")
    sd = L.sun_direction(30.0, 40.0)
    si = dr.zeros(mi.SurfaceInteraction3f)
    for R in (np.eye(3), random_rotation(np.random.default_rng(1))):
        sky = {"sun_direction": sd, "turbidity": 3.0, "sun_scale": 1.0, "sky_scale": 1.0}
        e = mi.load_dict(L.sky_dict(sky, R))

        def radiance(d, e=e):
            si.wi = -mi.Vector3f(*[float(x) for x in d])
            return float(e.eval(si)[1][0])

        sun, up, down = radiance(R @ sd), radiance(R @ [0, 0, 1.0]), radiance(R @ [0, 0, -1.0])
        assert sun > 1e3 * up > 0.0 and down == 0.0


@pytest.mark.slow
def test_physical_light_same_seed_same_bytes(lit):
    """Several emitters (the panels' mesh, bulbs, spots, the sky): the same bytes again in
    the same process, after other scenes were built and freed (registry ids move)."""
    again = make_sample(spec_of(PHYSICAL), 0)
    assert again.keys() == lit.keys()
    assert all(again[k] == lit[k] for k in lit)
    lab = json.loads(lit["labels.json"])["lighting"]
    assert lab["fixture"] == "troffer" and "sky" in lab and lab["bulbs"] and lab["spots"]


@pytest.mark.slow
def test_auto_exposure_lands_on_its_target(lit):
    """The exposed image's median luma over the valid pixels is the target (0.18), and the
    labels hold the gain that did it."""
    lab = json.loads(lit["labels.json"])
    for cam, ex in lab["lighting"]["exposure"].items():
        img = read_exr(lit[f"{cam}.exr"])
        valid = cv2.imdecode(np.frombuffer(lit[f"{cam}_valid.png"], np.uint8), -1) > 0
        y = img[..., :3] @ np.array(LUMA)
        assert ex["mode"] == "auto" and ex["gain"] > 0
        assert np.median(y[valid]) == pytest.approx(0.18, rel=1e-4)


def test_auto_exposure_and_ev100_gain():
    """``auto_exposure`` meters what it says; ``ev100_gain`` halves per stop, and a surface of
    full-scale luminance (1.2 x 2^EV cd/m^2) gives signal 1."""
    rng = np.random.default_rng(0)
    img = rng.uniform(0.0, 2.0, (30, 30, 3))
    mask = rng.random((30, 30)) < 0.5
    y = img @ np.array(L._LUMA)
    g, level = L.auto_exposure(img, mask, 0.2, "median")
    assert level == pytest.approx(np.median(y[mask])) and g * level == pytest.approx(0.2)
    g, level = L.auto_exposure(img, mask, 0.2, "mean")
    assert level == pytest.approx(np.mean(y[mask]))
    assert L.auto_exposure(0 * img, mask)[0] == 1.0  # nothing lit: no gain
    assert L.ev100_gain(7.0) == pytest.approx(2.0 * L.ev100_gain(8.0))
    full = 1.2 * 2.0**7 / L.LUMINOUS_PER_UNIT  # radiance units of a full-scale luminance
    assert full * L.ev100_gain(7.0) == pytest.approx(1.0)


@pytest.mark.slow
def test_self_lit_specs_keep_their_bytes(selflit):
    """The new keys at their defaults change nothing: the same hash and the same bytes as a
    spec that does not name them (self-lit, the exact-label and calibration setting)."""
    named = spec_of(
        SELF_LIT + '\nfixture = "flat"\noutside = "panel"\nlamps = 0\nexposure = "none"'
    )
    assert spec_hash(spec_of(SELF_LIT)) == spec_hash(named)
    a, b = selflit, make_sample(named, 0)
    assert all(a[k] == b[k] for k in a if k != "meta.json") and a.keys() == b.keys()


@pytest.mark.slow
def test_labels_do_not_depend_on_the_lighting(lit, selflit):
    """Self-lit and physically lit samples of one spec: the same boards and observations,
    except corners a light fixture hides (the fixtures occlude like props)."""
    selflit = json.loads(selflit["labels.json"])
    phys = json.loads(lit["labels.json"])
    assert selflit["targets"] == phys["targets"]
    assert selflit["cameras"].keys() == phys["cameras"].keys()
    boxes = phys["lighting"]["fixtures"]
    assert boxes  # troffer housings, window frames, a lamp
    for cam, per in selflit["observations"].items():
        for board, uv in per.items():
            got = phys["observations"][cam][board]
            for a, b in zip(uv, got, strict=True):
                assert b is None or b == a  # a fixture may hide a corner, never move it


@pytest.mark.slow
def test_corners_on_a_lit_render_are_as_accurate_as_self_lit():
    """One (satin) board in a troffer-lit room (path traced) against the same board
    self-lit with Gaussian noise of the lit image's measured noise (relative to each image's
    board contrast): cornerSubPix from 0.6 px off the labels lands as close on both."""
    from omnistereo.dataset.sample import _lit_boards, ensure_variant
    from render.engine import render_camera
    from render.labels import corner_visibility
    from render.world import room_shell
    from scenes.rig import parse_rig
    from scenes.targets import Checkerboard

    ensure_variant("analytic")
    W = 192
    cam = {"eccentricity": 2.0, "perspective_fov_deg": 60, "image_size": W}
    e = parse_rig({"cameras": [dict(cam, name="c", position=[0, 0, 1.4], axis=[0, 1, 0])]})
    e = e.cameras[0]
    p = math.radians(35.0)
    d = np.array([math.sin(p), math.cos(p), 0.0])
    b = Checkerboard("b", 5, 6, 0.1, tuple([0, 0, 1.4] + 0.55 * d), tuple(-d), (0, 0, 1))
    lo, hi = np.array([-2.0, -1.5, 0.0]), np.array([2.0, 3.0, 2.8])
    grey = np.full((2, 2, 3), 0.6, np.float32)
    tex = {f: grey for f in ("wall_x-", "wall_x+", "wall_y-", "wall_y+", "wall_z-", "wall_z+")}
    ls = L.physical_lights(
        lo, hi, np.random.default_rng(3), np.random.default_rng(4), count=2, power=0.1,
        size=(0.1, 0.15), windows=0, window_quads=None,
    )  # fmt: skip
    shapes = {
        **room_shell(lo, hi, tex, lighting="path"),
        **ls.shapes(),
        **_lit_boards([b], gloss=True),
    }

    def lit(seed):
        r = render_camera(e, [], spp=16, seed=seed, extra_shapes=shapes, integrator="path",
                          max_depth=3)  # fmt: skip
        return r.image @ np.array(LUMA)

    a, a2 = lit(1), lit(2)
    room = room_shell(lo, hi, tex, lighting="emitter", brightness=0.5)
    s = render_camera(e, [b], spp=16, seed=1, extra_shapes=room).image @ np.array(LUMA)
    uv, vis = corner_visibility(e, [b])["b"]
    assert vis.all()
    hull = np.zeros((W, W), np.uint8)
    cv2.fillConvexPoly(hull, cv2.convexHull(uv.astype(np.float32)).astype(np.int32), 1)
    on = hull > 0

    def contrast(img):
        return float(np.percentile(img[on], 90) - np.percentile(img[on], 10))

    # the lit image's noise (RMS: Monte Carlo noise is heavy-tailed, and a robust measure
    # understates it: at the same MAD the lit corners scattered 4x wider, measured), relative
    # to the board's contrast
    sigma = float(np.std((a - a2)[on])) / math.sqrt(2.0) / contrast(a)
    assert sigma > 0.005  # the lit render is noisy: the comparison means something
    s = s + np.random.default_rng(0).normal(0.0, sigma * contrast(s), s.shape)

    def err(img):
        pts = (uv.astype(np.float32) + np.float32(0.6)).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-5)
        img = (img / np.percentile(img[on], 99)).astype(np.float32)
        got = cv2.cornerSubPix(img, pts, (3, 3), (-1, -1), crit).reshape(-1, 2)
        return float(np.sqrt(np.mean(np.sum((got - uv) ** 2, axis=1))))

    e_lit, e_self = err(a), err(s)
    assert e_lit <= 1.5 * e_self + 0.05, (e_lit, e_self, sigma)


def test_the_lens_look_keeps_the_blind_cone():
    """``body_shapes(look="lens")``: the lens's zone disks lie behind the pinhole (mesh mode's
    rays start there) and inside the body's blind cone, so masks and the blind radius are
    those of the flat body; the flat look is the body of before."""
    from omnistereo.dataset.sample import ensure_variant
    from render import scene as scn
    from scenes.rig import parse_rig

    ensure_variant("analytic")
    cam = {"eccentricity": 2.0, "perspective_fov_deg": 60, "image_size": 64}
    e = parse_rig(
        {
            "cameras": [
                dict(cam, name="c", position=[0, 0, 1], axis=[0, 1, 0], body={"diameter": 0.05})
            ]
        }
    ).cameras[0]
    flat, lens = scn.body_shapes(e), scn.body_shapes(e, look="lens")
    assert flat.keys() < lens.keys()
    assert all(flat[k]["to_world"] == lens[k]["to_world"] for k in flat)
    c, T = e.camera().c, e.cam2world()
    Tinv = np.linalg.inv(T)
    for k in lens.keys() - flat.keys():  # the zones: disks facing the mirror
        M = Tinv @ np.array(lens[k]["to_world"].matrix, dtype=float)
        r, z = abs(M[0, 0]), M[2, 3]
        assert 2 * c < z < 2 * c + 1e-4 * c
        assert math.atan2(r, z) < e.blind_phi()
    with pytest.raises(ValueError):
        scn.body_shapes(e, look="shiny")
