"""Procedural worlds for renders and datasets: textures, textured room shells, clutter props,
obstacles — all as numpy arrays and Mitsuba scene dicts, nothing downloaded.

Textures are tileable float32 arrays ``(H, W, 3)`` in ``[0, 1]`` (linear RGB), made from a
``numpy.random.Generator`` so the same generator state gives the same bytes:

=========== ===========================================================================
``checker`` ``n x n`` squares of two colours
``noise``   band-limited (1/f^beta) noise between two colours, tileable through the FFT
``stripes`` ``n`` stripes of two colours along u
``bricks``  running-bond bricks with mortar lines and per-brick colour jitter
``grid``    a 1-tile grid (lines on the tile's border): with ``tile_m = 1`` a 1 m grid
=========== ===========================================================================

and realistic kinds, low in saturation, whose detail is micro-structure (no pattern that
repeats inside a tile, no visible seams: every component is periodic on the tile):

============ ==========================================================================
``plaster``  painted plaster: an off-white with faint roller marks and fine grain
``concrete`` grey concrete: cloudy mottling, fine grain and small dark pores
``carpet``   a dark, slightly tinted carpet: strong per-fibre grain over faint mottling
``wood``     wood grain: stretched fibres and growth rings along u, brown, varnished look
``fabric``   woven cloth: fine warp and weft over faint mottling (asset detail)
============ ==========================================================================

A texture is placed on a rectangle with ``tile_m`` metres per tile (``wrap_mode = repeat``),
so walls of any size show squares of the same physical size.

Room shell: floor, ceiling and four walls of a box, facing inward, named like
:func:`render.scene.room_shapes` (``wall_x-`` ... ``wall_z+``). ``lighting = "emitter"``
makes every face a self-lit area emitter whose radiance is its texture (noise-free renders);
``"path"`` makes them diffuse with the texture as albedo, to be lit by :func:`lights`.

Props (clutter, obstacles): triangle meshes from trimesh primitives or boxes, in world metres,
each with an ``instance_id`` (1, 2, ...; 0 is "no prop"), turned into ``mi.Mesh`` shapes by
:func:`prop_shapes`. Every builder takes the 4x4 ``frame`` of :func:`render.scene.render_frame`
(None: world frame) so mesh-mode scenes can be built camera-centred.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np

from render.scene import _apply, _rect, _transform, box_faces
from scenes import occlusion

TEXTURE_KINDS = (
    "checker", "noise", "stripes", "bricks", "grid", "plaster", "concrete", "carpet", "wood",
    "fabric",
)  # fmt: skip
#: the realistic kinds (low saturation, micro-detail)
REAL_TEXTURES = ("plaster", "concrete", "carpet", "wood", "fabric")
PROP_KINDS = ("box", "sphere", "cylinder", "capsule", "cone")
LIGHTINGS = ("emitter", "path")
#: face names of a room shell, in build order
FACES = tuple(f"wall_{a}{s}" for a in "xyz" for s in "-+")
#: texture side in pixels (tiles repeat, so this is per tile)
TEX_PX = 256


# --- textures ------------------------------------------------------------------------------


def _colours(rng: np.random.Generator, lo: float = 0.1, hi: float = 0.9) -> np.ndarray:
    """(2, 3) two random colours that differ in brightness by at least 0.25 (so edges show)."""
    c = rng.uniform(lo, hi, size=(2, 3))
    m = c.mean(axis=1)
    if abs(m[0] - m[1]) < 0.25:
        shift = 0.25 - abs(m[0] - m[1])
        k = int(np.argmax(m))
        c[k] = np.clip(c[k] + shift, 0.0, 1.0)
        c[1 - k] = np.clip(c[1 - k] - shift, 0.0, 1.0)
    return c


def _blend(t: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(H, W) weights in [0, 1] -> (H, W, 3) between colours c[0] and c[1]."""
    t = t[..., None]
    return ((1.0 - t) * c[0] + t * c[1]).astype(np.float32)


def checker(rng: np.random.Generator, size: int = TEX_PX, n: int | None = None) -> np.ndarray:
    n = int(rng.integers(2, 9)) if n is None else int(n)
    y, x = np.mgrid[0:size, 0:size]
    t = ((x * n // size + y * n // size) % 2).astype(float)
    return _blend(t, _colours(rng))


def noise(rng: np.random.Generator, size: int = TEX_PX, beta: float | None = None) -> np.ndarray:
    beta = float(rng.uniform(1.0, 2.5)) if beta is None else float(beta)
    w = rng.standard_normal((size, size))
    f = np.fft.fftfreq(size)
    r = np.hypot(f[:, None], f[None, :])
    r[0, 0] = 1.0
    spec = np.fft.fft2(w) / r**beta
    spec[0, 0] = 0.0
    t = np.real(np.fft.ifft2(spec))  # periodic, so the texture tiles
    t = (t - t.min()) / max(float(np.ptp(t)), 1e-12)
    return _blend(t, _colours(rng))


def stripes(rng: np.random.Generator, size: int = TEX_PX, n: int | None = None) -> np.ndarray:
    n = int(rng.integers(2, 12)) if n is None else int(n)
    x = np.arange(size)
    t = ((x * 2 * n // size) % 2).astype(float)
    return _blend(np.broadcast_to(t[None, :], (size, size)), _colours(rng))


def bricks(rng: np.random.Generator, size: int = TEX_PX, rows: int | None = None) -> np.ndarray:
    rows = int(rng.choice([4, 6, 8])) if rows is None else int(rows)
    per_row = 2
    bh = size // rows
    bw = size // per_row
    mortar = max(1, size // 64)
    y, x = np.mgrid[0:size, 0:size]
    row = y // bh
    xs = (x + (row % 2) * (bw // 2)) % size
    col = xs // bw
    is_mortar = ((y % bh) < mortar) | ((xs % bw) < mortar)
    c = _colours(rng, 0.2, 0.8)
    jitter = rng.uniform(-0.08, 0.08, size=(rows, per_row))
    img = np.empty((size, size, 3), dtype=np.float32)
    img[:] = c[1]
    img += jitter[row % rows, col % per_row][..., None].astype(np.float32)
    img[is_mortar] = np.float32(np.clip(c[0].mean() * 0.5 + 0.6, 0, 1))
    return np.clip(img, 0.0, 1.0).astype(np.float32)


def grid(
    size: int = TEX_PX,
    line_frac: float = 0.03,
    background=(0.55, 0.55, 0.55),
    line=(0.1, 0.1, 0.1),
) -> np.ndarray:
    """One grid tile: ``line`` colour on the tile's border (half a line on each edge), so
    repeated tiles draw lines exactly at tile boundaries. Deterministic (no generator)."""
    w = max(1, round(line_frac * size / 2))
    y, x = np.mgrid[0:size, 0:size]
    on = (x < w) | (x >= size - w) | (y < w) | (y >= size - w)
    img = np.empty((size, size, 3), dtype=np.float32)
    img[:] = np.asarray(background, dtype=np.float32)
    img[on] = np.asarray(line, dtype=np.float32)
    return img


def _field(rng, size: int, beta: float, aniso: float = 1.0) -> np.ndarray:
    """(size, size) zero-mean unit-std 1/f^beta noise, periodic on the tile; ``aniso`` > 1
    stretches it along u (x) (fibres, grain)."""
    w = rng.standard_normal((size, size)).astype(np.float32)
    r = np.hypot(np.fft.fftfreq(size)[:, None], aniso * np.fft.rfftfreq(size)[None, :])
    r[0, 0] = 1.0
    spec = np.fft.rfft2(w) / (r**beta).astype(np.float32)
    spec[0, 0] = 0.0
    t = np.fft.irfft2(spec, s=(size, size))
    return t / max(float(t.std()), 1e-12)


def _tinted(rng, lo: float, hi: float, sat: float, hue=None) -> np.ndarray:
    """(3,) a linear colour of brightness in [lo, hi] tinted by at most ``sat``."""
    v = rng.uniform(lo, hi)
    h = rng.uniform(0, 2 * np.pi) if hue is None else hue
    tint = sat * rng.uniform(0.3, 1.0) * np.cos(h - np.array([0.0, 2.094, -2.094]))
    return np.clip(v * (1.0 + tint), 0.0, 1.0)


def _shade(colour, detail) -> np.ndarray:
    """(H, W, 3) ``colour`` times ``1 + detail`` (relative brightness), in [0, 1]."""
    img = np.asarray(colour, dtype=float)[None, None, :] * (1.0 + detail[..., None])
    return np.clip(img, 0.0, 1.0).astype(np.float32)


def plaster(rng: np.random.Generator, size: int = TEX_PX) -> np.ndarray:
    c = _tinted(rng, 0.55, 0.85, 0.05, hue=rng.uniform(0.7, 1.4))  # warm whites
    d = 0.025 * _field(rng, size, 1.6) + 0.012 * _field(rng, size, 0.3)
    d += 0.01 * _field(rng, size, 1.2, aniso=0.25)  # roller marks, vertical
    return _shade(c, d)


def concrete(rng: np.random.Generator, size: int = TEX_PX) -> np.ndarray:
    c = _tinted(rng, 0.28, 0.5, 0.04)
    d = 0.08 * _field(rng, size, 1.4) + 0.04 * _field(rng, size, 0.4)
    pores = rng.random((size, size)) < 0.004
    d = d - 0.35 * pores
    return _shade(c, d)


def carpet(rng: np.random.Generator, size: int = TEX_PX) -> np.ndarray:
    c = _tinted(rng, 0.07, 0.25, 0.18)
    d = 0.18 * _field(rng, size, 0.15) + 0.06 * _field(rng, size, 1.5)
    return _shade(c, d)


def wood(rng: np.random.Generator, size: int = TEX_PX) -> np.ndarray:
    v = rng.uniform(0.25, 0.55)
    c = np.array([v, v * rng.uniform(0.62, 0.7), v * rng.uniform(0.42, 0.5)])
    y = np.arange(size)[:, None] / size
    warp = 0.04 * _field(rng, size, 1.8, aniso=6.0)
    k = int(rng.integers(3, 9))  # growth rings per tile (an integer: periodic)
    rings = np.sin(2 * np.pi * (k * y + warp))
    d = 0.07 * rings + 0.06 * _field(rng, size, 0.6, aniso=8.0) + 0.03 * _field(rng, size, 1.5)
    return _shade(c, d)


def fabric(rng: np.random.Generator, size: int = TEX_PX) -> np.ndarray:
    c = _tinted(rng, 0.2, 0.6, 0.1)
    y, x = np.mgrid[0:size, 0:size]
    n = size // 4  # threads per tile
    weave = 0.05 * np.sin(2 * np.pi * n * x / size) * np.sin(2 * np.pi * n * y / size)
    d = weave + 0.05 * _field(rng, size, 0.2) + 0.03 * _field(rng, size, 1.5)
    return _shade(c, d)


def make_texture(kind: str, rng: np.random.Generator | None = None, size: int = TEX_PX):
    """A texture by name (see :data:`TEXTURE_KINDS`); ``grid`` needs no generator."""
    if kind == "grid":
        return grid(size)
    if rng is None:
        raise ValueError(f"texture {kind!r} needs a random generator")
    fn = {
        "checker": checker, "noise": noise, "stripes": stripes, "bricks": bricks,
        "plaster": plaster, "concrete": concrete, "carpet": carpet, "wood": wood,
        "fabric": fabric,
    }.get(kind)  # fmt: skip
    if fn is None:
        raise ValueError(f"unknown texture {kind!r} (one of {', '.join(TEXTURE_KINDS)})")
    return fn(rng, size)


def texture_dict(img: np.ndarray, repeat_uv=(1.0, 1.0), scale: float = 1.0) -> dict:
    """A Mitsuba ``bitmap`` texture of ``img`` (linear float RGB), repeated ``repeat_uv``
    times over the shape's uv square, multiplied by ``scale``.

    In JIT variants the repeat is applied by :data:`TILED` (a kernel parameter): the
    ``bitmap``'s own ``to_uv`` is a scalar transform that Dr.Jit bakes into the kernel as a
    literal, so every room of new size recompiled the render kernel (0.13 s per dataset
    sample, measured); the same bytes either way (tested).
    """
    import mitsuba as mi

    data = np.ascontiguousarray(np.asarray(img, dtype=np.float32) * np.float32(scale))
    ru, rv = float(repeat_uv[0]), float(repeat_uv[1])
    jit = not mi.variant().startswith("scalar")
    d = {
        "type": "bitmap",
        "bitmap": mi.Bitmap(data),
        "filter_type": "bilinear",
        "wrap_mode": "repeat",
        "raw": True,
        "to_uv": mi.ScalarTransform4f().scale([1.0, 1.0, 1.0] if jit else [ru, rv, 1.0]),
    }
    if not jit:
        return d
    _register_tiled()
    return {"type": TILED, "repeat_u": ru, "repeat_v": rv, "texture": d}


#: the texture plugin that repeats a nested texture ``repeat_u`` x ``repeat_v`` times, the
#: repeat counts opaque (not literals) so that a new room reuses the compiled kernel
TILED = "omni_tiled"
_tiled_variants: set[str] = set()


def _register_tiled() -> None:
    import drjit as dr
    import mitsuba as mi

    if mi.variant() in _tiled_variants:
        return

    class Tiled(mi.Texture):
        def __init__(self, props):
            super().__init__(props)
            self.inner = props["texture"]
            self.ru = float(props["repeat_u"])
            self.rv = float(props["repeat_v"])
            self.su = dr.opaque(mi.Float, self.ru)
            self.sv = dr.opaque(mi.Float, self.rv)

        def _si(self, si):
            si = mi.SurfaceInteraction3f(si)
            si.uv = mi.Point2f(si.uv.x * self.su, si.uv.y * self.sv)
            return si

        def eval(self, si, active=True):
            return self.inner.eval(self._si(si), active)

        def eval_1(self, si, active=True):
            return self.inner.eval_1(self._si(si), active)

        def eval_3(self, si, active=True):
            return self.inner.eval_3(self._si(si), active)

        def mean(self):
            return self.inner.mean()

        def is_spatially_varying(self):
            return True

        def traverse(self, callback):
            pass

        def to_string(self):
            return f"Tiled[{self.ru} x {self.rv}, {self.inner}]"

    mi.register_texture(TILED, lambda props: Tiled(props))
    _tiled_variants.add(mi.variant())


# --- room shell and lights ---------------------------------------------------------------


def room_shell(
    lo,
    hi,
    textures: dict,
    *,
    tile_m: float = 1.0,
    lighting: str = "emitter",
    brightness: float = 1.0,
    frame=None,
    openings: dict | None = None,
) -> dict:
    """Six textured faces of the box ``lo``-``hi`` (metres), facing inward.

    Parameters
    ----------
    textures : ``{face name: (H, W, 3) float array}`` for each of :data:`FACES` (a missing
        face gets a mid grey)
    tile_m : metres per texture tile on every face
    lighting : ``"emitter"`` (faces emit their texture times ``brightness``) or ``"path"``
        (faces are diffuse with the texture as albedo)
    openings : ``{face name: [(s0, s1, t0, t1), ...]}``, ``"path"`` only: holes (windows)
        in a face, in metres along its two axes from its centre
        (:func:`render.lights.window_openings`); such a face is a mesh with the same uv
        mapping as the rectangle, its texture continuous round the holes
    """
    if lighting not in LIGHTINGS:
        raise ValueError(f"unknown lighting {lighting!r}")
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}
    grey = np.full((2, 2, 3), 0.5, dtype=np.float32)
    shapes = {}
    for name, center, a1, a2, normal, hw, hh in box_faces(lo, hi):
        img = textures.get(name, grey)
        rep = (2 * hw / tile_m, 2 * hh / tile_m)
        T = _apply(frame, _rect(center, a1, a2, normal, hw, hh))
        if lighting == "emitter":
            d = {
                "type": "rectangle",
                "to_world": _transform(T),
                "bsdf": black,
                "emitter": {"type": "area", "radiance": texture_dict(img, rep, brightness)},
            }
        elif openings and openings.get(name):
            bsdf = {"type": "diffuse", "reflectance": texture_dict(img, rep)}
            # a mesh: built for the renderer's frame when it asks (``frame -> mi.Mesh``)
            d = partial(_holed_face, name, T, openings[name], hw, hh, bsdf)
        else:
            d = {
                "type": "rectangle",
                "to_world": _transform(T),
                "bsdf": {"type": "diffuse", "reflectance": texture_dict(img, rep)},
            }
        shapes[name] = d
    return shapes


def _holed_face(name, T, holes, hw, hh, bsdf, frame=None):
    """A rectangle face (``T``: local [-1, 1]^2 -> world, as ``rectangle``) less the
    ``holes`` ``(s0, s1, t0, t1)`` (metres along its axes from its centre), as an
    ``mi.Mesh`` of the grid cells outside every hole, with the rectangle's uv, in
    ``frame``."""
    import mitsuba as mi

    T = _apply(frame, T)
    H = np.asarray(holes, dtype=float).reshape(-1, 4)
    sb = np.unique(np.clip(np.concatenate([[-hw, hw], H[:, 0], H[:, 1]]), -hw, hw))
    tb = np.unique(np.clip(np.concatenate([[-hh, hh], H[:, 2], H[:, 3]]), -hh, hh))
    V, UV, F = [], [], []
    for i in range(len(sb) - 1):
        for j in range(len(tb) - 1):
            sm, tm = 0.5 * (sb[i] + sb[i + 1]), 0.5 * (tb[j] + tb[j + 1])
            inside = (H[:, 0] < sm) & (sm < H[:, 1]) & (H[:, 2] < tm) & (tm < H[:, 3])
            if inside.any():
                continue
            k = len(V)
            for s_, t_ in ((sb[i], tb[j]), (sb[i + 1], tb[j]), (sb[i + 1], tb[j + 1]),
                           (sb[i], tb[j + 1])):  # fmt: skip
                x, y = s_ / hw, t_ / hh
                V.append((T @ np.array([x, y, 0.0, 1.0]))[:3])
                UV.append((0.5 * x + 0.5, 0.5 * y + 0.5))
            F += [(k, k + 1, k + 2), (k, k + 2, k + 3)]  # counter-clockwise: the normal
    props_ = mi.Properties()
    props_["bsdf"] = mi.load_dict(bsdf)
    m = mi.Mesh(name, len(V), len(F), props=props_, has_vertex_texcoords=True)
    params = mi.traverse(m)
    params["vertex_positions"] = mi.Float(np.asarray(V, dtype=np.float32).ravel())
    params["vertex_texcoords"] = mi.Float(np.asarray(UV, dtype=np.float32).ravel())
    params["faces"] = mi.UInt32(np.asarray(F, dtype=np.uint32).ravel())
    params.update()
    return m


def light_prop(
    lo, hi, rng: np.random.Generator, count: int = 2, power: float = 3.0, size=(0.1, 0.25)
) -> Prop:
    """``count`` square area lights just below the ceiling of the box, facing down, as ONE
    emitting mesh (sizes and places from ``rng``, one colour temperature).

    One emitter, not one per light: with several emitters Mitsuba's JIT path tracer gave
    different noise from run to run for the same seed (the emitters' registry ids, reused
    from freed objects, changed between runs; measured), which would break same seed -> same
    bytes. No environment either: the room is closed, it would add nothing. ``size``: the
    range of each light's half side, a fraction of the room's smaller horizontal side.
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    ext = hi - lo
    warm = rng.uniform(0.85, 1.0)
    V, F = [], []
    for k in range(int(count)):
        half = rng.uniform(size[0], size[1]) * min(ext[0], ext[1])
        xy = lo[:2] + rng.uniform(0.25, 0.75, 2) * ext[:2]
        z = hi[2] - 1e-3 * max(ext[2], 1.0)
        sq = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
        V += [(xy[0] + sx * half, xy[1] + sy * half, z) for sx, sy in sq]
        b = 4 * k
        F += [(b, b + 2, b + 1), (b, b + 3, b + 2)]  # wound so the normal is -z (down)
    colour = (power, power * warm, power * warm**2)
    return Prop(
        "lights",
        "light",
        np.array(V, dtype=float).reshape(-1, 3),
        np.array(F, dtype=int).reshape(-1, 3),
        colour,
        0,
    )


def lights(
    lo, hi, rng: np.random.Generator, count: int = 2, power: float = 3.0, frame=None,
    size=(0.1, 0.25),
):  # fmt: skip
    """``{"lights": mi.Mesh}``: :func:`light_prop` as an area emitter, for ``lighting = "path"``
    (nothing when ``count`` is 0)."""
    if int(count) < 1:
        return {}
    return prop_shapes([light_prop(lo, hi, rng, count, power, size)], "emitter", 1.0, frame)


# --- props: clutter and obstacles --------------------------------------------------------


@dataclass(frozen=True)
class PropPart:
    """Faces ``start:stop`` of a prop's mesh made of one :class:`scenes.assets.Look`
    (``smooth``: shaded with vertex normals)."""

    name: str
    start: int
    stop: int
    look: object  # scenes.assets.Look
    smooth: bool = False


@dataclass
class Prop:
    """A triangle mesh in world metres with a flat material and an instance id (>= 1);
    an asset's prop (:func:`render.assets.asset_prop`) holds ``parts``, each with its own
    look (one instance, one occluder)."""

    name: str
    kind: str
    vertices: np.ndarray  # (n, 3) float64, world metres
    faces: np.ndarray  # (m, 3) int
    colour: tuple
    instance_id: int
    material: str = "diffuse"  # diffuse | plastic
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))  # local -> world
    parts: tuple = ()  # PropPart, for assets

    def trimesh(self):
        """The mesh as a trimesh (kept while ``vertices`` and ``faces`` are the same arrays,
        so its ray-casting tree is built once)."""
        import trimesh

        key = (id(self.vertices), id(self.faces))
        got = self.__dict__.get("_trimesh")
        if got is None or got[0] != key:
            got = (key, trimesh.Trimesh(self.vertices, self.faces, process=False))
            self.__dict__["_trimesh"] = got
        return got[1]

    def to_dict(self) -> dict:
        lo = self.vertices.min(axis=0)
        hi = self.vertices.max(axis=0)
        return {
            "name": self.name,
            "kind": self.kind,
            "instance_id": int(self.instance_id),
            "material": self.material,
            "colour": [float(c) for c in self.colour],
            "pose": np.asarray(self.pose, dtype=float).tolist(),
            "bounds": [lo.tolist(), hi.tolist()],
            **(
                {"parts": [{"name": q.name, **q.look.to_dict()} for q in self.parts]}
                if self.parts
                else {}
            ),
        }


def _primitive(kind: str, size: float, rng: np.random.Generator):
    import trimesh

    if kind == "box":
        return trimesh.creation.box(extents=size * rng.uniform(0.4, 1.0, 3))
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=size / 2)
    if kind == "cylinder":
        return trimesh.creation.cylinder(
            radius=size * rng.uniform(0.15, 0.5), height=size, sections=24
        )
    if kind == "capsule":
        return trimesh.creation.capsule(
            height=size * 0.6, radius=size * rng.uniform(0.1, 0.25), count=[12, 12]
        )
    if kind == "cone":
        return trimesh.creation.cone(radius=size * rng.uniform(0.2, 0.5), height=size, sections=24)
    raise ValueError(f"unknown prop kind {kind!r}")


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """(3, 3) uniform random rotation (Shoemake's quaternion from three uniforms)."""
    u1, u2, u3 = rng.random(3)
    q = np.array(
        [
            np.sqrt(1 - u1) * np.sin(2 * np.pi * u2),
            np.sqrt(1 - u1) * np.cos(2 * np.pi * u2),
            np.sqrt(u1) * np.sin(2 * np.pi * u3),
            np.sqrt(u1) * np.cos(2 * np.pi * u3),
        ]
    )
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def clutter(
    rng: np.random.Generator,
    count: int,
    lo,
    hi,
    size_range=(0.2, 0.8),
    keep_out=(),
    first_id: int = 1,
    kinds=PROP_KINDS,
    tries: int = 20,
) -> list[Prop]:
    """``count`` random primitives inside the box ``lo``-``hi`` (random kind, size, pose,
    colour, material), each at least its own radius away from every ``(centre, radius)`` in
    ``keep_out`` (cameras, boards). A prop that finds no free place in ``tries`` is dropped."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    props = []
    for k in range(int(count)):
        kind = str(rng.choice(list(kinds)))
        size = float(rng.uniform(*size_range))
        mesh = _primitive(kind, size, rng)
        R = random_rotation(rng)
        V0 = np.asarray(mesh.vertices, dtype=float) @ R.T
        rad = float(np.linalg.norm(V0, axis=1).max())
        colour = tuple(float(c) for c in rng.uniform(0.1, 0.9, 3))
        material = str(rng.choice(["diffuse", "plastic"]))
        placed = None
        for _ in range(tries):
            p = rng.uniform(lo + rad, np.maximum(hi - rad, lo + rad))
            if rng.random() < 0.5:  # half rest on the floor
                p[2] = lo[2] - V0[:, 2].min()
            if all(np.linalg.norm(p - np.asarray(c)) > rad + r for c, r in keep_out):
                placed = p
                break
        if placed is None:
            continue
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = placed
        props.append(
            Prop(
                f"prop{k}",
                kind,
                V0 + placed,
                np.asarray(mesh.faces),
                colour,
                first_id + len(props),
                material,
                T,
            )
        )
    return props


def box_prop(name: str, lo, hi, instance_id: int, colour=(0.6, 0.45, 0.3)) -> Prop:
    """An axis-aligned box (a room obstacle) as a prop."""
    import trimesh

    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    m = trimesh.creation.box(extents=np.maximum(hi - lo, 1e-6))
    T = np.eye(4)
    T[:3, 3] = 0.5 * (lo + hi)
    return Prop(
        name,
        "box",
        np.asarray(m.vertices) + T[:3, 3],
        np.asarray(m.faces),
        tuple(colour),
        instance_id,
        "diffuse",
        T,
    )


def mesh_prop(name: str, mesh, instance_id: int, colour=(0.6, 0.45, 0.3)) -> Prop:
    """A trimesh mesh (world metres, e.g. a room's obstacle mesh) as a prop."""
    return Prop(
        name,
        "mesh",
        np.asarray(mesh.vertices, dtype=float),
        np.asarray(mesh.faces),
        tuple(colour),
        instance_id,
    )


def _material(prop: Prop, lighting: str, brightness: float) -> dict:
    rgb = {"type": "rgb", "value": list(prop.colour)}
    if lighting == "emitter":
        return {
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0] * 3}},
            "emitter": {
                "type": "area",
                "radiance": {"type": "rgb", "value": [c * brightness for c in prop.colour]},
            },
        }
    if prop.material == "plastic":
        return {"bsdf": {"type": "roughplastic", "diffuse_reflectance": rgb, "alpha": 0.2}}
    return {"bsdf": {"type": "diffuse", "reflectance": rgb}}


def _ply_bytes(V, F, uv=None) -> bytes:
    """A binary little-endian PLY of a triangle mesh (with ``u, v`` per vertex if given)."""
    V = np.asarray(V, dtype="<f4")
    cols = [V] if uv is None else [V, np.asarray(uv, dtype="<f4")]
    props = "".join(
        f"property float {k}\n" for k in ("x", "y", "z", "u", "v")[: 3 + 2 * (uv is not None)]
    )
    head = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(V)}\n{props}"
        f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    verts = np.ascontiguousarray(np.concatenate(cols, axis=1), dtype="<f4").tobytes()
    face = np.zeros(len(F), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"], face["i"] = 3, np.asarray(F)
    return head + verts + face.tobytes()


def _mesh_pieces(p: Prop, lighting: str, brightness: float, V: np.ndarray):
    """``(name, vertices, faces, uv or None, smooth, material)`` for each shape of ``p``:
    one for a plain prop, one per part for an asset."""
    if not p.parts:
        return [(p.name, V, np.asarray(p.faces), None, False, _material(p, lighting, brightness))]
    from render.assets import box_uv, material

    out = []
    for q in p.parts:
        F = np.asarray(p.faces)[q.start : q.stop]
        used, inv = np.unique(F, return_inverse=True)
        Vq, Fq = V[used], inv.reshape(F.shape)
        uv = None
        if q.look.texture is not None and not q.smooth:
            Vq, Fq, uv = box_uv(Vq, Fq, q.look.texture_m)
        mat = material(q.look, lighting, brightness, uv is not None)
        out.append((f"{p.name}__{q.name}", Vq, Fq, uv, q.smooth, mat))
    return out


def prop_shapes(
    props: list[Prop], lighting: str = "emitter", brightness: float = 1.0, frame=None, ply_dir=None
):
    """Shapes for ``mi.load_dict`` (the Mitsuba variant must be set): ``{name: mi.Mesh}``
    built from the vertex buffers, or with ``ply_dir`` ``{name: ply dict}`` (binary PLY files
    named by their content hash in ``ply_dir``, identity ``to_world``), which a renderer can
    move into its own frame by premultiplying ``to_world``. An asset's prop gives one shape
    per part (``<prop>__<part>``), each with its look's material."""
    import mitsuba as mi

    out = {}
    for p in props:
        V = np.asarray(p.vertices, dtype=float)
        if frame is not None:
            V = V @ np.asarray(frame)[:3, :3].T + np.asarray(frame)[:3, 3]
        for name, Vq, Fq, uv, smooth, mat in _mesh_pieces(p, lighting, brightness, V):
            if ply_dir is not None:
                import hashlib
                from pathlib import Path

                data = _ply_bytes(Vq, Fq, uv)
                path = Path(ply_dir) / f"prop-{hashlib.sha256(data).hexdigest()[:20]}.ply"
                if not path.exists():
                    path.write_bytes(data)
                out[name] = {
                    "type": "ply",
                    "filename": str(path),
                    "face_normals": not smooth,
                    "to_world": mi.ScalarTransform4f(),
                    **mat,
                }
                continue
            props_ = mi.Properties()
            for key, val in mat.items():
                props_[key] = mi.load_dict(val)
            m = mi.Mesh(name, len(Vq), len(Fq), props=props_, has_vertex_normals=smooth,
                        has_vertex_texcoords=uv is not None)  # fmt: skip
            params = mi.traverse(m)
            params["vertex_positions"] = mi.Float(
                np.ascontiguousarray(Vq, dtype=np.float32).ravel()
            )
            params["faces"] = mi.UInt32(np.ascontiguousarray(Fq, dtype=np.uint32).ravel())
            if uv is not None:
                params["vertex_texcoords"] = mi.Float(
                    np.ascontiguousarray(uv, dtype=np.float32).ravel()
                )
            params.update()
            if smooth:
                m.recompute_vertex_normals()
            out[name] = m
    return out


def hidden_by_props(origin, P_world, props: list[Prop], margin: float = 1e-6) -> np.ndarray:
    """(n,) bool: whether the segment from ``origin`` to each point passes through a prop
    (:func:`scenes.occlusion.props_blocked`, the occluders' prop test)."""
    return occlusion.props_blocked(origin, P_world, props, margin)
