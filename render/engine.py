"""Rendering a rig's omni-images with Mitsuba 3 and writing the render output directory.

Output directory (written whole through :func:`scenes.outputs.atomic_dir`: a killed or failed
render leaves the earlier result at ``--out`` as it was, never a half directory):
``<camera>.png`` (8-bit, linear radiance, model orientation), optional ``<camera>.exr``
(float RGB), optional AOVs (analytic mode): ``<camera>_depth.exr`` (distance from the
effective viewpoint, metres), ``<camera>_position.exr`` (world position of the first hit),
``<camera>_normal.exr`` (world shading normal), ``<camera>_shape_index.png`` (16-bit:
0 = nothing or a pixel mixing shapes, k = the k-th name of the camera's ``shapes`` list in
``labels.json``), and ``labels.json`` (see the README), written last.
Same seed, same bytes: the sampler is seeded and the box filter keeps each sample in its pixel.

Bounds (:func:`check_render_request`, checked before any work): ``1 <= spp <= MAX_SPP``,
``0 <= seed < 2**32``, ``W * W * spp <= MAX_SAMPLES`` (Mitsuba's one-pass limit, 2^32
samples: above it Mitsuba splits the image into passes and fails on spp values the pass
count does not divide, e.g. ``--spp 11931`` at 600 px) and an estimate of the memory a
camera needs against ``MemAvailable`` in ``/proc/meminfo``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from render import scene as scn
from render.labels import camera_label, observations, observations_single, target_label
from render.settings import (  # noqa: F401  (constants re-exported for callers)
    AOV_TYPES,
    DEFAULT_SPP,
    INTEGRATORS,
    MAX_SAMPLES,
    MAX_SEED,
    MAX_SPP,
    MESH_RING_PX,
    MODES,
    PATH_MAX_DEPTH,
    RenderSettings,
    as_int,
)
from render.variants import choose_variant
from scenes.camera import BuiltCamera, MeiCamera, rim_mask  # noqa: F401  (rim_mask: re-exported)
from scenes.errors import InputError
from scenes.inputs import mem_available
from scenes.interrupts import deferred
from scenes.outputs import atomic_dir, check_output, write_exr, write_json, write_png
from scenes.rig import CameraEntry, Rig
from scenes.targets import Checkerboard

log = logging.getLogger("omnistereo.render")

#: memory per pixel while one camera renders, measured with the LLVM variant (peak RSS at
#: 600/2000/4000 px): analytic ~77 B, mesh ~140 B at MESH_RING_PX = 2 (~600 B at 1 px: the
#: mirror mesh grows with the image)
BYTES_PER_PIXEL = {"analytic": 96, "mesh": 200}
#: the process's resident memory before the first pixel (Mitsuba, drjit, numpy), bytes
BASE_BYTES = 400 * 2**20
#: fraction of ``MemAvailable`` a render may plan to use
MEMORY_FRACTION = 0.8


def check_render_request(sizes, *args, available: int | None = None, **kw) -> dict:
    """Validate a render request before any work; return its estimates.

    Parameters
    ----------
    sizes : image side(s) in pixels, one per camera (an int or an iterable)
    args, kw : a :class:`render.settings.RenderSettings`, or ``spp, seed, mode`` and its
        other fields as keywords (validated by it)
    available : bytes of memory to plan against (default: ``MemAvailable``)

    Returns
    -------
    dict with ``spp`` (what the sampler takes: Mitsuba rounds some counts up, see
    :func:`render.scene.effective_spp`), ``samples`` (the largest W * W * spp of one
    camera), ``bytes`` (the memory estimate of the largest camera) and ``settings``.

    Raises
    ------
    InputError
        one line naming the bound and, when too large, the estimate.
    """
    if args and isinstance(args[0], RenderSettings):
        st = RenderSettings.make(args[0], **kw)
    else:
        st = RenderSettings.make(
            None, **dict(zip(("spp", "seed", "mode"), args, strict=False)), **kw
        )
    spp, sampler, mode = st.spp, st.sampler, st.mode
    sizes = [as_int(s, "image_size") for s in np.atleast_1d(np.asarray(sizes, dtype=object))]
    if not sizes or min(sizes) < 2:
        raise InputError("image_size must be >= 2 pixels")
    W = max(sizes)
    eff = scn.effective_spp(spp, sampler)
    samples = W * W * eff
    if samples > MAX_SAMPLES:
        most = MAX_SAMPLES // (W * W)
        while most > 1 and scn.effective_spp(most, sampler) * W * W > MAX_SAMPLES:
            most -= 1
        raise InputError(
            f"--spp {spp} at {W} x {W} px is {samples:.3g} samples per image, more than "
            f"Mitsuba's 2^32 per pass: use --spp <= {most} at this size"
        )
    per_px = BYTES_PER_PIXEL[mode] + 4 * 3 * (1 + len(st.aovs))
    need = BASE_BYTES + W * W * per_px
    avail = mem_available() if available is None else int(available)
    if avail is not None and need > MEMORY_FRACTION * avail:
        raise InputError(
            f"a {W} x {W} px {mode} render needs about {need / 2**30:.1f} GiB, "
            f"more than {MEMORY_FRACTION:.0%} of the {avail / 2**30:.1f} GiB available: "
            "use a smaller image_size"
        )
    return {"spp": eff, "samples": samples, "bytes": need, "settings": st}


@dataclass
class CameraRender:
    image: np.ndarray  # (W, W, 3) float32 radiance, model orientation
    depth: np.ndarray | None  # (W, W) float32 metres from the viewpoint, NaN where no hit
    position: np.ndarray | None  # (W, W, 3) float32 metres (world), NaN where no hit
    seconds: float
    normal: np.ndarray | None = None  # (W, W, 3) float32 world shading normal, NaN: no hit
    #: (W, W) int32 index into ``shape_names``; -1 where nothing was hit or shapes mix
    shape_index: np.ndarray | None = None
    shape_names: tuple[str, ...] | None = None  # Mitsuba shape ids by ``shape_index``
    albedo: np.ndarray | None = None  # (W, W, 3) float32 first hit's reflectance, 0: no hit
    aovs: tuple[str, ...] = field(default=())
    spp: int = 0  # samples per pixel taken (the sampler may round the request up)


def _split_channels(bitmap) -> dict:
    out = {}
    for name, layer in bitmap.split():
        out[name] = np.array(layer, dtype=np.float32)
    return out


def camera_scene_dict(
    entry: CameraEntry,
    boards: list[Checkerboard],
    settings: RenderSettings | None = None,
    *,
    walls: tuple | None = None,
    extra_shapes: dict | None = None,
    body_look: str = "flat",
    **kw,
) -> dict:
    """The Mitsuba scene dictionary :func:`render_camera` renders (variant already set);
    ``settings`` or its fields as keywords (:meth:`RenderSettings.make`); ``body_look``:
    :func:`render.scene.body_shapes`' ``look`` for the camera's own body."""
    st = RenderSettings.make(settings, **kw)
    mode, spp, seed, sampler = st.mode, st.spp, st.seed, st.sampler
    cam = entry.camera()
    T = entry.cam2world()
    # mesh mode: camera-centred frame scaled to the mirror (see render.scene, render frame);
    # analytic mode: world frame, so AOV positions are world positions
    if mode == "mesh" and isinstance(cam, MeiCamera):
        raise InputError(
            f"camera {entry.name!r} is a calibrated (Mei) camera: it renders in analytic mode "
            "only (there is no designed mirror to mesh)"
        )
    frame = scn.camera_frame(T, 1.0 / cam.rim_radius) if mode == "mesh" else None
    shapes = {}
    for b in boards:
        shapes.update(scn.board_shapes(b, frame=frame))
    if walls is not None:
        shapes.update(scn.room_shapes(*walls, frame=frame))
    shapes.update(scn.body_shapes(entry, frame, look=body_look))  # its own body, if any
    for name, shape in (extra_shapes or {}).items():
        if name in shapes:
            raise InputError(f"extra shape {name!r} collides with a board or wall shape")
        shapes[name] = scn.shape_in_frame(shape, frame)
    built = entry.built_camera()
    if isinstance(built, BuiltCamera):  # misassembled: the real pinhole and mirror
        from render.noncentral_sensor import built_scene_parts

        mirror, sensor = built_scene_parts(built, T, mode, spp, seed, frame, st.ring_px, sampler)
        if mirror is not None:
            shapes["mirror"] = mirror
    elif mode == "mesh":
        shapes["mirror"] = scn.mirror_mesh_shape(cam, T, frame, st.ring_px)
        sensor = scn.pinhole_sensor(cam, T, spp, seed, frame, sampler)
    else:
        from render.omni_sensor import mei_sensor_dict, register

        register()
        make = mei_sensor_dict if isinstance(cam, MeiCamera) else scn.analytic_sensor
        sensor = make(cam, T, spp, seed, sampler)
        if body_look == "lens" and isinstance(cam, MeiCamera):
            sensor["mask_r0"] = 0.0  # the body's disc is traced: its lens shows
    depth = st.depth
    # the depth AOV always comes along: it tells hits from misses for the others
    want = ("depth", *(a for a in st.aovs if a != "depth")) if st.aovs else ()
    aov_spec = tuple((a, AOV_TYPES[a]) for a in want)
    import mitsuba as mi

    kind = "path"
    if st.integrator == "emitter" and not mi.variant().startswith("scalar"):
        # self-lit scenes: the specular chain to an emitter, the same bytes as ``path`` in
        # 0.67x (analytic) / 0.83x (mesh) of its time (render.emission); a Python integrator
        # in scalar_rgb would run once per sample, so that variant keeps ``path``
        from render.emission import register as register_emission

        register_emission()
        kind = "emission_chain"
    d = scn.scene_dict(sensor, shapes, depth, aov_spec, kind)
    if kind == "emission_chain" and d["integrator"]["type"] == "aov":
        # the chain reports the AOVs itself: Mitsuba's ``aov`` integrator would render it
        # twice (once for the image, once with the AOVs), the same bytes in 2.3x the time
        d["integrator"] = {**d["integrator"]["integrator"], "aovs": d["integrator"]["aovs"]}
    elif d["integrator"]["type"] == "aov" and not mi.variant().startswith("scalar"):
        # the same AOVs around ``path`` in one render (render.emission's ``aov_once``)
        from render.emission import register as register_emission

        register_emission()
        d["integrator"] = dict(d["integrator"], type="aov_once")
    return d


def render_camera(
    entry: CameraEntry,
    boards: list[Checkerboard],
    settings: RenderSettings | None = None,
    *,
    walls: tuple | None = None,
    extra_shapes: dict | None = None,
    more=None,
    body_look: str = "flat",
    **kw,
) -> CameraRender:
    """Render one camera of a rig (the Mitsuba variant must be set already).

    Parameters
    ----------
    entry, boards : the camera and the checkerboards (self-lit in the emitter setup)
    settings : :class:`render.settings.RenderSettings` (or its fields as keywords; ``aov``:
        shorthand for ``aovs=("depth", "position")``)
    walls : ``(lo, hi)`` corners of a room box, or None
    extra_shapes : Mitsuba shape dicts (name -> dict) in world coordinates; mesh mode moves
        them into its render frame (``to_world`` premultiplied)
    more : optional ``more(image) -> bool``, called with each round's image (the first
        included): while it says True, another round of the same scene at ``spp`` (seed
        :func:`round_seed`) is rendered; the image is the rounds' mean, ``spp`` their
        total, the AOVs the first round's (exact per pixel)
    body_look : ``"flat"`` or ``"lens"`` (:func:`render.scene.body_shapes`)
    """
    import mitsuba as mi

    st = RenderSettings.make(settings, **kw)
    aovs, seed, mode = st.aovs, st.seed, st.mode
    cam = entry.built_camera()  # its valid pixels (a misassembled camera's rim moves)
    req = check_render_request(max(cam.size), st, available=2**62)
    d = camera_scene_dict(
        entry, boards, st, walls=walls, extra_shapes=extra_shapes, body_look=body_look
    )
    t0 = time.perf_counter()
    with deferred():  # Python plugins' constructors run inside (see scenes.interrupts)
        scene = mi.load_dict(d)
    mi.render(scene, spp=req["spp"], seed=seed)
    layers = _split_channels(scene.sensors()[0].film().bitmap(raw=False))
    names = _shape_ids(scene) if "shape_index" in aovs else None
    inside = _traced(cam, body_look)
    r = _unpack(layers, inside, mode, aovs, names, 0.0)
    r.spp = req["spp"]
    if more is not None:  # further rounds of the loaded scene, averaged (a running sum)
        total, n, image = r.image.astype(np.float64), 1, r.image
        while more(image):
            mi.render(scene, spp=req["spp"], seed=round_seed(seed, n))
            layers = _split_channels(scene.sensors()[0].film().bitmap(raw=False))
            image = _unpack(layers, inside, mode, (), None, 0.0).image
            total += image
            n += 1
        r.image = (total / n).astype(np.float32)
        r.spp *= n
    r.seconds = time.perf_counter() - t0
    return r


def _traced(cam, body_look: str) -> np.ndarray:
    """The pixels a render keeps: the camera's valid mask, with ``body_look = "lens"`` a
    calibrated camera's dead disc too (the body drawn there; the labels' valid mask still
    leaves it out)."""
    if body_look == "lens" and isinstance(cam, MeiCamera) and cam.mask is not None:
        from dataclasses import replace

        from scenes.camera import ValidMask

        m = cam.mask
        return replace(cam, mask=ValidMask(tuple(m.center), float(m.radius))).valid_mask()
    return cam.valid_mask()


def round_seed(seed: int, k: int) -> int:
    """The render seed of round ``k`` of :func:`render_camera`'s ``more`` (0: ``seed``)."""
    return int((seed + k * 0x9E3779B9) % 2**32)


def _shape_ids(scene) -> tuple[str, ...]:
    """Shape names by Mitsuba's ``shape_index`` AOV value - 1 (the value is the shape's
    registry id in JIT variants, not its place in ``scene.shapes()``)."""
    import drjit as dr
    import mitsuba as mi

    by_id = {}
    for shape in scene.shapes():
        rid = int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))[0])
        by_id[rid] = shape.id()
    n = max(by_id, default=0)
    return tuple(by_id.get(k, "") for k in range(1, n + 1))


def _unpack(layers, inside, mode, aovs, names, seconds) -> CameraRender:
    rgb = layers.get("<root>", layers.get("root"))
    if rgb is None:  # named by the aov integrator
        rgb = layers["integrator"]
    img = np.ascontiguousarray(rgb[..., :3], dtype=np.float32)
    if mode == "mesh":
        img = np.ascontiguousarray(img[:, ::-1])  # pinhole image -> model orientation
    img[~inside] = 0.0
    r = CameraRender(img, None, None, seconds, aovs=aovs)
    if not aovs:
        return r
    dd = layers["dd"]
    dd = dd[..., 0] if dd.ndim == 3 else dd
    hit = (dd > 0) & inside
    if "depth" in aovs:
        r.depth = np.where(hit, dd, np.nan).astype(np.float32)
    if "position" in aovs:
        r.position = np.where(hit[..., None], layers["pp"], np.nan).astype(np.float32)
    if "normal" in aovs:
        r.normal = np.where(hit[..., None], layers["nn"], np.nan).astype(np.float32)
    if "albedo" in aovs:
        r.albedo = np.where(hit[..., None], layers["al"], 0.0).astype(np.float32)
    if "shape_index" in aovs:
        si = layers["si"]
        si = (si[..., 0] if si.ndim == 3 else si).astype(np.float64)
        k = np.rint(si)
        # Mitsuba's shape_index is the shape's registry id (>= 1; 0: no hit); a pixel whose
        # samples hit different shapes averages them to a non-integer
        pure = hit & (np.abs(si - k) < 1e-4 * np.maximum(k, 1.0)) & (k >= 1)
        r.shape_index = np.where(pure, k - 1, -1).astype(np.int32)
        r.shape_names = names
    return r


def to_png8(img: np.ndarray) -> np.ndarray:
    """Linear radiance in [0, 1] -> 8-bit (no gamma: edges stay where the radiance puts them)."""
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def render_rig(
    rig: Rig,
    boards: list[Checkerboard],
    out_dir,
    settings: RenderSettings | None = None,
    *,
    variant: str | None = None,
    exr: bool = False,
    walls: tuple | None = None,
    progress: bool = True,
    per_board: bool = False,
    extra_shapes: dict | None = None,
    **kw,
) -> dict:
    """Render every camera of ``rig`` and write the render output directory; return the labels.

    The directory is built beside ``out_dir`` and renamed into place when complete
    (:func:`scenes.outputs.atomic_dir`): an earlier result stays whole until then, a second
    writer is refused. The request is validated first (:func:`check_render_request`).

    ``per_board``: also render each board alone (``<camera>__<board>.png``), so that boards
    that hide each other in the joint scene can each be measured; their labels are in
    ``observations_alone`` (visibility without the other boards) and ``per_board``.
    """
    st = RenderSettings.make(settings, **kw)
    mode, spp, seed, aovs = st.mode, st.spp, st.seed, st.aovs
    req = check_render_request([max(e.camera().size) for e in rig.cameras], st)
    kind = st.sampler_name
    if req["spp"] != spp:
        log.info("spp %d rounded up to %d: the %s sampler's grid", spp, req["spp"], kind)
    out = check_output(out_dir, want_dir=True, kind="render")
    chosen = choose_variant(variant, mode)
    scene_kw = dict(walls=walls, extra_shapes=extra_shapes)
    labels = {
        "cameras": {},
        "targets": [],
        "observations": observations(rig, boards),
        "render": {
            "variant": chosen,
            "spp": int(req["spp"]),
            "seed": int(seed),
            "mode": mode,
            "sampler": kind,
        },
    }
    if req["spp"] != spp:
        labels["render"]["spp_requested"] = int(spp)
    if st.integrator != "emitter":
        labels["render"]["integrator"] = st.integrator
    for b in boards:
        labels["targets"].append(target_label(b))
    timings = {}
    entries = list(rig.cameras)
    prog = None
    if progress and len(entries) > 1:
        from rich.progress import Progress

        prog = Progress(transient=True)
        prog.start()
        task = prog.add_task("rendering", total=len(entries))
    alone = RenderSettings.make(st, aovs=())  # a board alone: its image only
    try:
        with atomic_dir(out, kind="render") as tmp:
            for entry in entries:
                r = render_camera(entry, boards, st, **scene_kw)
                name = entry.name
                files = {"image": f"{name}.png"}
                write_png(tmp / files["image"], to_png8(r.image))
                if exr:
                    files["exr"] = f"{name}.exr"
                    write_exr(tmp / files["exr"], r.image)
                for a in aovs:
                    if a == "shape_index":
                        fn = f"{name}_shape_index.png"
                        write_png(tmp / fn, (r.shape_index + 1).astype(np.uint16), rgb=False)
                    else:
                        fn = f"{name}_{a}.exr"
                        write_exr(tmp / fn, getattr(r, a))
                    files[a] = fn
                labels["cameras"][name] = camera_label(entry, **files)
                if r.shape_names is not None:
                    labels["cameras"][name]["shapes"] = list(r.shape_names)
                timings[name] = r.seconds
                if per_board:
                    labels.setdefault("per_board", {})[name] = {}
                    for b in boards:
                        rb = render_camera(entry, [b], alone, **scene_kw)
                        fn = f"{name}__{b.name}.png"
                        write_png(tmp / fn, to_png8(rb.image))
                        labels["per_board"][name][b.name] = fn
                if prog is not None:
                    prog.advance(task)
            if per_board:
                labels["observations_alone"] = {
                    e.name: {b.name: observations_single(e, b) for b in boards} for e in rig.cameras
                }
            write_json(tmp / "labels.json", labels)  # last: it names only files written
    finally:
        if prog is not None:
            prog.stop()
    log.info(
        "rendered %d cameras (%s, %s) in %.2f s", len(entries), chosen, mode, sum(timings.values())
    )
    labels["_timings"] = timings
    return labels
