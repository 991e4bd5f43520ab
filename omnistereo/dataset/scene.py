"""Everything random about one sample except the render noise: the room around the rig, a
random rig, boards placed where the rig sees them, clutter, lights, seeds
(:func:`scene_of_sample`, a pure function of the resolved spec and the index)."""

from __future__ import annotations

import math

import numpy as np

from omnistereo.dataset.frame import (
    FRAME_CHILD,
    FRAME_ENTROPY,
    calibrated_entry,
    circle_of,
    draw_frame,
    real_frame_entry,
)
from omnistereo.dataset.sensor import sensor_params
from omnistereo.dataset.spec import Spec, _i, _tilt, _u, _unit, sample_seed
from render import world
from scenes.occlusion import (
    Occluders,
    props_blocked,
    rig_visibility,
    segments_hit_cylinder,  # noqa: F401 (the dataset's name)
)
from scenes.occlusion import bodies_blocked as hidden_by_bodies  # noqa: F401 (the dataset's name)
from scenes.rig import CameraEntry, Rig, parse_rig
from scenes.targets import Checkerboard


def _pair(r) -> tuple[float, float]:
    """A spec value or ``[lo, hi]`` range as ``(lo, hi)``."""
    return (float(r[0]), float(r[1])) if isinstance(r, (tuple, list)) else (float(r), float(r))


def room_box(rng, spec: Spec) -> tuple[np.ndarray, np.ndarray]:
    """Room size from the spec's ranges: centred on x = y = 0, floor at z = 0."""
    s = np.array([_u(rng, r) for r in spec.scene.size])
    return np.array([-s[0] / 2, -s[1] / 2, 0.0]), np.array([s[0] / 2, s[1] / 2, s[2]])


def random_rig(rng, spec: Spec, lo, hi) -> tuple[Rig, dict]:
    """N cameras on a horizontal line at one height inside the room (a baseline that does not
    fit is shortened, and said so in the returned notes)."""
    from scenes.camera import eccentricity_for_view

    r = spec.rig
    n = _i(rng, r.cameras)
    margin = 0.3
    h = float(np.clip(_u(rng, r.height), lo[2] + margin, hi[2] - margin))
    base = _u(rng, r.baseline)
    theta = rng.uniform(0, 2 * np.pi)
    u = np.array([math.cos(theta), math.sin(theta), 0.0])
    span = np.abs(u[:2]) * base * (n - 1)
    room = (hi - lo)[:2] - 2 * margin
    fit = min(1.0, *(room[k] / span[k] for k in range(2) if span[k] > 1e-12))
    notes = {}
    if fit < 1.0:
        notes["baseline_shortened_from"] = base
        base *= fit
    half = 0.5 * np.abs(u[:2]) * base * (n - 1)
    c_lo = lo[:2] + margin + half
    c_hi = hi[:2] - margin - half
    c = np.append(rng.uniform(c_lo, np.maximum(c_hi, c_lo)), h)
    if r.axis == "horizontal":
        a0 = np.array([-u[1], u[0], 0.0])
        if np.dot(a0, -c) < 0:  # face the room's middle
            a0 = -a0
    else:
        a0 = np.array([0.0, 0.0, -1.0 if r.axis == "down" else 1.0])
    cams = []
    for k in range(n):
        fov = _u(rng, r.fov_deg)
        if r.eccentricity is not None:
            eps = _u(rng, r.eccentricity)
        else:
            pm = r.phi_max_deg if r.phi_max_deg is not None else (95.0, 110.0)
            pm = float(np.clip(_u(rng, pm), fov / 2 + 1.0, 179.0 - fov / 2))
            eps = float(eccentricity_for_view(math.radians(pm), math.radians(fov / 2)))
        pos = c + (k - (n - 1) / 2) * base * u
        axis = _tilt(rng, a0, r.tilt_deg)
        cams.append(
            CameraEntry(
                name=f"cam{k}",
                position=tuple(float(x) for x in pos),
                axis=tuple(float(x) for x in axis),
                eccentricity=eps,
                perspective_fov_deg=fov,
                image_size=spec.dataset.image_size,
                mirror_rim_radius=r.rim_radius,
                body=r.body,
            )
        )
    return Rig(method="random", cameras=cams), notes


def fixed_room_box(rng, spec: Spec, rig: Rig):
    """A room of the sampled size around a given rig (grown to hold it with a margin)."""
    P = np.array([c.position for c in rig.cameras])
    lo, hi = room_box(rng, spec)
    mid = P.mean(axis=0)
    shift = np.array([mid[0], mid[1], 0.0])
    lo, hi = lo + shift, hi + shift
    lo = np.minimum(lo, P.min(axis=0) - 0.5)
    hi = np.maximum(hi, P.max(axis=0) + 0.5)
    lo[2] = min(lo[2], 0.0)
    return lo, hi


def seen_whole(rig: Rig, boards, props=(), hardware: Rig | None = None) -> dict:
    """``{board: [cameras that see every corner]}`` (boards, props and the other cameras'
    bodies occlude)."""
    vis = visibility(rig, boards, props, hardware)
    return {
        b.name: [e.name for e in rig.cameras if bool(np.all(vis[e.name][b.name][1]))]
        for b in boards
    }


def visibility(rig: Rig, boards, props=(), hardware: Rig | None = None) -> dict:
    """``{camera: {board: (uv (n, 2) NaN where unseen, visible (n,) bool)}}``: the one
    corner visibility (:func:`scenes.occlusion.corner_visibility`) with the boards, the props
    and the other cameras' bodies as occluders (``hardware``: the designed entries, default
    ``rig``)."""
    hardware = rig if hardware is None else hardware
    return rig_visibility(rig, Occluders(list(boards), list(props), hardware))


def place_boards(rng, spec: Spec, rig: Rig, lo, hi, hardware=None) -> list[Checkerboard]:
    """Boards at random poses in front of the rig, each kept only when ``min_cameras``
    cameras see all its corners (after ``tries`` attempts the best pose found is kept; the
    labels then flag it)."""
    bs = spec.scene.boards
    n = _i(rng, bs.count)
    P = np.array([c.position for c in rig.cameras])
    A = np.array([c.axis for c in rig.cameras])
    mid = P.mean(axis=0)
    axis = A.mean(axis=0)
    axis = _unit(axis) if np.linalg.norm(axis) > 1e-6 else _unit(A[0])
    phi = min(c.camera().phi_max for c in rig.cameras)
    cone = math.degrees(min(max(phi - math.radians(15), math.radians(10)), math.radians(80)))
    boards: list[Checkerboard] = []
    for k in range(n):
        rows, cols = _i(rng, bs.rows), _i(rng, bs.cols)
        if rows % 2 == cols % 2:  # odd x even: no 180-degree ambiguity
            cols += 1
        square = _u(rng, bs.square)
        best, best_n = None, -1
        for _ in range(bs.tries):
            v = _tilt(rng, axis, (0.0, cone))
            d = _u(rng, bs.distance)
            center = mid + d * v
            normal = _tilt(rng, -v, bs.tilt_deg)
            up = (0.0, 0.0, 1.0) if abs(normal[2]) < 0.95 else (0.0, 1.0, 0.0)
            b = Checkerboard(
                f"board{k}",
                rows,
                cols,
                square,
                tuple(map(float, center)),
                tuple(map(float, normal)),
                up,
            )
            ext = b.extent_corners()
            if np.any(ext < lo + 0.05) or np.any(ext > hi - 0.05):
                continue
            r_b = math.hypot(*b.board_half_size)
            if any(
                np.linalg.norm(np.asarray(o.center) - center) < r_b + math.hypot(*o.board_half_size)
                for o in boards
            ):
                continue
            if b.distance_to(P) < bs.clearance:
                continue
            m = len(seen_whole(rig, [*boards, b], hardware=hardware)[b.name])
            if m > best_n:
                best, best_n = b, m
            if m >= bs.min_cameras:
                break
        if best is not None:
            boards.append(best)
    return boards


def board_gap(b: Checkerboard, P) -> float:
    """The least distance (m) from the points ``P`` (the cameras' viewpoints) to the board's
    rectangle (:meth:`scenes.targets.Checkerboard.distance_to`)."""
    return b.distance_to(P)


def _pose_ok(b: Checkerboard, boards, P, lo, hi, clearance: float = 0.2) -> bool:
    """Inside the room, clear of the other boards and of the cameras."""
    ext = b.extent_corners()
    if np.any(ext < lo + 0.05) or np.any(ext > hi - 0.05):
        return False
    r_b = math.hypot(*b.board_half_size)
    c = np.asarray(b.center, dtype=float)
    if any(
        np.linalg.norm(np.asarray(o.center) - c) < r_b + math.hypot(*o.board_half_size)
        for o in boards
    ):
        return False
    return b.distance_to(P) >= clearance


def calibration_role(rig: Rig, index: int) -> tuple[str, bool]:
    """``placement = 'calibration'``: (reference camera, for the whole rig?) of sample
    ``index``: even samples show the board to the whole rig, odd ones close to one camera;
    the reference camera changes every second sample."""
    return rig.cameras[(index // 2) % len(rig.cameras)].name, index % 2 == 0


def place_calibration_board(rng, spec: Spec, rig: Rig, lo, hi, index: int, hardware=None):
    """The one board of a calibration set at a pose for sample ``index``, centred on the ray
    of a pixel of the reference camera (:func:`calibration_role`) drawn area-uniformly over
    the image annulus ``rim_fraction`` (so the views reach out to the rim), tilted by
    ``tilt_deg``: for the whole rig ``distance`` metres from that camera and seen whole by
    ``min_cameras`` cameras, else ``near`` metres and seen whole by the reference camera.
    After ``tries`` poses the best is kept (the labels flag it). Returns
    (boards, cameras required, role)."""
    bs = spec.scene.boards
    ref, whole_rig = calibration_role(rig, index)
    need = bs.min_cameras if whole_rig else 1
    e = rig.entry(ref)
    cam = e.camera()
    P = np.array([c.position for c in rig.cameras])
    circ = circle_of(cam)  # the mirror circle (a designed camera: the inscribed one)
    cx, cy, R = circ.cx, circ.cy, circ.radius
    q0, q1 = (x * x for x in _pair(bs.rim_fraction))
    best, best_n = None, -1
    for _ in range(bs.tries):
        rho = R * math.sqrt(rng.uniform(q0, q1) if q1 > q0 else q0)
        psi = rng.uniform(0, 2 * np.pi)
        uv = np.array([[cx + rho * math.cos(psi), cy + rho * math.sin(psi)]])
        O, d, ok = e.rays(uv, cam)
        dist = _u(rng, bs.distance if whole_rig else bs.near)
        normal = _tilt(rng, -d[0], bs.tilt_deg)
        if not ok[0]:
            continue
        center = np.asarray(O, dtype=float) + dist * d[0]
        up = (0.0, 0.0, 1.0) if abs(normal[2]) < 0.95 else (0.0, 1.0, 0.0)
        b = Checkerboard(
            "board0",
            bs.rows,
            bs.cols,
            bs.square,
            tuple(map(float, center)),
            tuple(map(float, normal)),
            up,
        )
        if not _pose_ok(b, [], P, lo, hi, bs.clearance):
            continue
        seen = seen_whole(rig, [b], hardware=hardware)[b.name]
        m = len(seen) if ref in seen else 0
        if m > best_n:
            best, best_n = b, m
        if m >= need:
            break
    return ([] if best is None else [best]), need, ("rig" if whole_rig else f"near {ref}")


#: the stream of the hand-like occluders within a sample: ``SeedSequence([seed, i])``'s child
#: 8 (0-6 the sample's first streams, 7 the frames)
HANDS_CHILD = 8


def hand_props(rng, boards, probability: float, first_id: int) -> list[world.Prop]:
    """Hand-like occluders over the boards' edges: with ``probability``
    per board, a skin-coloured capsule (radius 35-50 mm, 15-25 cm long: a hand and wrist)
    2-6 cm in front of the board's patterned side, reaching across a random point of its
    outer edge past the white border over 0.5-2 squares, as a hand holding it. Props: they
    occlude in the labels."""
    import trimesh

    out = []
    for b in boards:
        if rng.random() >= probability:
            continue
        right, up, n = b.frame()
        hw, hh = b.board_half_size
        side = int(rng.integers(4))
        t = rng.uniform(-0.8, 0.8)
        edge = [(hw, t * hh), (-hw, t * hh), (t * hw, hh), (t * hw, -hh)][side]
        inward = [-right, right, -up, up][side]  # from that edge into the board
        radius = rng.uniform(0.035, 0.05)
        length = rng.uniform(0.15, 0.25)
        # how far the hand reaches onto the board: past the white border, over 0.5-2 squares
        border = b.board_half_size[0] - b.pattern_half_size[0]
        reach = min(border + rng.uniform(0.5, 2.0) * b.square, 0.8 * length)
        gap = rng.uniform(0.02, 0.06) + radius
        c = np.asarray(b.center) + edge[0] * right + edge[1] * up
        centre = c + (reach - length / 2) * inward + gap * n
        mesh = trimesh.creation.capsule(height=length, radius=radius, count=[10, 10])
        z = inward  # the capsule's axis (its local z) across the edge
        x = np.cross(n, z)
        R = np.stack([x, np.cross(z, x), z], axis=1)
        V = np.asarray(mesh.vertices, dtype=float) @ R.T + centre
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, centre
        tone = rng.uniform(0.55, 0.9)
        colour = (tone, 0.75 * tone, 0.62 * tone)
        out.append(
            world.Prop(f"hand{len(out)}", "hand", V, np.asarray(mesh.faces), colour,
                       first_id + len(out), "diffuse", T)
        )  # fmt: skip
    return out


def real_frame_rig(spec: Spec, rig: Rig, index: int) -> Rig:
    """``rig``'s designed cameras on the spec's real frame (:mod:`omnistereo.dataset.frame`):
    a fixed rig's frames from the dataset's frame stream (the same in every sample), a random
    rig's from the sample's; calibrated cameras stay as they are."""
    fr = spec.frame
    seed = int(spec.dataset.seed)
    if spec.fixed_rig is not None:
        ss = np.random.SeedSequence([seed, FRAME_ENTROPY])
    else:
        ss = np.random.SeedSequence([seed, int(index)], spawn_key=(FRAME_CHILD,))
    cams = []
    for e, s in zip(rig.cameras, ss.spawn(len(rig.cameras)), strict=True):
        if e.model == "mei":
            cams.append(e)
        elif fr.camera is not None:
            cams.append(calibrated_entry(e, fr.camera))
        else:
            p = draw_frame(np.random.default_rng(s), fr)
            cams.append(real_frame_entry(e, fr.width, fr.height, p))
    return Rig(method=rig.method, cameras=cams)


def scene_of_sample(spec: Spec, index: int) -> dict:
    """Everything random about sample ``index`` except the render noise: rig, room, textures,
    boards, props, lights (as parameters), sensor parameters and seeds."""
    ss = np.random.SeedSequence([spec.dataset.seed, index])
    s_rig, s_room, s_boards, s_props, s_light, s_render, s_sensor = ss.spawn(7)
    r_room = np.random.default_rng(s_room)
    notes = {}
    if spec.fixed_rig is not None:
        rig = parse_rig(spec.fixed_rig)
        lo, hi = fixed_room_box(r_room, spec, rig)
    else:
        lo, hi = room_box(r_room, spec)
        rig, notes = random_rig(np.random.default_rng(s_rig), spec, lo, hi)
    hardware = rig
    if spec.frame is not None:
        rig = real_frame_rig(spec, rig, index)
    if spec.scene.style == "indoor":
        tex_kind = indoor_textures(r_room)
    else:
        kinds = list(spec.scene.textures)
        tex_kind = {f: str(r_room.choice(kinds)) for f in world.FACES}
    tex = {f: world.make_texture(k, r_room) for f, k in tex_kind.items()}
    tile = _u(r_room, spec.scene.tile_m)
    bright = _u(r_room, spec.scene.wall_brightness)
    r_boards = np.random.default_rng(s_boards)
    calib = spec.scene.boards.placement == "calibration"
    if calib:
        boards, required, role = place_calibration_board(
            r_boards, spec, rig, lo, hi, index, hardware
        )
    else:
        boards, required, role = place_boards(r_boards, spec, rig, lo, hi, hardware), None, None
    missing = _i(np.random.default_rng(s_boards), spec.scene.boards.count) - len(boards)
    if missing:  # no pose inside the room: said in the labels, never silently
        notes["boards_not_placed"] = missing
    r_props = np.random.default_rng(s_props)
    keep = [(np.asarray(c.position), 0.3) for c in rig.cameras]
    keep += [(np.asarray(b.center), math.hypot(*b.board_half_size) + 0.05) for b in boards]
    props = world.clutter(
        r_props,
        _i(r_props, spec.scene.clutter),
        lo,
        hi,
        _pair(spec.scene.clutter_size),
        keep,
        first_id=len(boards) + 1,
    )
    hands = spec.scene.boards.hands
    if hands > 0:
        ss_h = np.random.SeedSequence([spec.dataset.seed, index], spawn_key=(HANDS_CHILD,))
        props = props + hand_props(np.random.default_rng(ss_h), boards, hands, len(boards)
                                   + len(props) + 1)  # fmt: skip
    sc_ = spec.scene
    if sc_.boards.holder > 0 or sc_.boards.stand > 0 or sc_.people != 0:
        ss_p = np.random.SeedSequence([spec.dataset.seed, index], spawn_key=(PEOPLE_CHILD,))
        people, unheld = people_props(np.random.default_rng(ss_p), spec, rig, boards, props,
                                      lo, hi, hardware, len(boards) + len(props) + 1)  # fmt: skip
        props = props + people
        if unheld:  # said in the labels, never silently
            notes["boards_without_holder"] = unheld
    if sc_.furniture != 0:
        ss_f = np.random.SeedSequence([spec.dataset.seed, index], spawn_key=(FURNITURE_CHILD,))
        props = props + furnish(np.random.default_rng(ss_f), spec, rig, boards, props, lo, hi,
                                hardware, len(boards) + len(props) + 1)  # fmt: skip
    r_light = np.random.default_rng(s_light)
    # count, power, and the state every camera's light generator starts from
    lights = (
        _i(r_light, spec.lighting.lights),
        _u(r_light, spec.lighting.power),
        s_light.spawn(1)[0].generate_state(4),
    )
    windows = _i(r_light, spec.lighting.windows)  # drawn last: specs without keep their draws
    n_cam = len(rig.cameras)
    render_seeds = [int(s) for s in s_render.generate_state(n_cam)]
    return {
        "seed_entropy": [int(spec.dataset.seed), int(index)],
        "sample_seed": sample_seed(spec.dataset.seed, index),
        "rig": rig,
        # the designed cameras (mirror, body) the rig's cameras are built from: the same
        # entries as ``rig`` without a [frame]
        "hardware": hardware,
        "notes": notes,
        "room": (lo, hi),
        "textures": tex,
        "texture_kinds": tex_kind,
        "tile_m": tile,
        "wall_brightness": bright,
        "boards": boards,
        # placement = 'calibration': cameras that must see the board whole, and for whom
        "board_required": required,
        "board_role": role,
        "props": props,
        "lights": lights,
        "windows": windows,
        "render_seeds": render_seeds,
        "sensor_seeds": s_sensor.spawn(n_cam),
        "sensor": sensor_params(np.random.default_rng(s_sensor), spec.sensor),
    }


# --- furnished rooms: furniture, people -------------------------------------------------

#: the streams of furniture and people within a sample: ``SeedSequence([seed, i])``'s
#: children 9 and 10 (after the hands' 8), so specs without them keep every draw
FURNITURE_CHILD = 9
PEOPLE_CHILD = 10
#: least distance (m) from furniture and people to a camera's viewpoint, and between pieces
CAMERA_CLEARANCE = 0.45
GAP = 0.03
#: tries per piece of furniture or person before it is dropped
PLACE_TRIES = 25
#: wall textures of ``style = "indoor"``: walls, floor, ceiling
INDOOR_WALLS = ("plaster", "plaster", "concrete")
INDOOR_FLOORS = ("carpet", "concrete", "wood")


def indoor_textures(rng) -> dict:
    """``{face: texture kind}`` of an indoor room: the four walls one kind (painted plaster
    or concrete), a carpet, concrete or wooden floor, a plaster ceiling."""
    wall = str(rng.choice(INDOOR_WALLS))
    kinds = {f: wall for f in world.FACES}
    kinds["wall_z-"] = str(rng.choice(INDOOR_FLOORS))
    kinds["wall_z+"] = "plaster"
    return kinds


class _Block:
    """A yaw-oriented box: centre (x, y), half sides, yaw (rad), z range — the collision
    shape of furniture, people, cameras and boards."""

    def __init__(self, cx, cy, hx, hy, yaw, z0, z1):
        self.c = np.array([cx, cy], dtype=float)
        self.h = np.array([hx, hy], dtype=float)
        self.R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        self.z = (float(z0), float(z1))

    @classmethod
    def of_points(cls, P, pad: float = 0.0, yaw: float = 0.0) -> _Block:
        """The box around the points ``P`` (n, 3) in the frame turned by ``yaw``."""
        P = np.asarray(P, dtype=float)
        c, s = math.cos(yaw), math.sin(yaw)
        q = P[:, :2] @ np.array([[c, -s], [s, c]])  # into the turned frame
        lo, hi = q.min(axis=0) - pad, q.max(axis=0) + pad
        mid = np.array([[c, -s], [s, c]]) @ (0.5 * (lo + hi))
        return cls(mid[0], mid[1], *(0.5 * (hi - lo)), yaw, P[:, 2].min() - pad,
                   P[:, 2].max() + pad)  # fmt: skip

    def corners(self) -> np.ndarray:
        s = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float) * self.h
        return s @ self.R.T + self.c

    def overlaps(self, o: _Block) -> bool:
        if self.z[1] <= o.z[0] or o.z[1] <= self.z[0]:
            return False
        A, B = self.corners(), o.corners()
        for ax in (*self.R.T, *o.R.T):  # separating axes: the four edge normals
            a, b = A @ ax, B @ ax
            if a.max() <= b.min() or b.max() <= a.min():
                return False
        return True


def _fixed_blocks(rig: Rig, boards, props) -> list[_Block]:
    """What furniture and people must keep clear of: the cameras (with
    :data:`CAMERA_CLEARANCE`), the boards and the props already placed."""
    out = []
    for e in rig.cameras:
        x, y, z = e.position
        r = CAMERA_CLEARANCE
        out.append(_Block(x, y, r, r, 0.0, z - r, z + r))
    for b in boards:
        out.append(_Block.of_points(b.extent_corners(), 0.05))
    for p in props:
        out.append(_Block.of_points(p.vertices, GAP))
    return out


def _seen(rig: Rig, boards, props, hardware) -> dict:
    """``{(camera, board): visible corners (k, 3)}``: what no new piece may hide."""
    vis = visibility(rig, boards, props, hardware)
    return {
        (e.name, b.name): b.corners_world()[vis[e.name][b.name][1]]
        for e in rig.cameras
        for b in boards
    }


def _hides(prop: world.Prop, rig: Rig, seen: dict) -> bool:
    """Whether ``prop`` hides a corner some camera sees."""
    pos = {e.name: np.asarray(e.position, dtype=float) for e in rig.cameras}
    for (cam, _), P in seen.items():
        if len(P) and props_blocked(pos[cam], P, [prop]).any():
            return True
    return False


def _inside(V, lo, hi, margin: float = 0.002) -> bool:
    """Inside the room's walls and under its ceiling (standing on the floor is inside)."""
    m = np.array([margin, margin, -1e-9])
    return bool(np.all(V >= lo + m) and np.all(V <= hi - margin))


def _wall_pose(rng, asset, lo, hi, wall: int | None = None):
    """A pose that puts the asset's back against a random wall (pipes: under the ceiling),
    facing into the room: (4x4, the wall's length) or None when it does not fit."""
    from scenes.assets.core import rot_z

    a_lo, a_hi = asset.bounds()
    w = int(rng.integers(4)) if wall is None else int(wall)  # x-, x+, y-, y+
    axis, end = w // 2, w % 2
    other = 1 - axis
    inward = np.zeros(2)
    inward[axis] = -1.0 if end else 1.0
    yaw = math.atan2(inward[1], inward[0]) - math.pi / 2  # local +y -> inward
    half = max(abs(a_lo[0]), abs(a_hi[0]))
    t_lo, t_hi = lo[other] + half + 0.02, hi[other] - half - 0.02
    if t_hi < t_lo:
        return None
    t = rng.uniform(t_lo, t_hi)
    p = np.zeros(3)
    p[other] = t
    wall = hi[axis] if end else lo[axis]
    p[axis] = wall + inward[axis] * (-a_lo[1] + 0.005)
    if asset.mount == "ceiling":
        p[other] = 0.5 * (lo[other] + hi[other])
        p[2] = hi[2] - 0.005
    return rot_z(yaw, p)


def _pieces_fit(cand_V, blocks, lo, hi, block) -> bool:
    return _inside(cand_V, lo, hi) and not any(block.overlaps(o) for o in blocks)


def furnish(rng, spec: Spec, rig: Rig, boards, props, lo, hi, hardware, first_id: int):
    """``scene.furniture`` pieces from the asset library (:mod:`scenes.assets`): wall kinds
    with their back against a random wall, pipes and cable trays along a wall under the
    ceiling, chairs in front of a desk (or anywhere on the floor); each clear of the cameras
    (:data:`CAMERA_CLEARANCE`), the boards and every piece already placed, inside the room,
    and hiding no board corner a camera sees. A piece that finds no such place in
    :data:`PLACE_TRIES` is dropped. Props (one instance each)."""
    from render.assets import asset_prop
    from scenes import assets
    from scenes.assets.core import rot_z

    sc = spec.scene
    n = _i(rng, sc.furniture)
    kinds = list(sc.furniture_kinds)
    blocks = _fixed_blocks(rig, boards, props)
    seen = _seen(rig, boards, props, hardware)
    out, desks = [], []
    for k in range(n):
        kind = kinds[int(rng.integers(len(kinds)))]
        seed = int(rng.integers(2**31))
        built = {}  # the piece, built once (pipes: once per wall direction, as long as it)
        for _ in range(PLACE_TRIES):
            wall = int(rng.integers(4))
            key = 1 - wall // 2 if kind == "pipes" else 0
            if key not in built:
                r = np.random.default_rng(seed)
                kw = {"length": float(hi[key] - lo[key]) - 0.1} if kind == "pipes" else {}
                built[key] = assets.build(kind, r, **kw)
            asset = built[key]
            if kind == "chair" and desks and rng.random() < 0.8:  # at a desk, facing it
                D, (dw, dd) = desks[int(rng.integers(len(desks)))]
                yaw = math.atan2(D[1, 1], D[0, 1]) + math.pi / 2 + rng.uniform(-0.5, 0.5)
                at = D[:3, :3] @ (rng.uniform(-dw / 3, dw / 3), dd / 2 + rng.uniform(0.05, 0.35), 0)
                T = rot_z(yaw, at + D[:3, 3])
            elif asset.mount == "floor":
                xy = rng.uniform(lo[:2] + 0.3, hi[:2] - 0.3)
                T = rot_z(rng.uniform(0, 2 * np.pi), (xy[0], xy[1], 0.0))
            else:
                T = _wall_pose(rng, asset, lo, hi, wall)
                if T is None:
                    continue
            placed = asset.transformed(T)
            V = np.concatenate([p.vertices for p in placed.parts])
            yaw = math.atan2(T[1, 0], T[0, 0])
            blk = _Block.of_points(V, GAP, yaw)
            if not _pieces_fit(V, blocks, lo, hi, blk):
                continue
            prop = asset_prop(placed, f"{kind}{k}", first_id + len(out), T)
            if _hides(prop, rig, seen):
                continue
            out.append(prop)
            blocks.append(blk)
            if kind in ("desk", "bench"):
                desks.append((T, asset.meta["footprint"]))
            break
    return out


def holder_prop(rng, b: Checkerboard, rig: Rig, blocks, lo, hi, seen, instance_id: int):
    """A person holding board ``b`` at its two side edges in front of their torso, facing
    the board's front: standing with the shoulders a little above its centre, or for a board
    too low for that, on one knee. The first stance (nearest first, 0.12-0.6 m behind the
    board; up to 4 grips along the edges, those nearest the shoulders first) that reaches,
    keeps the body behind the board, fits the room, keeps clear of the cameras and the other
    blocks and hides no corner a camera sees; None when none does (a board too high, or
    facing up or down)."""
    from render.assets import asset_prop
    from scenes.assets import person
    from scenes.assets.core import rot_z
    from scenes.assets.person import PROPORTIONS, arm_reach, shoulders

    right, up, n = b.frame()
    f = np.array([n[0], n[1], 0.0])
    if np.linalg.norm(f) < 0.4:
        return None
    f /= np.linalg.norm(f)
    c = np.asarray(b.center, dtype=float)
    hw, hh = b.board_half_size
    seed = int(rng.integers(2**31))
    lift = rng.uniform(0.1, 0.35)  # shoulders above the board's centre
    H = float(np.clip((c[2] + lift) / PROPORTIONS["shoulder"], 1.5, 1.95))
    stances = [(H, False)]
    if c[2] < 1.1:
        stances.append((float(rng.uniform(1.6, 1.9)), True))
    yaw = math.atan2(f[1], f[0]) - math.pi / 2
    offs0 = [rng.uniform(-0.3, 0.3) * hh] + [k * hh for k in (-0.85, -0.55, 0.55, 0.85)]
    for H, kneel in stances:
        reach = 0.985 * arm_reach(H)
        # grips along the side edges: a random one, then those nearest the shoulders first
        shoulder = shoulders(H, kneel)[0, 2]
        offs = offs0[:1] + sorted(offs0[1:], key=lambda o: abs(c[2] + o * up[2] - shoulder))
        for off in offs[:4]:
            for d in np.arange(0.12, 0.62, 0.04):
                T = rot_z(yaw, (c[0] - d * f[0], c[1] - d * f[1], 0.0))
                Rw, tw = T[:3, :3], T[:3, 3]
                grips = []
                for s in (-1, 1):  # left hand, right hand (the person's right: Rw[:, 0])
                    o = right if np.dot(right, Rw[:, 0] * s) > 0 else -right
                    g = c + hw * o + off * up
                    grips.append(((g - tw) @ Rw, up @ Rw, o @ Rw, n @ Rw))
                S = shoulders(H, kneel)  # out of reach: skip before building the mesh
                W = [g + 0.055 * o - 0.035 * n_ for g, _, o, n_ in grips]
                if max(np.linalg.norm(w - sh) for w, sh in zip(W, S, strict=True)) > reach:
                    continue
                a = person(np.random.default_rng(seed), H, grips, kneel)
                if a is None:
                    continue
                placed = a.transformed(T)
                body = np.concatenate([p.vertices for p in placed.parts if p.name != "hands"])
                q = body - c
                on = (np.abs(q @ right) < hw + 0.03) & (np.abs(q @ up) < hh + 0.03)
                if np.any(q[on] @ n > -0.01):  # the body pokes through the board
                    continue
                V = np.concatenate([p.vertices for p in placed.parts])
                blk = _Block.of_points(V, GAP, yaw)
                if not _inside(V, lo, hi) or any(blk.overlaps(o) for o in blocks):
                    continue
                prop = asset_prop(placed, f"holder_{b.name}", instance_id, T)
                if _hides(prop, rig, seen):
                    continue
                return prop, blk
    return None


def stand_prop(rng, b: Checkerboard, rig: Rig, blocks, lo, hi, seen, instance_id: int):
    """A tripod stand under board ``b``, its clamp on the middle of the bottom edge (1 cm
    behind the board), turned to face the board's front; None where the edge is less than
    0.15 m above the floor, the board faces up or down, or the stand does not fit (room,
    blocks) or would hide a seen corner."""
    from render.assets import asset_prop
    from scenes.assets import board_stand
    from scenes.assets.core import rot_z

    _, up, n = b.frame()
    if abs(n[2]) > 0.9:
        return None
    hh = b.board_half_size[1]
    edge = np.asarray(b.center, dtype=float) - hh * up - 0.01 * n
    if edge[2] < 0.15:
        return None
    a = board_stand(rng, edge[2])
    yaw = math.atan2(n[1], n[0]) - math.pi / 2
    T = rot_z(yaw, (edge[0], edge[1], 0.0))
    placed = a.transformed(T)
    V = np.concatenate([p.vertices for p in placed.parts])
    blk = _Block.of_points(V[V[:, 2] < edge[2] - 0.06], GAP, yaw)  # the clamp touches it
    if not _inside(V, lo, hi) or any(blk.overlaps(o) for o in blocks):
        return None
    prop = asset_prop(placed, f"stand_{b.name}", instance_id, T)
    if _hides(prop, rig, seen):
        return None
    return prop, blk


def people_props(rng, spec: Spec, rig: Rig, boards, props, lo, hi, hardware, first_id: int):
    """People: with ``boards.holder`` probability per board a person holding it
    (:func:`holder_prop`), with ``boards.stand`` each other board on a stand
    (:func:`stand_prop`), and ``scene.people`` bystanders standing on the floor, arms at
    their sides, facing a random way, placed as furniture is. (props, names of the boards
    whose holder found no stance)."""
    from render.assets import asset_prop
    from scenes.assets import person
    from scenes.assets.core import rot_z

    blocks = _fixed_blocks(rig, [], props)
    board_blocks = {b.name: _Block.of_points(b.extent_corners(), 0.05) for b in boards}
    seen = _seen(rig, boards, props, hardware)
    out, missing = [], []
    for b in boards:
        if rng.random() >= spec.scene.boards.holder:
            continue
        others = [v for k, v in board_blocks.items() if k != b.name]
        got = holder_prop(rng, b, rig, blocks + others, lo, hi, seen, first_id + len(out))
        if got is None:
            missing.append(b.name)
        else:
            out.append(got[0])
            blocks.append(got[1])
    held = {p.name[len("holder_") :] for p in out}
    for b in boards:  # the others on stands
        if b.name in held or rng.random() >= spec.scene.boards.stand:
            continue
        others = [v for k, v in board_blocks.items() if k != b.name]
        got = stand_prop(rng, b, rig, blocks + others, lo, hi, seen, first_id + len(out))
        if got is not None:
            out.append(got[0])
            blocks.append(got[1])
    blocks += list(board_blocks.values())
    for k in range(_i(rng, spec.scene.people)):
        seed = int(rng.integers(2**31))
        for _ in range(PLACE_TRIES):
            xy = rng.uniform(lo[:2] + 0.3, hi[:2] - 0.3)
            yaw = rng.uniform(0, 2 * np.pi)
            T = rot_z(yaw, (xy[0], xy[1], 0.0))
            a = person(np.random.default_rng(seed))
            placed = a.transformed(T)
            V = np.concatenate([p.vertices for p in placed.parts])
            blk = _Block.of_points(V, GAP, yaw)
            if not _pieces_fit(V, blocks, lo, hi, blk):
                continue
            prop = asset_prop(placed, f"person{k}", first_id + len(out), T)
            if _hides(prop, rig, seen):
                continue
            out.append(prop)
            blocks.append(blk)
            break
    return out, missing
