"""Mitsuba 3 scene dictionaries for omni-camera rigs (pure functions; ``mi.load_dict`` input).

* The omni-camera as a physical assembly: the hyperboloidal mirror as a triangle mesh built
  from numpy buffers straight into ``mi.Mesh`` (cached per camera; no file, no trimesh),
  with the mirror's analytic vertex normals, a perfect ``conductor`` whose
  normals face the pinhole (Mitsuba's conductor is one-sided), and a ``perspective`` sensor at
  the outer focus with the pinhole's viewing angle.
* Checkerboards: a patterned rectangle (Mitsuba's ``checkerboard`` texture: each uv unit holds
  two squares) in front of a white border rectangle. Boards are *self-lit* (``area``
  emitters): every pixel's value is the board's radiance, so renders carry no lighting noise.
* The room: optional walls and floor, dim grey emitters, so the background is not black.

Tessellation of the mirror: rings uniform in the pinhole angle tau (one ring per
``ring_px`` pixels of image radius, default 1) and ``4 x rings`` segments around. With analytic
normals the reflected ray's error is then far below a pixel; the mesh-vs-analytic render test
measures what is left.

Render frame: Mitsuba offsets every spawned ray by ``(1 + max|p|) * RayEpsilon`` (about
``1e-4 (1 + |p|)`` metres in single precision). After the mirror that offset displaces the
reflected ray, which was measured as a radial image scale of 1.5e-4 at 1 m from the world
origin and 0.25 px at 20 m. Mesh scenes are therefore built in a *render frame*: world
moved so the camera's viewpoint is the origin and its axes the camera's, and scaled so the
mirror's rim radius is 1 (``camera_frame``; every builder takes its 4x4 ``frame``;
``render_frame`` is the same without the rotation). A similarity leaves the image unchanged
and makes the offset negligible; with the rotation the mirror mesh is the same for every
pose, so it is built once.

Mitsuba frames: ``look_at`` gives +X left, +Y up. The pinhole's look-at here uses
``up = -y_c``, which makes its image the left-right mirror of the model image; the renderer
flips it back (``render.engine``), so stored images are in the model's orientation.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from render.settings import DEFAULT_SAMPLER, SAMPLERS
from scenes.camera import OmniCamera, phi_from_tau
from scenes.targets import Checkerboard

#: radiance of the dark and light squares and of the border
DARK, LIGHT = 0.05, 0.95
#: radiance of the room's faces, by axis and side, so that corners of the room show
WALL = {
    ("x", -1): 0.30,
    ("x", 1): 0.34,
    ("y", -1): 0.26,
    ("y", 1): 0.38,
    ("z", -1): 0.18,
    ("z", 1): 0.45,
}


def _is_prime(n: int) -> bool:
    return n >= 2 and all(n % k for k in range(2, math.isqrt(n) + 1))


def effective_spp(spp: int, sampler: str | None = None) -> int:
    """The sample count Mitsuba's ``sampler`` really takes for ``spp`` (it rounds up).

    ``independent``: any; ``multijitter``: an r0 x r1 grid, r1 = floor(sqrt(spp)),
    r0 = ceil(spp / r1); ``stratified``: a square; ``ldsampler``: a power of 4 (>= 4);
    ``orthogonal``: the square of a prime. (Mitsuba 3.9's rules; a test checks them.)
    """
    kind = DEFAULT_SAMPLER if sampler is None else sampler
    n = int(spp)
    if kind == "independent":
        return n
    if kind == "multijitter":
        r1 = max(1, math.isqrt(n))
        return r1 * -(-n // r1)
    if kind == "stratified":
        return math.ceil(math.sqrt(n) - 1e-12) ** 2 if n > 1 else 1
    if kind == "ldsampler":
        m = 4
        while m < n:
            m *= 4
        return m
    if kind == "orthogonal":
        p = 2
        while p * p < n or not _is_prime(p):
            p += 1
        return p * p
    raise ValueError(f"unknown sampler {kind!r} (one of {', '.join(SAMPLERS)})")


def mirror_buffers(cam: OmniCamera, ring_px: float = 1.0):
    """The mirror as triangle buffers in the camera frame, metres, with analytic normals.

    Returns ``V (n, 3) float64``, ``F (m, 3) uint32``, ``N (n, 3) float64`` (unit normals
    facing the pinhole). Vertices lie exactly on the hyperboloid at pinhole angles tau
    uniform in ``[0, tau_max]``; faces wind counter-clockwise seen from the pinhole (+z), so
    face and vertex normals agree (Mitsuba's conductor is one-sided).
    """
    n_rings = max(8, math.ceil((cam.image_size / 2) / ring_px))
    n_seg = 4 * n_rings
    tau = np.linspace(0.0, cam.tau_max, n_rings + 1)[1:]
    # the pinhole ray at tau meets the mirror where the scene ray phi(tau) does
    phi = phi_from_tau(cam.eccentricity, tau)
    d = np.stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)], -1)
    M = cam.mirror_point(d)
    r, z = M[:, 0], M[:, 2]
    psi = np.linspace(0.0, 2 * np.pi, n_seg, endpoint=False)
    ring_xyz = np.stack(
        [
            r[:, None] * np.cos(psi)[None, :],
            r[:, None] * np.sin(psi)[None, :],
            np.broadcast_to(z[:, None], (n_rings, n_seg)),
        ],
        -1,
    ).reshape(-1, 3)
    V = np.vstack([[[0.0, 0.0, cam.c - cam.a]], ring_xyz])
    j = np.arange(n_seg)
    fan = np.stack([np.zeros(n_seg, np.int64), 1 + j, 1 + (j + 1) % n_seg], -1)
    a = 1 + np.arange(n_rings - 1)[:, None] * n_seg + j[None, :]
    b = 1 + np.arange(n_rings - 1)[:, None] * n_seg + ((j + 1) % n_seg)[None, :]
    c, d_ = a + n_seg, b + n_seg
    quads = np.stack([np.stack([a, c, d_], -1), np.stack([a, d_, b], -1)], 1)
    F = np.vstack([fan, quads.reshape(-1, 3)])
    N = cam.mirror_normals(V)
    # winding: face normals must face the pinhole like N (every ring is wound like the fan;
    # a test checks all faces)
    fan_n = np.cross(V[fan[:, 1]] - V[fan[:, 0]], V[fan[:, 2]] - V[fan[:, 0]])
    if np.mean(fan_n[:, 2]) < 0:
        F = F[:, ::-1]
    return V, np.ascontiguousarray(F, dtype=np.uint32), N


def mirror_trimesh(cam: OmniCamera, ring_px: float = 1.0):
    """:func:`mirror_buffers` as a ``trimesh.Trimesh`` (for export; rendering does not need it)."""
    import trimesh

    V, F, N = mirror_buffers(cam, ring_px)
    return trimesh.Trimesh(V, F, vertex_normals=N, process=False)


def write_mirror_ply(cam: OmniCamera, path, ring_px: float = 1.0) -> Path:
    """Write the mirror mesh (with vertex normals) as binary PLY (for other tools)."""
    import trimesh

    path = Path(path)
    data = trimesh.exchange.ply.export_ply(
        mirror_trimesh(cam, ring_px), encoding="binary", vertex_normal=True
    )
    path.write_bytes(data)
    return path


def _mi_mesh(name: str, V, F, N, bsdf: dict):
    import drjit as dr
    import mitsuba as mi

    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    mesh = mi.Mesh(
        name, len(V), len(F), props=props, has_vertex_normals=True, has_vertex_texcoords=False
    )
    params = mi.traverse(mesh)
    for key, arr, dtype in (
        ("vertex_positions", V, np.float32),
        ("faces", F, np.uint32),
        ("vertex_normals", N, np.float32),
    ):
        # the buffer's own array type: mi.Float in JIT variants, a dynamic array in scalar
        params[key] = type(params[key])(np.ascontiguousarray(arr, dtype=dtype).ravel())
    params.update()
    dr.eval(params["vertex_positions"], params["faces"], params["vertex_normals"])
    return mesh


MIRROR_BSDF = {"type": "conductor", "material": "none"}


@lru_cache(maxsize=8)
def _cached_mirror(variant, eps, tau_max, size, rim, a, ring_px, scale):
    cam = OmniCamera(eps, tau_max, size, rim)
    V, F, N = mirror_buffers(cam, ring_px)
    return _mi_mesh("mirror", V * scale, F, N, MIRROR_BSDF)


def mirror_mesh(cam: OmniCamera, ring_px: float = 1.0, scale: float = 1.0):
    """The mirror as an ``mi.Mesh`` in the camera frame times ``scale``, built from numpy
    buffers (no file) and cached per (variant, eps, tau_max, size, rim, ring_px, scale)."""
    import mitsuba as mi

    return _cached_mirror(
        mi.variant(),
        cam.eccentricity,
        cam.tau_max,
        cam.image_size,
        cam.rim_radius,
        cam.a,
        float(ring_px),
        float(scale),
    )


def mirror_mesh_shape(cam: OmniCamera, cam2world, frame=None, ring_px: float = 1.0):
    """The mirror for a scene built in ``frame`` (an ``mi.Mesh``).

    In the camera frame (:func:`camera_frame`, ``frame @ cam2world`` a pure scale) the cached
    mesh is shared; any other frame gets its own transformed copy.
    """
    M = _apply(frame, cam2world)
    s = float(np.cbrt(np.linalg.det(M[:3, :3])))
    if np.allclose(M, np.diag([s, s, s, 1.0]), rtol=0, atol=1e-12 * max(1.0, s)):
        return mirror_mesh(cam, ring_px, s)
    V, F, N = mirror_buffers(cam, ring_px)
    Nw = N @ M[:3, :3].T
    Nw /= np.linalg.norm(Nw, axis=1, keepdims=True)
    return _mi_mesh("mirror", V @ M[:3, :3].T + M[:3, 3], F, Nw, MIRROR_BSDF)


def camera_frame(cam2world, scale: float) -> np.ndarray:
    """4x4 similarity world -> scaled camera frame: ``p' = scale * R^T (p - O)`` (mesh mode's
    render frame: the viewpoint at the origin, the mirror's rim radius 1 when ``scale`` is
    1 / rim, and the mirror mesh the same for every pose, so it is built once)."""
    T = np.asarray(cam2world, dtype=float)
    R, O = T[:3, :3], T[:3, 3]
    S = np.eye(4)
    S[:3, :3] = scale * R.T
    S[:3, 3] = -scale * (R.T @ O)
    return S


def render_frame(origin, scale: float) -> np.ndarray:
    """4x4 similarity world -> render frame: ``p' = scale * (p - origin)``."""
    S = np.eye(4) * scale
    S[3, 3] = 1.0
    S[:3, 3] = -scale * np.asarray(origin, dtype=float)
    return S


def _apply(frame, T) -> np.ndarray:
    return np.asarray(T, dtype=float) if frame is None else np.asarray(frame) @ T


def _mat(T) -> list:
    return np.asarray(T, dtype=float).tolist()


def _transform(T):
    import mitsuba as mi

    return mi.ScalarTransform4f(_mat(T))


def film_dict(size: int) -> dict:
    return {
        "type": "hdrfilm",
        "width": int(size),
        "height": int(size),
        "rfilter": {"type": "box"},
        "pixel_format": "rgb",
        "component_format": "float32",
    }


def sampler_dict(spp: int, seed: int, sampler: str | None = None) -> dict:
    """Mitsuba sampler dict (``sampler`` one of ``SAMPLERS``; default ``DEFAULT_SAMPLER``)."""
    kind = DEFAULT_SAMPLER if sampler is None else sampler
    return {"type": kind, "sample_count": effective_spp(spp, kind), "seed": int(seed)}


def pinhole_sensor(
    cam: OmniCamera, cam2world, spp: int, seed: int, frame=None, sampler: str | None = None
) -> dict:
    """The physical pinhole at the outer focus, looking at the mirror (mesh mode)."""
    import mitsuba as mi

    T = _apply(frame, cam2world)
    R, O = T[:3, :3], T[:3, 3]
    origin = O + R @ cam.pinhole
    return {
        "type": "perspective",
        "fov": math.degrees(2 * cam.tau_max),
        "fov_axis": "x",
        "near_clip": 1e-3 * cam.c * np.linalg.norm(T[:3, 0]),
        "far_clip": 1e4,
        "to_world": mi.ScalarTransform4f().look_at(
            origin=origin.tolist(), target=O.tolist(), up=(-R[:, 1]).tolist()
        ),
        "film": film_dict(cam.image_size),
        "sampler": sampler_dict(spp, seed, sampler),
    }


def analytic_sensor(
    cam: OmniCamera, cam2world, spp: int, seed: int, sampler: str | None = None
) -> dict:
    """The analytic omni sensor (``render.omni_sensor``): rays from the effective viewpoint."""
    return {
        "type": "omni_analytic",
        "eccentricity": cam.eccentricity,
        "tau_max": cam.tau_max,
        "to_world": _transform(cam2world),
        "film": film_dict(cam.image_size),
        "sampler": sampler_dict(spp, seed, sampler),
    }


def _rect(center, right, up, normal, hw, hh) -> np.ndarray:
    T = np.eye(4)
    T[:3, 0] = right * hw
    T[:3, 1] = up * hh
    T[:3, 2] = normal
    T[:3, 3] = center
    return T


def scene_key(name: str) -> str:
    """A Mitsuba object key for a validated name: Mitsuba reserves '.' (object paths), so
    '-' and '.' are escaped injectively ('-' -> '-m', '.' -> '-d'): 'b.1' -> 'b-d1'."""
    return name.replace("-", "-m").replace(".", "-d")


def board_shapes(board: Checkerboard, offset: float = 1e-3, frame=None) -> dict:
    """Two self-lit rectangles: the pattern, and the white border just behind it.

    The pattern rectangle maps local +x to ``right`` and local +y to ``-up`` so that texture
    v grows downward; ``checkerboard`` colour0 is where ``floor(2u) + floor(2v)`` is even.
    """
    right, up, n = board.frame()
    c = np.asarray(board.center, dtype=float)
    hw, hh = board.pattern_half_size
    bw, bh = board.board_half_size
    # local (x, y, z) -> (right, -up, -n) would flip the side; keep z = n with y = up and
    # mirror the texture instead: v = 1 - y01 puts v = 0 at the top edge
    pattern = _apply(frame, _rect(c, right, up, n, hw, hh))
    border = _apply(frame, _rect(c - offset * n * board.square, right, up, n, bw, bh))
    import mitsuba as mi

    to_uv = (
        mi.ScalarTransform4f().scale([(board.cols + 1) / 2.0, (board.rows + 1) / 2.0, 1.0])
        @ mi.ScalarTransform4f().translate([0.0, 1.0, 0.0])
        @ mi.ScalarTransform4f().scale([1.0, -1.0, 1.0])
    )
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}
    return {
        f"{scene_key(board.name)}_pattern": {
            "type": "rectangle",
            "to_world": _transform(pattern),
            "bsdf": black,
            "emitter": {
                "type": "area",
                "radiance": {
                    "type": "checkerboard",
                    "color0": {"type": "rgb", "value": [DARK] * 3},
                    "color1": {"type": "rgb", "value": [LIGHT] * 3},
                    "to_uv": to_uv,
                },
            },
        },
        f"{scene_key(board.name)}_border": {
            "type": "rectangle",
            "to_world": _transform(border),
            "bsdf": black,
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [LIGHT] * 3}},
        },
    }


def box_faces(lo, hi):
    """Yield (name, center, a1, a2, normal, hw, hh) of the box's six inward faces, named
    ``wall_x-`` ... ``wall_z+`` (a1 x a2 = normal: right-handed rectangles)."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo)
    e = np.eye(3)
    for axis in range(3):
        for side in (-1, 1):
            normal = -side * e[axis]
            a1, a2 = [e[k] for k in range(3) if k != axis]
            hw, hh = [h[k] for k in range(3) if k != axis]
            if np.dot(np.cross(a1, a2), normal) < 0:
                a1 = -a1
            center = c + side * h[axis] * e[axis]
            yield f"wall_{'xyz'[axis]}{'-+'[side > 0]}", center, a1, a2, normal, hw, hh


def room_shapes(lo, hi, frame=None) -> dict:
    """Floor, ceiling and four walls of the box ``lo``-``hi`` (metres), facing inward, dim."""
    shapes = {}
    for name, center, a1, a2, normal, hw, hh in box_faces(lo, hi):
        shapes[name] = {
            "type": "rectangle",
            "to_world": _transform(_apply(frame, _rect(center, a1, a2, normal, hw, hh))),
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0] * 3}},
            "emitter": {
                "type": "area",
                "radiance": {
                    "type": "rgb",
                    "value": [WALL[name[5], 1 if name[6] == "+" else -1]] * 3,
                },
            },
        }
    return shapes


def shape_in_frame(shape, frame):
    """A world-coordinate Mitsuba shape dict moved into ``frame`` (``to_world`` premultiplied;
    a shape without one gets ``frame`` as its ``to_world``). ``shape`` may also be a callable
    ``frame -> dict`` (builders such as :mod:`render.world`'s that take a frame)."""
    if callable(shape):
        return shape(frame)
    if frame is None:
        return shape
    if not isinstance(shape, dict):
        raise TypeError(
            "mesh mode moves extra shapes into its camera-centred frame: give a dict or a "
            f"callable frame -> dict, not {type(shape).__name__}"
        )
    out = dict(shape)
    T = shape.get("to_world")
    M = np.eye(4) if T is None else np.array(getattr(T, "matrix", T), dtype=float)
    out["to_world"] = _transform(np.asarray(frame) @ M)
    return out


def scene_dict(
    sensor: dict, shapes: dict, max_depth: int, aovs=(), integrator_type: str = "path"
) -> dict:
    """Assemble a scene: one sensor, the shapes, an integrator (optionally with AOVs).

    ``integrator_type``: ``"path"`` or ``"emission_chain"`` (``render.emission``, registered
    by the renderer). ``aovs``: ``(name, mitsuba aov type)`` pairs; layer names are ``dd``,
    ``pp``, ``nn``, ``si`` for depth, position, normal, shape_index.
    """
    integrator = {"type": integrator_type, "max_depth": int(max_depth), "hide_emitters": False}
    if aovs:
        short = {
            "depth": "dd",
            "position": "pp",
            "normal": "nn",
            "shape_index": "si",
            "albedo": "al",
        }
        spec = ",".join(f"{short[n]}:{t}" for n, t in aovs)
        integrator = {"type": "aov", "aovs": spec, "integrator": integrator}
    return {"type": "scene", "integrator": integrator, "sensor": sensor, **shapes}


#: reflectance of the camera body and lens barrel (:func:`body_shapes`): near black
BODY_REFLECTANCE = 0.03


#: ``look = "lens"`` (lit scenes): the front of the lens barrel as a real lens shows it -
#: (outer radius as a fraction of the barrel's, material): the coated front glass (a
#: near-black dielectric coating with a tinted, sharp reflection: the room's lights give it
#: a highlight), the black aperture ring behind it, the front ring (anodised metal, its
#: engraving a lighter band); the body's front is dark satin plastic
LENS_ZONES = (
    (
        0.6,
        {
            "type": "roughplastic",
            "diffuse_reflectance": {"type": "rgb", "value": [0.006, 0.006, 0.008]},
            "specular_reflectance": {"type": "rgb", "value": [0.8, 0.65, 1.0]},
            "alpha": 0.02,
        },
    ),
    (0.72, {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.012] * 3}}),
    (
        0.8,
        {
            "type": "roughplastic",
            "diffuse_reflectance": {"type": "rgb", "value": [0.16] * 3},
            "alpha": 0.3,
        },
    ),
    (
        1.0,
        {
            "type": "roughconductor",
            "material": "Al",
            "specular_reflectance": {"type": "rgb", "value": [0.18] * 3},
            "alpha": 0.25,
        },
    ),
)
BODY_SATIN = {
    "type": "roughplastic",
    "diffuse_reflectance": {"type": "rgb", "value": [0.035] * 3},
    "alpha": 0.35,
}


def body_shapes(entry, frame=None, key: str | None = None, look: str = "flat") -> dict:
    """The camera hardware of a rig entry with a :class:`scenes.rig.Body`: the lens barrel and
    the body as closed cylinders (side, front and back disks) on the optical axis behind the
    pinhole, and the mirror holder's struts (:meth:`scenes.rig.Body.strut_cylinders`, open
    cylinders), near-black diffuse (:data:`BODY_REFLECTANCE`); ``{}`` without a body. The front
    faces sit ``1e-4 c`` behind the pinhole so that mesh mode's rays, which start there, do
    not hit them. World coordinates (or ``frame``'s).

    ``look = "lens"`` (for lit scenes): the same cylinders (the same blind cone, the same
    masks) with the materials of a real lens and body (:data:`LENS_ZONES`, :data:`BODY_SATIN`):
    the lens barrel's front is drawn as concentric disks just in front of it, each zone's
    disk ``1e-5 c`` nearer the mirror than the next, so a ray meets the innermost zone that
    covers it. In analytic mode there is no mirror, so the glass reflects what lies behind
    the viewpoint along the axis, not the mirror's second bounce (mesh mode reflects off the
    real mirror)."""
    if getattr(entry, "body", None) is None:
        return {}
    if look not in ("flat", "lens"):
        raise ValueError(f"unknown body look {look!r}")
    cam = entry.camera()
    T = entry.cam2world()
    bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [BODY_REFLECTANCE] * 3}}
    name = scene_key(key or entry.name)
    out = {}
    for k, (r, z0, z1) in enumerate(entry.body.cylinders(cam.c)):
        z0 += 1e-4 * cam.c
        side = np.diag([r, r, z1 - z0, 1.0])
        side[2, 3] = z0
        front = np.diag([r, -r, -1.0, 1.0])  # a disk facing -z (towards the mirror)
        front[2, 3] = z0
        back = np.diag([r, r, 1.0, 1.0])
        back[2, 3] = z1
        lens = look == "lens" and k == 0 and entry.body.lens_length > 0
        for part, kind, M in (
            ("side", "cylinder", side),
            ("front", "disk", front),
            ("back", "disk", back),
        ):
            b = bsdf if look == "flat" else BODY_SATIN
            if lens and part == "front":
                b = LENS_ZONES[-1][1]
            out[f"body_{name}_{k}_{part}"] = {
                "type": kind,
                "to_world": _transform(_apply(frame, T @ M)),
                "bsdf": b,
            }
        if lens:  # the inner zones, each a little nearer the mirror than the one round it
            n = len(LENS_ZONES) - 1
            for j, (frac, b) in enumerate(LENS_ZONES[:-1]):
                M = np.diag([r * frac, -r * frac, -1.0, 1.0])
                M[2, 3] = z0 - (n - j) * 1e-5 * cam.c
                out[f"body_{name}_{k}_lens{j}"] = {
                    "type": "disk",
                    "to_world": _transform(_apply(frame, T @ M)),
                    "bsdf": b,
                }
    for k, (x, y, r, z0, z1) in enumerate(entry.body.strut_cylinders(cam)):
        M = np.diag([r, r, z1 - z0, 1.0])  # the mirror holder's struts: as dark as the body
        M[:3, 3] = (x, y, z0)
        out[f"body_{name}_strut_{k}"] = {
            "type": "cylinder",
            "to_world": _transform(_apply(frame, T @ M)),
            "bsdf": bsdf if look == "flat" else BODY_SATIN,
        }
    return out
