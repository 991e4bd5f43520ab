"""Asset looks (:class:`scenes.assets.Look`) as Mitsuba BSDFs, and assets as props.

``lighting = "path"``: physically based BSDFs — ``diffuse`` for paint, paper and fabric,
``roughplastic`` (GGX, the look's roughness as alpha) for plastic, varnished wood, skin and
screens, ``roughconductor`` (aluminium, tinted by the look's colour) for metal,
``thindielectric`` for glass; a look's procedural texture becomes a bitmap albedo on the
part's box-projected uv (``texture_m`` metres per tile), its detail normalised so that the
mean albedo is the look's colour. ``lighting = "emitter"``: every part emits its colour (and
texture) times the room's brightness, as :func:`render.world._material` does for plain props
(self-lit, noise-free, for exact-label and calibration tests).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from render import world
from scenes.assets import Asset, Look

#: side of an asset's detail texture, px (parts are small: half the walls' size)
DETAIL_PX = 128


@lru_cache(maxsize=256)
def detail(kind: str, seed: int) -> np.ndarray:
    """(DETAIL_PX, DETAIL_PX, 3) float32 relative brightness of texture ``kind`` from
    ``seed`` (mean 1 per channel: it modulates a look's colour, never changes it)."""
    t = world.make_texture(kind, np.random.default_rng(int(seed)), DETAIL_PX).astype(np.float64)
    return (t / np.maximum(t.reshape(-1, 3).mean(axis=0), 1e-6)).astype(np.float32)


def albedo(look: Look, textured: bool) -> dict:
    """A Mitsuba texture or rgb dict of the look's albedo."""
    c = [float(x) for x in look.colour]
    if not textured or look.texture is None:
        return {"type": "rgb", "value": c}
    img = np.clip(detail(look.texture, look.texture_seed) * np.asarray(c, np.float32), 0, 1)
    return world.texture_dict(img)


def bsdf(look: Look, textured: bool = False) -> dict:
    """The path-mode BSDF of ``look`` (``textured``: the part has uv)."""
    a = float(np.clip(look.roughness, 0.01, 1.0))
    if look.kind in ("paint", "paper", "fabric"):
        return {"type": "diffuse", "reflectance": albedo(look, textured)}
    if look.kind == "metal":
        return {
            "type": "roughconductor",
            "material": "Al",
            "alpha": a,
            "specular_reflectance": {"type": "rgb", "value": [float(x) for x in look.colour]},
        }
    if look.kind == "glass":
        return {"type": "thindielectric", "int_ior": 1.5}
    # plastic, wood (varnish), skin, screen
    return {
        "type": "roughplastic",
        "distribution": "ggx",
        "alpha": a,
        "diffuse_reflectance": albedo(look, textured),
    }


def material(look: Look, lighting: str, brightness: float, textured: bool = False) -> dict:
    """``{"bsdf": ..., ["emitter": ...]}`` for a part of ``look`` under ``lighting``."""
    if lighting == "emitter":
        black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0] * 3}}
        c = [float(x) * brightness for x in look.colour]
        rad = {"type": "rgb", "value": c}
        if textured and look.texture is not None:
            img = detail(look.texture, look.texture_seed) * np.asarray(c, np.float32)
            rad = world.texture_dict(img)
        return {"bsdf": black, "emitter": {"type": "area", "radiance": rad}}
    return {"bsdf": bsdf(look, textured)}


def box_uv(V: np.ndarray, F: np.ndarray, metres: float):
    """Triangles unwelded (3 vertices each) with uv projected on the plane across each
    face's dominant normal axis, in texture tiles (``metres`` per tile): (V', F', uv)."""
    T = np.asarray(V, dtype=float)[np.asarray(F)]  # (m, 3, 3)
    n = np.abs(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]))
    ax = np.argmax(n, axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[ax]  # the two axes across the normal
    uv = np.take_along_axis(T, keep[:, None, :].repeat(3, axis=1), axis=2) / float(metres)
    m = len(F)
    return T.reshape(-1, 3), np.arange(3 * m).reshape(m, 3), uv.reshape(-1, 2)


def asset_prop(asset: Asset, name: str, instance_id: int, pose=None) -> world.Prop:
    """An asset (already in world metres) as ONE prop: one instance id, one occluder, its
    parts rendered each with its own look. ``colour``: the parts' area-weighted mean albedo
    (what a plain emitter of the whole prop would show)."""
    V, F, spans = asset.merged()
    T = V[F]
    area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    w = np.array([area[a:b].sum() for a, b in spans])
    cols = np.array([p.look.colour for p in asset.parts], dtype=float)
    colour = tuple(float(c) for c in (w @ cols) / max(w.sum(), 1e-12))
    parts = tuple(
        world.PropPart(p.name, a, b, p.look, p.smooth)
        for p, (a, b) in zip(asset.parts, spans, strict=True)
    )
    return world.Prop(
        name,
        asset.kind,
        V,
        F,
        colour,
        int(instance_id),
        "asset",
        np.eye(4) if pose is None else np.asarray(pose, dtype=float),
        parts,
    )
