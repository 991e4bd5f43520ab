"""Physical light for path-traced rooms: emitters with geometry, as a real room has them.

A :class:`LightSet` holds the lights of one room, in world metres, built from seeded
generators by :func:`physical_lights`:

============ ===============================================================================
troffers     ceiling panels: an emitting diffuser (the panel) recessed in a shallow housing
             (white-painted sides and a frame round the diffuser), hanging from the ceiling
lamps        pendant lamps: a cord from the ceiling, an open conical shade (dark outside,
             white inside), a bulb (a small emitting sphere, part of the one emitter mesh)
             and a Mitsuba ``spot`` at the bulb, aimed down, its cone the shade's opening
windows      real openings in the side walls (the room shell is built with a hole, see
             :func:`render.world.room_shell`), a reveal (the wall's thickness) and a frame
             with a mullion round each, Mitsuba's ``sunsky`` outside (Hosek-Wilkie sky and a
             sun whose direction is drawn per room): the only light that enters is what comes
             through the openings
============ ===============================================================================

Every emitting surface is ONE mesh (see :func:`render.world.light_prop`); the spots and the
sky are further emitters (measured: same seed -> same bytes across processes, with the
registry perturbed, ``tests/test_lighting.py``).

Units: radiance as Mitsuba's ``sunsky`` gives it (spectral radiance, W m^-2 sr^-1 nm^-1;
the clear sky's zenith is about 0.2, the sun about 2e4). A flat spectrum of 1 unit is a
luminance of :data:`LUMINOUS_PER_UNIT` cd/m^2 (683 lm/W x 106.9 nm, the integral of the
photopic curve): a real troffer diffuser (4,000-10,000 cd/m^2) is 0.05-0.15. Spot
intensities are W sr^-1 nm^-1 (point light: irradiance = intensity / d^2).

The fixtures (housings, shades, cords, window frames) are :class:`render.world.Prop` meshes
with instance id 0 (the room's): they occlude boards in the labels like any prop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from render.world import Prop, light_prop, prop_shapes

#: luminance (cd/m^2) of one unit of flat spectral radiance (683 lm/W x 106.9 nm)
LUMINOUS_PER_UNIT = 683.0 * 106.9
FIXTURES = ("flat", "troffer")
OUTSIDES = ("panel", "sunsky")
#: troffer housing: depth below the ceiling (m) and the frame's width (fraction of the side)
TROFFER_DEPTH = 0.06
TROFFER_FRAME = 0.1
#: painted-metal reflectance of housings and window frames; a shade's outside and inside
HOUSING_WHITE = 0.75
SHADE_OUT, SHADE_IN = 0.08, 0.8
#: radius of a lamp's bulb, m
BULB_RADIUS = 0.025
#: depth of a window's reveal (the wall's thickness), m
WALL_THICKNESS = 0.15


@dataclass
class LightSet:
    """The lights of a room (world metres): see the module docstring."""

    emitter: Prop | None  # every emitting surface: one mesh, its colour the radiance
    fixtures: list[Prop] = field(default_factory=list)  # housings, shades, window frames
    spots: list[dict] = field(default_factory=list)  # position, direction, intensity, cutoff
    openings: dict = field(default_factory=dict)  # room face -> [(s0, s1, t0, t1)] metres
    sky: dict | None = None  # sunsky: sun_direction (world), turbidity, sun/sky scale
    #: lamp bulbs: centre, radiance (each its own ``sphere`` emitter: in the one mesh a
    #: bulb's few square centimetres were almost never sampled, and it lit the room with
    #: fireflies: noise 0.5 at 64 spp where the room without lamps reached 0.08 at 24)
    bulbs: list[dict] = field(default_factory=list)

    def label(self) -> dict:
        """What labels.json records of the lights (numbers, world metres)."""
        out: dict = {}
        if self.bulbs:
            out["bulbs"] = [
                {k: [float(x) for x in np.atleast_1d(v)] for k, v in b.items()} for b in self.bulbs
            ]
        if self.spots:
            out["spots"] = [
                {k: [float(x) for x in np.atleast_1d(v)] for k, v in s.items()} for s in self.spots
            ]
        if self.openings:
            out["openings"] = {
                f: [[float(x) for x in o] for o in v] for f, v in sorted(self.openings.items())
            }
        if self.sky is not None:
            out["sky"] = {
                k: ([float(x) for x in v] if np.ndim(v) else float(v)) for k, v in self.sky.items()
            }
        if self.fixtures:
            out["fixtures"] = [
                {"name": p.name, "kind": p.kind, "bounds": p.to_dict()["bounds"]}
                for p in self.fixtures
            ]
        return out

    def names(self) -> list[str]:
        """The keys :meth:`shapes` gives (without building anything)."""
        out = ["lights"] if self.emitter is not None else []
        out += [p.name for p in self.fixtures]
        out += [f"bulb{k}" for k in range(len(self.bulbs))]
        out += [f"spot{k}" for k in range(len(self.spots))]
        return out + (["sky", "ground"] if self.sky is not None else [])

    def shapes(self, frame=None) -> dict:
        """Mitsuba objects for ``mi.load_dict`` in ``frame`` (the renderer's 4x4 similarity,
        None: world): the emitter mesh, the fixtures, the spots and the sky."""
        out = {}
        if self.emitter is not None:
            out.update(prop_shapes([self.emitter], "emitter", 1.0, frame))
        for k, b in enumerate(self.bulbs):
            out[f"bulb{k}"] = bulb_dict(b, frame)
        for p in self.fixtures:
            out.update(_fixture_shape(p, frame))
        R, s = _frame_parts(frame)
        for k, sp in enumerate(self.spots):
            out[f"spot{k}"] = spot_dict(sp, frame, R, s)
        if self.sky is not None:
            out["sky"] = sky_dict(self.sky, R)
            out["ground"] = ground_dict(self.sky, frame)
        return out


def _frame_parts(frame):
    """(rotation (3, 3), scale) of a similarity ``frame`` (identity and 1 for None)."""
    if frame is None:
        return np.eye(3), 1.0
    M = np.asarray(frame, dtype=float)[:3, :3]
    s = float(np.cbrt(np.linalg.det(M)))
    return M / s, s


def _mat(T):
    import mitsuba as mi

    return mi.ScalarTransform4f(np.asarray(T, dtype=float).tolist())


def spot_dict(sp: dict, frame, R, s) -> dict:
    """A Mitsuba ``spot``: in a frame scaled by ``s`` the intensity scales by ``s^2`` so that
    the irradiance (intensity / d^2) is the world's."""
    import mitsuba as mi

    p = np.asarray(sp["position"], dtype=float)
    d = np.asarray(sp["direction"], dtype=float)
    if frame is not None:
        p = np.asarray(frame)[:3, :3] @ p + np.asarray(frame)[:3, 3]
        d = R @ d
    up = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    if frame is not None:
        up = R @ (np.array([1.0, 0.0, 0.0]) if abs(sp["direction"][2]) >= 0.9 else [0, 0, 1.0])
    T = mi.ScalarTransform4f().look_at(origin=p.tolist(), target=(p + d).tolist(), up=list(up))
    return {
        "type": "spot",
        "to_world": T,
        "intensity": {"type": "rgb", "value": [float(c) * s * s for c in sp["intensity"]]},
        "cutoff_angle": float(sp["cutoff_deg"]),
        "beam_width": float(sp["beam_deg"]),
    }


#: the sky's share of emitter sampling against the other emitters' 1 each: from inside a
#: room most of its samples are blocked by the walls (measured, two windows with sun, 160 px:
#: one round's MC noise 0.51-0.59 at weight 1, 0.45-0.51 at 0.2)
SKY_WEIGHT = 0.25


def sky_dict(sky: dict, R=None) -> dict:
    """Mitsuba's ``sunsky`` with the sun at ``sky["sun_direction"]`` (world, Z up), turned by
    the frame's rotation ``R`` (Mitsuba 3.9's sunsky is Z up, its sun direction in world
    coordinates: measured, ``tests/test_lighting.py``)."""
    R = np.eye(3) if R is None else np.asarray(R)
    T = np.eye(4)
    T[:3, :3] = R
    sun = R @ np.asarray(sky["sun_direction"], dtype=float)
    return {
        "type": "sunsky",
        "to_world": _mat(T),
        "sun_direction": [float(x) for x in sun],
        "turbidity": float(sky["turbidity"]),
        "sun_scale": float(sky["sun_scale"]),
        "sky_scale": float(sky["sky_scale"]),
        "sampling_weight": SKY_WEIGHT,
    }


def bulb_dict(b: dict, frame=None) -> dict:
    """A lamp's bulb: an emitting ``sphere`` of :data:`BULB_RADIUS` (a similarity frame
    moves and scales it; radiance does not scale)."""
    c = np.asarray(b["centre"], dtype=float)
    r = BULB_RADIUS
    if frame is not None:
        F = np.asarray(frame, dtype=float)
        c = F[:3, :3] @ c + F[:3, 3]
        r = r * float(np.cbrt(np.linalg.det(F[:3, :3])))
    return {
        "type": "sphere",
        "center": [float(x) for x in c],
        "radius": float(r),
        "emitter": {"type": "area", "radiance": {"type": "rgb", "value": list(b["radiance"])}},
    }


#: the ground outside the windows: albedo, extent (m) and depth below the room's floor (m)
GROUND_ALBEDO, GROUND_SIZE, GROUND_DROP = 0.2, 200.0, 0.05


def ground_dict(sky: dict, frame=None) -> dict:
    """The ground outside (the sky is black below the horizon): a large diffuse square just
    below the room's floor (``sky["floor_z"]``), centred on the room, lit by the sun and
    sky."""
    from render.scene import _apply, _transform

    T = np.diag([GROUND_SIZE, GROUND_SIZE, 1.0, 1.0])
    T[:3, 3] = [*sky["room_centre"][:2], sky["floor_z"] - GROUND_DROP]
    return {
        "type": "rectangle",
        "to_world": _transform(_apply(frame, T)),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [GROUND_ALBEDO] * 3}},
    }


def _fixture_shape(p: Prop, frame) -> dict:
    """A fixture mesh with its (two-sided) painted material."""
    import mitsuba as mi

    V = np.asarray(p.vertices, dtype=float)
    if frame is not None:
        V = V @ np.asarray(frame)[:3, :3].T + np.asarray(frame)[:3, 3]
    out_rgb = {"type": "rgb", "value": list(p.colour)}
    inner = SHADE_IN if p.kind == "shade" else p.colour[0]
    bsdf = {
        "type": "twosided",
        "front": {"type": "diffuse", "reflectance": out_rgb},
        "back": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [inner] * 3}},
    }
    if p.material == "plastic":
        bsdf["front"] = {"type": "roughplastic", "diffuse_reflectance": out_rgb, "alpha": 0.25}
    props_ = mi.Properties()
    props_["bsdf"] = mi.load_dict(bsdf)
    m = mi.Mesh(p.name, len(V), len(p.faces), props=props_)
    params = mi.traverse(m)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(V, dtype=np.float32).ravel())
    params["faces"] = mi.UInt32(np.ascontiguousarray(p.faces, dtype=np.uint32).ravel())
    params.update()
    return {p.name: m}


# --- geometry ------------------------------------------------------------------------------


def _quad(V, F, a, b, c, d):
    """Append the quad a-b-c-d (counter-clockwise seen from its front) to V, F."""
    k = len(V)
    V += [a, b, c, d]
    F += [(k, k + 1, k + 2), (k, k + 2, k + 3)]


def _box(V, F, lo, hi):
    """Append a closed axis-aligned box, faces outward."""
    import trimesh

    m = trimesh.creation.box(extents=np.maximum(np.subtract(hi, lo), 1e-6))
    k = len(V)
    V += list(np.asarray(m.vertices) + 0.5 * (np.asarray(lo) + np.asarray(hi)))
    F += [tuple(int(i) + k for i in f) for f in m.faces]


def _prop(name, kind, V, F, colour, material="diffuse") -> Prop:
    return Prop(
        name,
        kind,
        np.asarray(V, dtype=float).reshape(-1, 3),
        np.asarray(F, dtype=int).reshape(-1, 3),
        tuple(float(c) for c in colour),
        0,
        material,
    )


def troffers(panel: Prop, hi_z: float, depth: float = TROFFER_DEPTH, frame_frac=TROFFER_FRAME):
    """Troffers from :func:`render.world.light_prop`'s panels (4 vertices each): per panel a
    housing of ``depth`` below the ceiling whose bottom is a frame ``frame_frac`` of the side
    wide round the emitting diffuser. Returns (diffusers as a Prop, the housings as a Prop)."""
    P = np.asarray(panel.vertices, dtype=float).reshape(-1, 4, 3)
    V, F, HV, HF = [], [], [], []
    z0 = hi_z - depth
    for q in P:
        lo, hi = q.min(axis=0), q.max(axis=0)
        half = 0.5 * (hi[:2] - lo[:2])
        c = 0.5 * (hi[:2] + lo[:2])
        inner = half * (1.0 - frame_frac)
        # the diffuser, facing down (normal -z): clockwise seen from above
        zd = z0 + 0.004
        a, b = c - inner, c + inner
        _quad(V, F, (a[0], a[1], zd), (a[0], b[1], zd), (b[0], b[1], zd), (b[0], a[1], zd))
        # housing sides, facing out, from the ceiling to the bottom
        o0, o1 = c - half, c + half
        corners = [(o0[0], o0[1]), (o1[0], o0[1]), (o1[0], o1[1]), (o0[0], o1[1])]
        for (x0, y0), (x1, y1) in zip(corners, corners[1:] + corners[:1], strict=True):
            _quad(HV, HF, (x0, y0, z0), (x1, y1, z0), (x1, y1, hi_z), (x0, y0, hi_z))
        # the frame round the diffuser (four strips in the bottom plane, facing down)
        for x0, y0, x1, y1 in (
            (o0[0], o0[1], o1[0], a[1]),
            (o0[0], b[1], o1[0], o1[1]),
            (o0[0], a[1], a[0], b[1]),
            (b[0], a[1], o1[0], b[1]),
        ):
            _quad(HV, HF, (x0, y0, z0), (x0, y1, z0), (x1, y1, z0), (x1, y0, z0))
        # the diffuser's recess: four strips between the frame and the diffuser, facing in
        for (x0, y0), (x1, y1) in (
            ((a[0], a[1]), (b[0], a[1])),
            ((b[0], a[1]), (b[0], b[1])),
            ((b[0], b[1]), (a[0], b[1])),
            ((a[0], b[1]), (a[0], a[1])),
        ):
            _quad(HV, HF, (x0, y0, z0), (x0, y0, zd), (x1, y1, zd), (x1, y1, z0))
    diff = _prop("lights", "light", V, F, panel.colour)
    housing = _prop("troffer_housing", "housing", HV, HF, (HOUSING_WHITE,) * 3)
    return diff, housing


def _ring(r, z, n):
    t = 2 * np.pi * np.arange(n) / n
    return np.stack([r * np.cos(t), r * np.sin(t), np.full(n, z)], 1)


def lamp_meshes(top, drop, r_top, r_bot, height, n: int = 24):
    """A pendant lamp hanging from ``top`` (the ceiling point): (cord Prop parts, shade Prop
    parts, bulb centre) as vertex/face lists. The shade is an open truncated cone whose
    outside faces out (front) and inside faces the bulb (back)."""
    top = np.asarray(top, dtype=float)
    z_shade = top[2] - drop  # the shade's top ring
    at = np.array([top[0], top[1], z_shade])
    sv = [*(_ring(r_top, 0.0, n) + at), *(_ring(r_bot, -height, n) + at)]
    sf = []
    for i in range(n):
        j = (i + 1) % n
        sf += [(i, n + i, n + j), (i, n + j, j)]  # outward (front) normals
    # the cap at the shade's top, facing up
    cap = [top[0], top[1], z_shade]
    k = len(sv)
    sv.append(cap)
    sf += [(k, i, (i + 1) % n) for i in range(n)]
    cv, cf = [], []
    w = 0.004  # the cord's half width
    _box(cv, cf, [top[0] - w, top[1] - w, z_shade], [top[0] + w, top[1] + w, top[2]])
    bulb = np.array([top[0], top[1], z_shade - 0.45 * height])
    return (cv, cf), (sv, sf), bulb


def wall_of(lo, hi, axis: int, end: int):
    """The room face name and (centre, a1, a2, hw, hh) of the side wall ``axis`` (0: x, 1: y)
    at its ``end`` (0: lo, 1: hi), as :func:`render.scene.box_faces` names and spans it."""
    from render.scene import box_faces

    name = f"wall_{'xyz'[axis]}{'-+'[end]}"
    for n, c, a1, a2, _normal, hw, hh in box_faces(lo, hi):
        if n == name:
            return name, (c, a1, a2, hw, hh)
    raise ValueError(name)


def window_openings(lo, hi, quads):
    """Openings in the room shell for window quads (:func:`window_quads`' vertices, 4 per
    window, 1 mm inside a side wall): ``{face: [(s0, s1, t0, t1)]}`` in the face's own
    coordinates (metres along its a1 and a2 from its centre), and the frames (reveal, frame
    and mullion) as one Prop."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    Q = np.asarray(quads, dtype=float).reshape(-1, 4, 3)
    openings: dict = {}
    V, F = [], []
    for q in Q:
        mid = q.mean(axis=0)
        axis = int(np.argmin(np.ptp(q, axis=0)))
        end = int(abs(mid[axis] - hi[axis]) < abs(mid[axis] - lo[axis]))
        name, (c, a1, a2, _hw, _hh) = wall_of(lo, hi, axis, end)
        s = (q - c) @ a1
        t = (q - c) @ a2
        o = (float(s.min()), float(s.max()), float(t.min()), float(t.max()))
        openings.setdefault(name, []).append(o)
        out = np.zeros(3)
        out[axis] = 1.0 if end else -1.0  # away from the room
        wall = c.copy()

        def P(si, ti, d, wall=wall, a1=a1, a2=a2, out=out):
            return tuple(wall + si * a1 + ti * a2 + d * out)

        s0, s1, t0, t1 = o
        D = WALL_THICKNESS
        # the reveal: four strips from the wall plane outwards, facing into the opening
        for (sa, ta), (sb, tb) in (
            ((s0, t0), (s1, t0)),
            ((s1, t0), (s1, t1)),
            ((s1, t1), (s0, t1)),
            ((s0, t1), (s0, t0)),
        ):
            _quad(V, F, P(sa, ta, 0), P(sb, tb, 0), P(sb, tb, D), P(sa, ta, D))
        # the frame (4 cm) and a mullion across, boxes half-way out
        f = 0.04
        dm = 0.6 * D
        for a_, b_ in (
            ((s0, t0), (s1, t0 + f)),
            ((s0, t1 - f), (s1, t1)),
            ((s0, t0), (s0 + f, t1)),
            ((s1 - f, t0), (s1, t1)),
            ((0.5 * (s0 + s1) - f / 2, t0), (0.5 * (s0 + s1) + f / 2, t1)),
        ):
            p0 = np.array(P(a_[0], a_[1], dm - 0.02))
            p1 = np.array(P(b_[0], b_[1], dm + 0.02))
            _box(V, F, np.minimum(p0, p1), np.maximum(p0, p1))
    frames = _prop("window_frames", "window", V, F, (HOUSING_WHITE,) * 3)
    return openings, frames


def _winding_fix(V, F, normal):
    """Faces turned so that their normals point along ``normal``."""
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=int)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = n @ np.asarray(normal, dtype=float) < 0
    F[flip] = F[flip][:, ::-1]
    return F


def sun_direction(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """A unit world direction towards the sun (Z up, azimuth from +x towards +y)."""
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def physical_lights(
    lo,
    hi,
    rng: np.random.Generator,
    rng_new: np.random.Generator,
    *,
    count: int,
    power: float,
    size,
    windows: int,
    window_quads,
    fixture: str = "troffer",
    outside: str = "sunsky",
    lamps: int = 0,
    lamp_power: float = 1.0,
    sun_elevation_deg=(20.0, 60.0),
    turbidity=(2.0, 5.0),
    sun_scale: float = 1.0,
    sky_scale: float = 1.0,
    keep_out=(),
) -> LightSet:
    """The lights of a room ``lo``-``hi``.

    ``rng`` draws the panels and windows exactly as the flat lights do
    (:func:`render.world.light_prop`, then ``window_quads(lo, hi, rng, windows)``), so a
    room keeps its light layout whichever fixture is drawn; ``rng_new`` draws what only the
    physical lights have (lamps, the sun). ``keep_out``: ``(xy, radius)`` discs no lamp may
    hang in (cameras, boards).
    """
    if fixture not in FIXTURES:
        raise ValueError(f"unknown fixture {fixture!r}")
    if outside not in OUTSIDES:
        raise ValueError(f"unknown outside {outside!r}")
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    panel = light_prop(lo, hi, rng, count, power, size)
    wv, wf = window_quads(lo, hi, rng, windows) if windows else (np.zeros((0, 3)), None)
    ls = LightSet(None)
    EV, EF = [], []
    if count > 0:
        if fixture == "troffer":
            diff, housing = troffers(panel, hi[2])
            ls.fixtures.append(housing)
        else:
            diff = panel
        EV += list(diff.vertices)
        EF += [tuple(f) for f in diff.faces]
        colour = diff.colour
    else:
        colour = (power, power, power)
    if windows and outside == "panel":  # bright panels in the walls, as the flat lights
        k = len(EV)
        EV += list(wv)
        EF += [tuple(int(i) + k for i in f) for f in wf]
    elif windows:
        ls.openings, frames = window_openings(lo, hi, wv)
        ls.fixtures.append(frames)
        elev = float(rng_new.uniform(*sun_elevation_deg))
        az = float(rng_new.uniform(0.0, 360.0))
        ls.sky = {
            "sun_direction": sun_direction(elev, az),
            "sun_elevation_deg": elev,
            "sun_azimuth_deg": az,
            "turbidity": float(rng_new.uniform(*turbidity)),
            "sun_scale": float(sun_scale),
            "sky_scale": float(sky_scale),
            "floor_z": float(lo[2]),
            "room_centre": 0.5 * (lo + hi),
        }
    if lamps:
        CV, CF, SV, SF = [], [], [], []
        warm = float(rng_new.uniform(0.7, 0.85))  # incandescent-warm
        ext = hi - lo
        for _ in range(int(lamps)):
            for _try in range(20):
                xy = lo[:2] + rng_new.uniform(0.15, 0.85, 2) * ext[:2]
                if all(np.hypot(*(xy - np.asarray(c)[:2])) > r for c, r in keep_out):
                    break
            else:
                continue
            drop = float(rng_new.uniform(0.25, 0.5))
            r_top, r_bot = float(rng_new.uniform(0.03, 0.06)), float(rng_new.uniform(0.12, 0.2))
            h = float(rng_new.uniform(0.12, 0.2))
            (cv, cf), (sv, sf), bulb = lamp_meshes([xy[0], xy[1], hi[2]], drop, r_top, r_bot, h)
            k = len(CV)
            CV += cv
            CF += [tuple(int(i) + k for i in f) for f in cf]
            k = len(SV)
            SV += sv
            SF += [tuple(int(i) + k for i in f) for f in sf]
            tint = np.array([1.0, warm, warm**2])
            # half the lamp's intensity from the visible bulb (L = I / (pi r^2)), half from
            # the spot's cone
            ls.bulbs.append(
                {"centre": bulb, "radiance": 0.5 * lamp_power * tint / (np.pi * BULB_RADIUS**2)}
            )
            half = np.degrees(np.arctan2(r_bot, 0.55 * h))
            ls.spots.append(
                {
                    "position": bulb,
                    "direction": np.array([0.0, 0.0, -1.0]),
                    "intensity": 0.5 * tint * lamp_power,
                    "cutoff_deg": np.array(min(half, 80.0)),
                    "beam_deg": np.array(0.8 * min(half, 80.0)),
                }
            )
        if CV:
            ls.fixtures.append(_prop("lamp_cords", "cord", CV, CF, (0.05,) * 3))
            ls.fixtures.append(_prop("lamp_shades", "shade", SV, SF, (SHADE_OUT,) * 3, "plastic"))
    if EV:
        ls.emitter = _prop("lights", "light", EV, EF, colour)
    return ls


# --- exposure ------------------------------------------------------------------------------

#: ISO 12232 saturation-based exposure at ISO 100: the luminance that saturates the sensor is
#: 78 / (100 x 0.65) x N^2 / t = 1.2 x 2^EV100 cd/m^2
SATURATION_CD_PER_EV = 1.2


def ev100_gain(ev100: float) -> float:
    """The gain from scene radiance (units of the module docstring) to the sensor's linear
    signal (1 = full scale) of a camera exposed at ``ev100`` (log2(N^2 / t) at ISO 100):
    full scale is the luminance ``1.2 x 2^EV100`` cd/m^2 (office interiors: EV100 6-8)."""
    return LUMINOUS_PER_UNIT / (SATURATION_CD_PER_EV * 2.0 ** float(ev100))


#: Rec. 709 luma weights of linear RGB (the metering's brightness)
_LUMA = (0.2126, 0.7152, 0.0722)


def auto_exposure(image, mask, target: float = 0.18, metering: str = "median"):
    """(gain, metered level) that puts the ``metering`` statistic (``median`` or ``mean``)
    of the luma of ``image``'s ``mask`` pixels at ``target`` (linear, 1 = full scale), as a
    camera's auto exposure does; lights in view then saturate. Gain 1 where nothing is lit."""
    y = np.asarray(image, dtype=np.float64)[np.asarray(mask, dtype=bool)] @ np.array(_LUMA)
    if metering not in ("median", "mean"):
        raise ValueError(f"unknown metering {metering!r}")
    level = float(np.median(y) if metering == "median" else np.mean(y)) if len(y) else 0.0
    if not level > 0.0:
        return 1.0, level
    return float(target) / level, level
