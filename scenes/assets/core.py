"""Parts, looks and assets: the data every builder returns, and the small mesh helpers."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

#: what a part is made of (the renderer maps each to a BSDF, :mod:`render.assets`):
#: ``paint`` painted plaster / matte paint (diffuse), ``plastic`` rough plastic, ``wood``
#: varnished wood, ``metal`` rough conductor, ``glass`` thin glass, ``screen`` a glossy
#: dark display, ``fabric`` cloth (diffuse), ``skin``, ``paper`` (diffuse)
LOOK_KINDS = ("paint", "plastic", "wood", "metal", "glass", "screen", "fabric", "skin", "paper")


@dataclass(frozen=True)
class Look:
    """A physically based material description.

    ``colour``: linear RGB albedo (metals: their specular tint); ``roughness``: the
    microfacet alpha (0.01 polished .. 1 matte); ``texture``: an optional procedural detail
    texture (a :func:`render.world.make_texture` kind such as ``wood``, ``plaster``,
    ``concrete``, ``carpet``, ``fabric``) drawn from ``texture_seed``, ``texture_m`` metres
    per tile, which modulates ``colour`` by its own relative brightness (micro-detail, grain),
    never replaces it."""

    kind: str
    colour: tuple
    roughness: float = 0.5
    texture: str | None = None
    texture_seed: int = 0
    texture_m: float = 0.5

    def __post_init__(self):
        if self.kind not in LOOK_KINDS:
            raise ValueError(f"unknown look kind {self.kind!r}")

    def to_dict(self) -> dict:
        d = {
            "kind": self.kind,
            "colour": [round(float(c), 6) for c in self.colour],
            "roughness": round(float(self.roughness), 6),
        }
        if self.texture is not None:
            d.update(texture=self.texture, texture_seed=int(self.texture_seed),
                     texture_m=round(float(self.texture_m), 6))  # fmt: skip
        return d


@dataclass
class Part:
    """One triangle mesh of an asset with one look; ``smooth``: shade with vertex normals
    (rounded parts), else flat (boxes)."""

    name: str
    vertices: np.ndarray  # (n, 3) float64, metres
    faces: np.ndarray  # (m, 3) int
    look: Look
    smooth: bool = False


@dataclass
class Asset:
    """Parts in the asset's frame (see :mod:`scenes.assets`); ``mount``: ``floor`` (stands
    anywhere on the floor), ``wall`` (its back, -y, against a wall), ``ceiling`` (along a
    wall under the ceiling)."""

    kind: str
    parts: list[Part]
    mount: str = "floor"
    meta: dict = field(default_factory=dict)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        V = np.concatenate([p.vertices for p in self.parts])
        return V.min(axis=0), V.max(axis=0)

    def transformed(self, T) -> Asset:
        """The asset moved by the 4x4 ``T`` (asset frame -> world)."""
        T = np.asarray(T, dtype=float)
        parts = [replace(p, vertices=p.vertices @ T[:3, :3].T + T[:3, 3]) for p in self.parts]
        return replace(self, parts=parts)

    def merged(self) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
        """All parts as one mesh: (vertices, faces, [(first face, end face) per part])."""
        V, F, spans, nv, nf = [], [], [], 0, 0
        for p in self.parts:
            V.append(p.vertices)
            F.append(np.asarray(p.faces) + nv)
            spans.append((nf, nf + len(p.faces)))
            nv += len(p.vertices)
            nf += len(p.faces)
        return np.concatenate(V), np.concatenate(F).astype(np.int64), spans


# --- mesh helpers ----------------------------------------------------------------------


#: a unit box's corners and its 12 outward-wound triangles
_BOX_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
_BOX_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                   [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # fmt: skip


def box(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box ``lo``-``hi`` as (vertices (8, 3), faces (12, 3)), outward."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return lo + _BOX_V * np.maximum(hi - lo, 1e-5), _BOX_F.copy()


def frame_z(d) -> np.ndarray:
    """(3, 3) a rotation whose third column is the unit ``d``."""
    z = np.asarray(d, dtype=float)
    z = z / np.linalg.norm(z)
    t = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(t, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def _ring_mesh(rings: np.ndarray, z: np.ndarray, n: int, cap_lo: bool, cap_hi: bool):
    """A surface of revolution about z: ``rings`` radii at heights ``z``, ``n`` sections;
    closed by a centre vertex at each end where the end radius is not 0 (``cap_*``)."""
    a = 2 * np.pi * np.arange(n) / n
    rings, z = np.asarray(rings, dtype=float), np.asarray(z, dtype=float)
    V = np.stack([np.outer(rings, np.cos(a)), np.outer(rings, np.sin(a)),
                  np.repeat(z[:, None], n, axis=1)], axis=-1).reshape(-1, 3)  # fmt: skip
    j = np.arange(n)
    k = (j + 1) % n
    b0 = (np.arange(len(rings) - 1) * n)[:, None]
    b1 = b0 + n
    F = [np.stack([b0 + j, b0 + k, b1 + k], -1).reshape(-1, 3),
         np.stack([b0 + j, b1 + k, b1 + j], -1).reshape(-1, 3)]  # fmt: skip
    m = len(V)
    extra = []
    if cap_lo:
        extra.append([0.0, 0.0, z[0]])
        F.append(np.stack([np.full(n, m), k, j], 1))
    if cap_hi:
        top = (len(rings) - 1) * n
        extra.append([0.0, 0.0, z[-1]])
        F.append(np.stack([np.full(n, m + len(extra) - 1), top + j, top + k], 1))
    if extra:
        V = np.concatenate([V, np.asarray(extra, dtype=float)])
    return V, np.concatenate(F)


def _place(V, a, b, x_axis=None):
    """Local mesh (axis z, centred) onto the segment ``a`` -> ``b``."""
    R = frame_z(b - a)
    if x_axis is not None:  # the local x along x_axis (as far as it can)
        z = R[:, 2]
        x = np.asarray(x_axis, dtype=float) - np.dot(x_axis, z) * z
        if np.linalg.norm(x) > 1e-6:
            x /= np.linalg.norm(x)
            R = np.stack([x, np.cross(z, x), z], axis=1)
    return V @ R.T + 0.5 * (a + b)


def capsule(a, b, r: float, scale=(1.0, 1.0), count: int = 10, x_axis=None):
    """A capsule of radius ``r`` from point ``a`` to ``b`` (its cross-section scaled by
    ``scale`` along its local x, y: flattened limbs), as (vertices, faces)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    L = max(float(np.linalg.norm(b - a)), 1e-4)
    q = max(2, count // 2)
    th = np.linspace(-np.pi / 2, 0.0, q + 1)  # a pole to the equator
    rings = r * np.concatenate([np.cos(th), np.cos(th[::-1])])[1:-1]
    z = np.concatenate([r * np.sin(th) - L / 2, -r * np.sin(th[::-1]) + L / 2])
    V, F = _ring_mesh(rings, z[1:-1], count, True, True)
    V[-2, 2], V[-1, 2] = z[0], z[-1]  # the caps' centres are the poles
    V = V * np.array([scale[0], scale[1], 1.0])
    return _place(V, a, b, x_axis), F


def cylinder(a, b, r: float, sections: int = 16):
    """A closed cylinder from ``a`` to ``b``, as (vertices, faces)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    L = max(float(np.linalg.norm(b - a)), 1e-5)
    V, F = _ring_mesh(np.array([r, r]), np.array([-L / 2, L / 2]), sections, True, True)
    return _place(V, a, b), F


def sphere(c, r, scale=(1.0, 1.0, 1.0), subdivisions: int = 2):
    """An ellipsoid (UV sphere, ``4 << subdivisions`` sections) centred at ``c``."""
    n = 4 << subdivisions
    th = np.linspace(-np.pi / 2, np.pi / 2, n // 2 + 1)[1:-1]
    V, F = _ring_mesh(np.cos(th), np.sin(th), n, True, True)
    V[-2, 2], V[-1, 2] = -1.0, 1.0
    return V * r * np.asarray(scale, dtype=float) + np.asarray(c, dtype=float), F


def join(*meshes) -> tuple[np.ndarray, np.ndarray]:
    """Several (vertices, faces) as one."""
    V, F, n = [], [], 0
    for v, f in meshes:
        V.append(np.asarray(v, dtype=float))
        F.append(np.asarray(f) + n)
        n += len(v)
    return np.concatenate(V), np.concatenate(F)


def rot_z(yaw: float, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4: a turn by ``yaw`` (radians) about +z, then the translation ``t``."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = t
    return T


def grey_colour(rng, lo: float, hi: float, sat: float = 0.08, hue=None) -> tuple:
    """A low-saturation linear colour of brightness in [lo, hi] (a tint up to ``sat``)."""
    v = rng.uniform(lo, hi)
    h = rng.uniform(0, 2 * np.pi) if hue is None else hue
    tint = sat * rng.uniform(0, 1) * np.array([np.cos(h), np.cos(h - 2.094), np.cos(h + 2.094)])
    return tuple(float(x) for x in np.clip(v * (1 + tint), 0.0, 1.0))
