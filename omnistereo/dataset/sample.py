"""One dataset sample as a pure function: ``make_sample(spec, index) -> {file name: bytes}``.

Sample ``i`` depends only on the resolved spec (which holds the dataset seed) and ``i``: every
random choice comes from ``numpy.random.SeedSequence([seed, i])``, split into independent
streams (rig, room, boards, clutter, lights, render seeds, sensor noise), never from worker
order or time. The files are returned as bytes so a local process pool and Ray tasks run the
same function; the caller writes them (atomically, see :mod:`omnistereo.dataset`).

The spec (TOML, see the README's "Datasets" section) is validated by :func:`parse_spec`:
every number is a value or a ``[lo, hi]`` range sampled per sample (integers inclusive).

Files of a sample (``<cam>`` = camera name):

=========================== ======================================================================
``<cam>.png``               the image (8-bit with ``png8``; ``png16`` writes ``<cam>_16.png``),
                            after the sensor model (vignetting, blur, photon and additive noise,
                            sRGB or linear), model orientation
``<cam>.jpg``               with ``jpeg``: the 8-bit image as JPEG at ``sensor.jpeg_quality``
``<cam>.exr``               float RGB after the sensor model, before quantization (``exr``)
``<cam>_depth.exr``         distance from the effective viewpoint, metres, 0 where no hit
``<cam>_position.exr``      world position of the hit, metres
``<cam>_normal.exr``        world shading normal
``<cam>_<aov>.npy``         with ``npy``: each AOV above also as a float32 ``.npy`` (numpy alone)
``<cam>_valid.png``         with a body, a calibrated camera or a soft rim: 255 on the valid pixels
``<cam>_instance.png``      16-bit instance id: 0 walls/nothing, boards and props as in
                            ``labels.json``, 65535 where a pixel's samples hit different shapes
``labels.json``             the render contract's labels plus board poses, props, room, lighting,
                            sensor parameters, which cameras see each board whole
``rig.json``                the sample's rig (the rig file format)
``<cam>_opencv.yaml``       OpenCV omnidir FileStorage (K, xi, D, image size, rvec, tvec)
``camchain.yaml``           Kalibr camchain (``omni`` model, ``radtan`` zeros, ``T_cn_cnm1``)
``meta.json``               index, sample seed, spec hash, variant, versions, sha256 of every file
=========================== ======================================================================
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from functools import partial
from pathlib import Path

import numpy as np

from omnistereo.dataset.denoise import denoise_label
from omnistereo.dataset.draw import _i, _u
from omnistereo.dataset.frame import circle_of, hardware_label
from omnistereo.dataset.panos import extra_views
from omnistereo.dataset.scene import scene_of_sample, visibility
from omnistereo.dataset.sensor import (
    LUMA,
    _rim,
    apply_sensor,
    camera_params,
    quantize,
    rim_valid_radius,
)
from omnistereo.dataset.spec import (
    AOV_OUTPUTS,
    DEPTH_FORMS,
    MIXED_ID,
    OUTPUTS,
    Spec,
    camera_files,
    check_camera_names,
    spec_from_wire,
    spec_hash,
    versions,
)
from render import world
from render.labels import camera_label, target_label
from scenes.camera import MeiCamera
from scenes.outputs import encode_png, exr_bytes, json_bytes
from scenes.rig import Rig

# --- camera files ------------------------------------------------------------------------


def camera_model_files(rig: Rig) -> dict[str, bytes]:
    """Per-camera OpenCV omnidir FileStorage YAML and the rig's Kalibr camchain, written by
    :mod:`scenes.exports` (one writer of each format in the project)."""
    from scenes.exports import kalibr_camchain, opencv_yaml

    out = {
        camera_files(e.name)["opencv"]: opencv_yaml([(e.name, e.camera(), e.cam2world())]).encode()
        for e in rig.cameras
    }
    out["camchain.yaml"] = kalibr_camchain(rig).encode()
    return out


# --- the sample ------------------------------------------------------------------------


_state: dict = {}


def ensure_variant(mode: str) -> str:
    """Choose the Mitsuba variant once per process (the JIT stays warm across samples)."""
    v = _state.get("variant")
    if v is None:
        from render.variants import choose_variant

        v = choose_variant(os.environ.get("OMNISTEREO_VARIANT"), mode)
        _state["variant"] = v
    return v


def _tmpdir() -> Path:
    """This process's scratch directory (prop PLYs in mesh mode), removed at exit."""
    d = _state.get("tmp")
    if d is None or not Path(d).is_dir():
        import atexit
        import shutil

        d = tempfile.mkdtemp(prefix="omnistereo-ds-")
        atexit.register(shutil.rmtree, d, True)
        _state["tmp"] = d
    return Path(d)


def jpeg_bytes(img: np.ndarray, quality: int) -> bytes:
    """Baseline JPEG of an 8-bit (H, W) or (H, W, 3) RGB image at ``quality`` (OpenCV's
    libjpeg, 4:2:0 for colour: the same array gives the same bytes with the same OpenCV)."""
    import cv2

    a = np.ascontiguousarray(img)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".jpg", a, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError(f"JPEG encoding failed for an image of shape {img.shape}")
    return buf.tobytes()


def npy_bytes(arr: np.ndarray) -> bytes:
    """A float32 ``.npy`` of an AOV (NaN written as 0, as in the EXR): ``numpy.load`` reads it."""
    import io

    buf = io.BytesIO()
    np.save(buf, np.nan_to_num(np.asarray(arr, dtype=np.float32), nan=0.0), allow_pickle=False)
    return buf.getvalue()


def _lights_in_frame(lo, hi, state, count, power, size, windows, frame):
    """The sample's lights (and windows) as one mesh in the renderer's frame (a
    ``frame -> shape`` callable for :func:`render.engine.render_camera`'s ``extra_shapes``)."""
    rng = np.random.default_rng(state)
    if not windows:
        return world.lights(lo, hi, rng, count, power, frame, size=size)["lights"]
    prop = world.light_prop(lo, hi, rng, count, power, size)
    V, F = window_quads(lo, hi, rng, windows)
    prop.faces = np.concatenate([prop.faces, F + len(prop.vertices)])
    prop.vertices = np.concatenate([prop.vertices, V])
    return world.prop_shapes([prop], "emitter", 1.0, frame)["lights"]


def physical(spec: Spec) -> bool:
    """Whether the spec's lights are built by :mod:`render.lights` (troffers, lamps, windows
    open to the sky): off by default, so that earlier specs keep their bytes."""
    L = spec.lighting
    return L.mode == "path" and (L.fixture != "flat" or L.outside != "panel" or L.lamps != 0)


def light_set(spec: Spec, lo, hi, state, count, power, windows, keep_out=()):
    """The sample's :class:`render.lights.LightSet`: panels and windows from the generator of
    ``state`` (the same draws as :func:`_lights_in_frame`), lamps and the sun from a second
    stream derived from it."""
    from render.lights import physical_lights

    L = spec.lighting
    rng = np.random.default_rng(state)
    rng_new = np.random.default_rng(np.random.SeedSequence([*(int(x) for x in state), 1]))
    lamps = _i(rng_new, L.lamps)
    return physical_lights(
        lo,
        hi,
        rng,
        rng_new,
        count=count,
        power=power,
        size=tuple(L.light_size),
        windows=windows,
        window_quads=window_quads,
        fixture=L.fixture,
        outside=L.outside,
        lamps=lamps,
        lamp_power=_u(rng_new, L.lamp_power),
        sun_elevation_deg=_pair(L.sun_elevation_deg),
        turbidity=_pair(L.turbidity),
        sun_scale=_u(rng_new, L.sun_scale),
        sky_scale=_u(rng_new, L.sky_scale),
        keep_out=keep_out,
    )


def _pair(r):
    return tuple(r) if isinstance(r, (tuple, list)) else (float(r), float(r))


class _InFrame:
    """One of a :class:`render.lights.LightSet`'s objects as a ``frame -> object`` callable
    (``render_camera``'s ``extra_shapes``); the set's objects are built once per frame."""

    def __init__(self, ls, name: str, cache: dict):
        self.ls, self.name, self.cache = ls, name, cache

    def __call__(self, frame):
        key = b"" if frame is None else np.asarray(frame, dtype=float).tobytes()
        if self.cache.get("key") != key:
            self.cache.clear()
            self.cache.update(key=key, shapes=self.ls.shapes(frame))
        return self.cache["shapes"][self.name]


def light_shapes(ls) -> dict:
    """``{name: frame -> object}`` of every object of ``ls``."""
    cache: dict = {}
    return {n: _InFrame(ls, n, cache) for n in ls.names()}


def exposure_of(spec: Spec, image, mask, ev: float) -> dict | None:
    """The camera's exposure (``lighting.exposure``): ``{mode, gain, ...}``, None for none;
    ``ev``: the sample's EV100 for ``ev100``."""
    from render.lights import auto_exposure, ev100_gain

    L = spec.lighting
    if L.exposure == "none":
        return None
    if L.exposure == "ev100":
        return {"mode": "ev100", "ev100": ev, "gain": ev100_gain(ev)}
    gain, level = auto_exposure(image, mask, L.target, L.metering)
    return {
        "mode": "auto",
        "metering": L.metering,
        "target": float(L.target),
        "metered": level,
        "gain": gain,
    }


def window_quads(lo, hi, rng, count: int):
    """``count`` windows: rectangles 0.6-1.5 m wide and 0.8-1.4 m high, their sill 0.7-1.2 m
    above the floor, 1 mm inside a random side wall and facing into the room (area emitters
    emit along their normal), as ((4 count, 3) vertices, (2 count, 3) faces)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    V, F = [], []
    for k in range(int(count)):
        axis, end = int(rng.integers(2)), int(rng.integers(2))  # the wall: x or y, lo or hi
        other = 1 - axis
        span = hi[other] - lo[other]
        w = min(rng.uniform(0.6, 1.5), 0.8 * span)
        h = min(rng.uniform(0.8, 1.4), 0.6 * (hi[2] - lo[2]))
        z0 = min(rng.uniform(0.7, 1.2), hi[2] - h - 0.05)
        c = rng.uniform(lo[other] + w / 2 + 0.05, hi[other] - w / 2 - 0.05)
        wall = (hi if end else lo)[axis] + (-1e-3 if end else 1e-3)
        quad = []
        for a, b in ((-1, 0), (1, 0), (1, 1), (-1, 1)):
            p = np.zeros(3)
            p[axis], p[other], p[2] = wall, c + a * w / 2, z0 + b * h
            quad.append(p)
        inward = np.zeros(3)
        inward[axis] = -1.0 if end else 1.0
        b0 = 4 * k
        tri = [(b0, b0 + 1, b0 + 2), (b0, b0 + 2, b0 + 3)]
        n = np.cross(quad[1] - quad[0], quad[2] - quad[0])
        if n @ inward < 0:
            tri = [(i, k_, j) for i, j, k_ in tri]
        V += quad
        F += tri
    return np.array(V, dtype=float).reshape(-1, 3), np.array(F, dtype=int).reshape(-1, 3)


#: ``gloss``: printed boards' satin finish (rough plastic: a faint, broad sheen from the
#: lights, as on real boards); their albedo is the checkerboard's
BOARD_GLOSS_ALPHA = 0.3


def _lit_boards(boards, frame=None, gloss: bool = False) -> dict:
    """Boards as diffuse (lit) shapes for path lighting: the render's board geometry and
    checkerboard texture, as reflectance instead of emitted radiance; ``gloss``: as rough
    plastic (:data:`BOARD_GLOSS_ALPHA`)."""
    from render import scene as scn

    out = {}
    for b in boards:
        for name, d in scn.board_shapes(b, frame=frame).items():
            d = dict(d)
            em = d.pop("emitter")
            d["bsdf"] = {"type": "diffuse", "reflectance": em["radiance"]}
            if gloss:
                d["bsdf"] = {
                    "type": "roughplastic",
                    "diffuse_reflectance": em["radiance"],
                    "alpha": BOARD_GLOSS_ALPHA,
                }
            out[name] = d
    return out


def _id_radiance(i: int) -> list:
    return [float(i), float(i) * float(i), 1.0]


def instance_image(
    entry, boards, props, lo, hi, spec: Spec, seed: int, rig=None, fixtures=()
) -> np.ndarray:
    """(W, W) uint16 instance ids from an emitter-only pass in which every shape emits
    ``(id, id^2, 1)``: a pixel is pure where the variance ``E[id^2] - E[id]^2`` of its
    samples is 0; pixels mixing shapes get :data:`MIXED_ID`, the room and nothing 0.
    (Mitsuba's ``shape_index`` AOV averages registry ids: a mixed pixel can look pure.)"""
    from dataclasses import replace

    from render import scene as scn
    from render.engine import render_camera

    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0] * 3}}
    shapes = {}
    for name, d in world.room_shell(lo, hi, {}, lighting="emitter").items():
        d = dict(d)
        d["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": _id_radiance(0)}}
        shapes[name] = d
    for k, b in enumerate(boards):
        for name, d in scn.board_shapes(b).items():
            d = dict(d)
            d["bsdf"] = black
            d["emitter"] = {
                "type": "area",
                "radiance": {"type": "rgb", "value": _id_radiance(k + 1)},
            }
            shapes[name] = d
    # one emitter per prop (an asset's parts too: parts=())
    ids = [replace(p, colour=tuple(_id_radiance(p.instance_id)), parts=()) for p in props]
    # light fixtures (housings, shades, window frames) are the room's: id 0, in front
    ids += [
        replace(p, colour=tuple(_id_radiance(0)), name=f"fx_{p.name}", parts=()) for p in fixtures
    ]
    mode = spec.dataset.mode
    ply = _tmpdir() if mode == "mesh" else None
    shapes.update(world.prop_shapes(ids, "emitter", 1.0, ply_dir=ply))
    for o in rig.cameras if rig is not None else ():  # other cameras' bodies: id 0
        if o.name != entry.name:  # (``rig``: the hardware, the designed entries)
            shapes.update(scn.body_shapes(o))
    r = render_camera(
        entry,
        [],
        mode=mode,
        spp=spec.dataset.spp,
        seed=seed,
        extra_shapes=shapes,
        integrator="emitter",
    )
    m1, m2, hit = (r.image[..., c].astype(np.float64) for c in range(3))
    # moments over the samples that left the viewpoint (the rim cuts some of a pixel's)
    w = np.maximum(hit, 1e-12)
    m1, m2 = m1 / w, m2 / w
    k = np.rint(m1)
    var = m2 - m1 * m1
    pure = (np.abs(var) <= 1e-3 * np.maximum(m2, 1.0)) & (np.abs(m1 - k) < 1e-3)
    out = np.where(pure, k, MIXED_ID)
    out[hit < 1e-6] = 0
    return np.clip(out, 0, MIXED_ID).astype(np.uint16)


def valid_mask(entry, sensor: dict | None = None) -> np.ndarray:
    """(H, W) bool: pixel centres inside the rim whose rays leave the viewpoint past the
    camera's body (:meth:`scenes.rig.CameraEntry.rays`: the blind cone is the one rule); a
    calibrated camera: inside its mask. A soft rim (``sensor``'s ``rim_soft_px``) takes
    off the band where the housing blends into the scene by more than 10 %
    (:func:`omnistereo.dataset.sensor.rim_valid_radius`)."""
    cam = entry.camera()
    if isinstance(cam, MeiCamera):  # its mask: the mirror circle less the body's disc
        ok = cam.valid_mask()
    else:
        W = cam.image_size
        v, u = np.mgrid[0:W, 0:W]
        _, _, ok = entry.rays(np.stack([u.ravel(), v.ravel()], 1).astype(float), cam)
        ok = ok.reshape(W, W) & _rim(W)
    if sensor is not None and sensor.get("rim_soft_px", 0.0) > 0:
        circle = circle_of(cam)
        ok = ok & (circle.radius_map() <= rim_valid_radius(sensor, circle))
    return ok


def corner_spacing(vis, board) -> dict:
    """``{camera: the least image distance between neighbouring visible corners of
    ``board``, px (None when no two neighbours are seen)}``."""
    out = {}
    for cam, per in vis.items():
        uv = per[board.name][0].reshape(board.rows, board.cols, 2)
        d = np.concatenate(
            [
                np.linalg.norm(np.diff(uv, axis=0), axis=-1).ravel(),
                np.linalg.norm(np.diff(uv, axis=1), axis=-1).ravel(),
            ]
        )
        d = d[np.isfinite(d)]
        out[cam] = float(d.min()) if len(d) else None
    return out


#: the least radiance (luma) a pixel's mean needs to count as lit in the noise estimate
LIT_LUMA = 1e-4


def mc_noise(images) -> float:
    """The relative standard error of the mean of ``images`` (rounds of one render, each
    (H, W, 3) radiance, luma): per pixel the rounds' variance over the squared mean, its
    median over the lit pixels (:data:`LIT_LUMA`) corrected for the few rounds it comes
    from, over the rounds; inf with one round or none lit."""
    y = [np.asarray(i, dtype=np.float64) @ np.array(LUMA) for i in images]
    return _mc_noise(sum(y), sum(v * v for v in y), len(y))


def _mc_noise(s1, s2, n: int) -> float:
    """:func:`mc_noise` from the rounds' per-pixel luma sums ``s1`` and ``s2`` (of squares)."""
    if n < 2:
        return float("inf")
    m = s1 / n
    lit = m > LIT_LUMA
    if not lit.any():
        return float("inf")
    from scipy.stats import chi2

    # the median of a per-pixel variance from n rounds is sigma^2 x median(chi2(n-1)) / (n-1):
    # corrected, so that few rounds do not understate the noise (two: by a third)
    var = np.maximum(s2[lit] - s1[lit] * m[lit], 0.0) / (n - 1)
    rel2 = var / m[lit] ** 2
    return float(np.sqrt(np.median(rel2) * (n - 1) / chi2.median(n - 1) / n))


def noise_rounds(target: float, max_spp: int, spp: int):
    """``render_camera``'s ``more``, fed each round's image: another round while the rounds'
    :func:`mc_noise` (from running luma sums) is above ``target`` and another round keeps
    within ``max_spp`` (at least two rounds: one has no spread to measure). Its ``.got``
    holds {spp, rounds, noise} at the end."""
    acc = {"s1": 0.0, "s2": 0.0, "n": 0}

    def more(image) -> bool:
        y = np.asarray(image, dtype=np.float64) @ np.array(LUMA)
        acc["s1"], acc["s2"], acc["n"] = acc["s1"] + y, acc["s2"] + y * y, acc["n"] + 1
        n = acc["n"]
        got = _mc_noise(acc["s1"], acc["s2"], n)
        more.got = {"spp": int(spp * n), "rounds": n, "noise": got}
        if n < 2:
            return True
        return got > target and (n + 1) * spp <= max_spp

    more.got = None
    return more


def make_sample(spec: Spec | str, index: int, spec_hash_: str | None = None) -> dict[str, bytes]:
    """Render sample ``index`` of ``spec`` (a :class:`Spec` or its canonical JSON) and return
    its files, ``meta.json`` included. A pure function of (spec, index)."""
    from render import scene as scn
    from render.engine import render_camera

    if isinstance(spec, str):
        spec = spec_from_wire(spec)
    h = spec_hash_ or spec_hash(spec)
    mode = spec.dataset.mode
    variant = ensure_variant(mode)
    sc = scene_of_sample(spec, index)
    rig: Rig = sc["rig"]
    hardware = {o.name: o for o in sc["hardware"].cameras}  # the designed entries (bodies)
    check_camera_names([e.name for e in rig.cameras])
    boards, props = sc["boards"], sc["props"]
    lo, hi = sc["room"]
    outs = set(spec.dataset.outputs)
    lighting = spec.lighting.mode
    aovs = tuple(AOV_OUTPUTS[o] for o in OUTPUTS if o in AOV_OUTPUTS and o in outs)
    if outs & set(DEPTH_FORMS) and "depth" not in aovs:
        aovs += ("depth",)
    n_l, light_power, light_state = sc["lights"]
    files: dict[str, bytes] = {}
    cams_labels = {}
    path_noise: dict[str, dict] = {}
    ls = None
    if physical(spec):  # the same lights for every camera
        keep = [(e.position, 0.6) for e in rig.cameras] + [(b.center, 0.8) for b in boards]
        ls = light_set(spec, lo, hi, light_state, n_l, light_power, sc["windows"], keep)
    fixtures = [] if ls is None else ls.fixtures
    lit = {} if ls is None else light_shapes(ls)  # built once for every analytic camera
    exposures: dict[str, dict] = {}
    # a stated exposure: one per sample for the whole rig, from its own stream
    ev = _u(np.random.default_rng([*(int(x) for x in light_state), 2]), spec.lighting.ev100)
    for k, e in enumerate(rig.cameras):
        shapes = world.room_shell(
            lo,
            hi,
            sc["textures"],
            tile_m=sc["tile_m"],
            lighting=lighting,
            brightness=sc["wall_brightness"],
            openings=None if ls is None else ls.openings,
        )
        n_w = sc["windows"]
        shapes.update(lit)
        flat = lighting == "path" or spec.lighting.visible_lights  # the flat panels' mesh
        if ls is None and flat and (n_l > 0 or n_w > 0):
            # the same lights for every camera: a generator from one fixed state
            size = tuple(spec.lighting.light_size)
            shapes["lights"] = partial(
                _lights_in_frame, lo, hi, light_state, n_l, light_power, size, n_w
            )
        if lighting == "path":
            shapes.update(_lit_boards(boards, gloss=ls is not None))
        look = "lens" if ls is not None else "flat"
        for o in hardware.values():  # the other cameras' hardware (its own: render_camera)
            if o.name != e.name or (look == "lens" and o is not e and e.body is None):
                # (a real frame's camera: its body is the hardware's, drawn in the disc)
                shapes.update(scn.body_shapes(o, look=look))
        if props:
            if mode == "mesh":
                shapes.update(
                    world.prop_shapes(props, lighting, sc["wall_brightness"], ply_dir=_tmpdir())
                )
            else:
                shapes.update(world.prop_shapes(props, lighting, sc["wall_brightness"]))
        more = None
        if spec.lighting.path_noise is not None:
            more = noise_rounds(
                spec.lighting.path_noise,
                spec.lighting.max_spp,
                scn.effective_spp(spec.dataset.spp),
            )
        r = render_camera(
            e,
            [] if lighting == "path" else boards,
            mode=mode,
            spp=spec.dataset.spp,
            seed=sc["render_seeds"][k],
            extra_shapes=shapes,
            integrator=lighting,
            max_depth=spec.lighting.max_depth if lighting == "path" else None,
            aovs=aovs + (("albedo", "normal") if spec.dataset.denoise else ()),
            more=more,
            body_look=look,
        )
        if more is not None:
            path_noise[e.name] = more.got
        cam = e.camera()
        circle = circle_of(cam)
        real = isinstance(cam, MeiCamera)  # a real frame: the mask is never the whole image
        # a body, a real frame or a soft rim: not every pixel inside the rim is valid
        has_valid = e.body is not None or real or sc["sensor"].get("rim_soft_px", 0.0) > 0
        valid = valid_mask(e, sc["sensor"]) if has_valid else None
        if has_valid:
            files[camera_files(e.name)["valid"]] = encode_png(
                np.where(valid, 255, 0).astype(np.uint8), rgb=False
            )
        fov = getattr(hardware[e.name].camera(), "perspective_fov_deg", None)
        fixed = camera_params(spec.sensor, spec.dataset.seed, k, fov)  # the camera's optics
        radiance = r.image
        if spec.dataset.denoise:
            from omnistereo.dataset.denoise import denoise_radiance

            radiance = denoise_radiance(r.image, r.albedo, r.normal, cam.valid_mask(),
                                     spec.dataset.denoise)  # fmt: skip
        ex = exposure_of(spec, radiance, circle.inside() if valid is None else valid, ev)
        if ex is not None:  # before the sensor: its noise and clipping see the exposed signal
            exposures[e.name] = ex
            radiance = (radiance * np.float32(ex["gain"])).astype(np.float32)
        sig = apply_sensor(
            radiance,
            {**sc["sensor"], **fixed},
            np.random.default_rng(sc["sensor_seeds"][k]),
            circle.inside(),
            circle,
        )
        enc, gam = sc["sensor"]["encoding"], sc["sensor"].get("gamma")
        fn = camera_files(e.name)
        if "png8" in outs:
            files[fn["png8"]] = encode_png(quantize(sig, enc, 8, gam))
        if "png16" in outs:
            files[fn["png16"]] = encode_png(quantize(sig, enc, 16, gam))
        if "jpeg" in outs:
            files[fn["jpeg"]] = jpeg_bytes(quantize(sig, enc, 8, gam), spec.sensor.jpeg_quality)
        if "exr" in outs:
            files[fn["exr"]] = exr_bytes(sig.astype(np.float32))
        for o in AOV_OUTPUTS:
            if o in outs:
                files[fn[o]] = exr_bytes(getattr(r, o))
                if "npy" in outs:
                    files[fn[f"npy_{o}"]] = npy_bytes(getattr(r, o))
        if "instance" in outs:
            hw = sc["hardware"]
            inst = instance_image(
                e, boards, props, lo, hi, spec, sc["render_seeds"][k], hw, fixtures
            )
            files[fn["instance"]] = encode_png(inst, rgb=False)
        pano_label = {}
        if outs & {"equirect", *DEPTH_FORMS}:
            extra, pano_label = extra_views(
                e,
                quantize(sig, enc, 8, gam),
                r.depth if "depth" in aovs and (outs & {"depth", *DEPTH_FORMS}) else None,
                inst if "instance" in outs else None,
                valid,
                outs,
                spec.dataset.equirect_width,
            )
            files.update(extra)
        image = next(fn[o] for o in ("png8", "png16", "jpeg", "exr") if o in outs)
        cams_labels[e.name] = {
            **camera_label(e, image=image),
            "render_seed": sc["render_seeds"][k],
            **({"equirect": pano_label} if pano_label else {}),
            **(
                {"blind_phi_deg": float(np.degrees(e.blind_phi())), "valid": fn["valid"]}
                if e.body is not None
                else {}
            ),
            **({"valid": fn["valid"]} if has_valid else {}),
            **({"sensor": fixed} if fixed else {}),  # its fixed optics (mirror, lens, pixels)
            # a designed camera on a real frame: what it is built from
            **(
                {"hardware": hardware_label(hardware[e.name])}
                if real and hardware[e.name] is not e and spec.frame.camera is None
                else {}
            ),
        }
    vis = visibility(rig, boards, [*props, *fixtures], sc["hardware"])
    whole = {
        b.name: [e.name for e in rig.cameras if bool(np.all(vis[e.name][b.name][1]))]
        for b in boards
    }
    min_c = spec.scene.boards.min_cameras if sc["board_required"] is None else sc["board_required"]
    min_px = spec.scene.boards.min_square_px
    square_px = {}
    if min_px is not None:  # squares too small to resolve: the camera does not count
        square_px = {b.name: corner_spacing(vis, b) for b in boards}
        for b in boards:
            small = {c for c, v in square_px[b.name].items() if v is None or v < min_px}
            whole[b.name] = [c for c in whole[b.name] if c not in small]
    role = {} if sc["board_role"] is None else {"role": sc["board_role"]}
    labels = {
        "cameras": cams_labels,
        "targets": [
            target_label(
                b,
                pose=b.pose().tolist(),
                instance_id=k + 1,
                seen_whole_by=whole[b.name],
                flagged=len(whole[b.name]) < min_c,
                **role,
                **({"square_px": square_px[b.name]} if min_px is not None else {}),
            )
            for k, b in enumerate(boards)
        ],
        "observations": {
            cam: {
                bn: [[float(p[0]), float(p[1])] if v else None for p, v in zip(uv, ok, strict=True)]
                for bn, (uv, ok) in per.items()
            }
            for cam, per in vis.items()
        },
        "objects": [p.to_dict() for p in props],
        "room": {
            "min": [float(x) for x in lo],
            "max": [float(x) for x in hi],
            "textures": sc["texture_kinds"],
            "tile_m": sc["tile_m"],
            "wall_brightness": sc["wall_brightness"],
        },
        "lighting": {
            "mode": lighting,
            **(
                {"lights": n_l, "power": light_power}
                if lighting == "path" or spec.lighting.visible_lights
                else {}
            ),
            **({"visible_lights": True} if spec.lighting.visible_lights else {}),
            **({"windows": sc["windows"]} if sc["windows"] else {}),
            **(
                {"fixture": spec.lighting.fixture, "outside": spec.lighting.outside}
                if ls is not None
                else {}
            ),
            **({} if ls is None else ls.label()),
            **({"exposure": exposures} if exposures else {}),
        },
        "sensor": sc["sensor"],
        "render": {
            "variant": variant,
            "spp": scn.effective_spp(spec.dataset.spp),  # what the sampler really takes
            **(
                {"spp_requested": spec.dataset.spp}
                if scn.effective_spp(spec.dataset.spp) != spec.dataset.spp
                else {}
            ),
            "seed": sc["render_seeds"][0],  # camera 0's; each camera's is in its entry
            "mode": mode,
            "sampler": scn.DEFAULT_SAMPLER,
            "integrator": lighting,
            **({"path_noise": path_noise} if path_noise else {}),
            **({"denoise": denoise_label(spec.dataset.denoise)} if spec.dataset.denoise else {}),
        },
        "instance_ids": {
            "0": "room, lights or nothing",
            str(MIXED_ID): "mixed pixel",
            **{str(k + 1): b.name for k, b in enumerate(boards)},
            **{str(p.instance_id): p.name for p in props},
        },
        **({"notes": sc["notes"]} if sc["notes"] else {}),
    }
    files["labels.json"] = json_bytes(labels)
    files["rig.json"] = rig.to_json().encode()
    files.update(camera_model_files(rig))
    meta = {
        "index": int(index),
        "sample_seed": sc["sample_seed"],
        "seed_entropy": sc["seed_entropy"],
        "spec_hash": h,
        "variant": variant,
        "versions": versions(),
        "sha256": {n: hashlib.sha256(b).hexdigest() for n, b in sorted(files.items())},
    }
    files["meta.json"] = json_bytes(meta)
    return files
