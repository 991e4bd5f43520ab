"""Furniture and clutter builders (see :mod:`scenes.assets` for the frame and the kinds)."""

from __future__ import annotations

import numpy as np

from scenes.assets.core import Asset, Look, Part, box, cylinder, grey_colour, join

FURNITURE_KINDS = ("desk", "chair", "shelf", "cabinet", "door", "whiteboard", "pipes", "bench")
#: kinds whose back stands against a wall (the rest stand anywhere on the floor)
WALL_KINDS = ("desk", "shelf", "cabinet", "door", "whiteboard", "bench")


def _seed(rng) -> int:
    return int(rng.integers(2**31))


def wood(rng, light=None) -> Look:
    v = rng.uniform(0.25, 0.6) if light is None else light
    col = (v, v * rng.uniform(0.62, 0.7), v * rng.uniform(0.42, 0.5))
    return Look("wood", col, rng.uniform(0.25, 0.45), "wood", _seed(rng), rng.uniform(0.5, 1.0))


def laminate(rng) -> Look:
    return Look(
        "plastic",
        grey_colour(rng, 0.45, 0.8, 0.06),
        rng.uniform(0.3, 0.5),
        "plaster",
        _seed(rng),
        0.8,
    )


def metal(rng, lo=0.45, hi=0.75) -> Look:
    return Look("metal", grey_colour(rng, lo, hi, 0.03), rng.uniform(0.15, 0.4))


def painted(rng, lo=0.15, hi=0.75) -> Look:
    """Painted metal or board: semi-gloss, low saturation."""
    return Look("plastic", grey_colour(rng, lo, hi, 0.08), rng.uniform(0.2, 0.45))


def _mat_colour(rng, lo=0.08, hi=0.5, sat=0.45) -> tuple:
    """Book spines, boxes: a muted colour."""
    return grey_colour(rng, lo, hi, sat)


# --- clutter on a surface ----------------------------------------------------------------


def _monitor(rng, x, y, z):
    w = rng.uniform(0.45, 0.62)
    h = w * rng.uniform(0.56, 0.64)
    lift = rng.uniform(0.08, 0.14)
    body = painted(rng, 0.02, 0.08)
    frame = join(
        box((x - 0.1, y - 0.09, z), (x + 0.1, y + 0.09, z + 0.015)),  # foot
        box((x - 0.025, y - 0.03, z), (x + 0.025, y - 0.01, z + lift + 0.1)),  # neck
        box((x - w / 2, y - 0.015, z + lift), (x + w / 2, y + 0.012, z + lift + h)),  # bezel
    )
    bezel = 0.012
    screen = box(
        (x - w / 2 + bezel, y + 0.012, z + lift + bezel),
        (x + w / 2 - bezel, y + 0.014, z + lift + h - bezel),
    )
    s = Look("screen", grey_colour(rng, 0.01, 0.03, 0.1), rng.uniform(0.03, 0.08))
    return [Part("monitor", *frame, body), Part("screen", *screen, s)]


def _keyboard(rng, x, y, z):
    w, d = rng.uniform(0.36, 0.46), rng.uniform(0.12, 0.16)
    return [
        Part(
            "keyboard",
            *box((x - w / 2, y - d / 2, z), (x + w / 2, y + d / 2, z + 0.022)),
            painted(rng, 0.03, 0.6),
        )
    ]


def _books_flat(rng, x, y, z):
    parts, h = [], z
    for k in range(int(rng.integers(1, 5))):
        w, d, t = rng.uniform(0.15, 0.26), rng.uniform(0.2, 0.3), rng.uniform(0.015, 0.05)
        a = rng.uniform(-0.3, 0.3)
        c, s = np.cos(a), np.sin(a)
        V, F = box((-w / 2, -d / 2, 0), (w / 2, d / 2, t))
        V = V @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + (x, y, h)
        parts.append(Part(f"book{k}", V, F, Look("paper", _mat_colour(rng), 0.8)))
        h += t
    return parts


def _papers(rng, x, y, z):
    V, F = box((x - 0.105, y - 0.15, z), (x + 0.105, y + 0.15, z + rng.uniform(0.002, 0.02)))
    return [Part("papers", V, F, Look("paper", grey_colour(rng, 0.7, 0.85, 0.03), 0.9))]


def _mug(rng, x, y, z):
    r, h = rng.uniform(0.035, 0.045), rng.uniform(0.08, 0.11)
    return [
        Part(
            "mug",
            *cylinder((x, y, z), (x, y, z + h), r, 14),
            Look("plastic", _mat_colour(rng, 0.2, 0.8), 0.1),
            smooth=False,
        )
    ]


def _laptop(rng, x, y, z):
    w, d = rng.uniform(0.3, 0.36), rng.uniform(0.21, 0.25)
    shell = painted(rng, 0.05, 0.5)
    base = box((x - w / 2, y - d / 2, z), (x + w / 2, y + d / 2, z + 0.018))
    lid_t = 0.008
    ang = np.radians(rng.uniform(95, 115))  # opened, leaning back (-y is its back)
    V, F = box((-w / 2, 0, 0), (w / 2, lid_t, d))
    c, s = np.cos(ang - np.pi / 2), np.sin(ang - np.pi / 2)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    lid = (V @ R.T + (x, y - d / 2, z + 0.018), F)
    return [Part("laptop", *join(base, lid), shell)]


def _carton(rng, x, y, z):
    w, d, h = rng.uniform(0.15, 0.4), rng.uniform(0.15, 0.35), rng.uniform(0.1, 0.3)
    v = rng.uniform(0.3, 0.5)
    col = (v, v * 0.78, v * 0.55)
    return [
        Part(
            "box",
            *box((x - w / 2, y - d / 2, z), (x + w / 2, y + d / 2, z + h)),
            Look("paper", col, 0.9, "fabric", _seed(rng), 0.3),
        )
    ]


ITEMS = {
    "keyboard": _keyboard,
    "books": _books_flat,
    "papers": _papers,
    "mug": _mug,
    "laptop": _laptop,
    "box": _carton,
}


def clutter_on(rng, w: float, d: float, z: float, count: int) -> list[Part]:
    """``count`` small things on a ``w`` x ``d`` surface at height ``z`` (centred on x = 0,
    y = 0), side by side along x in random order, none over the edge."""
    names = list(ITEMS)
    parts, x = [], -w / 2 + 0.05
    for _ in range(int(count)):
        name = names[int(rng.integers(len(names)))]
        width = 0.5 if name in ("keyboard", "box") else 0.35
        if x + width > w / 2 - 0.03:
            break
        y = rng.uniform(-d / 2 + 0.18, d / 2 - 0.18) if d > 0.4 else 0.0
        parts += ITEMS[name](rng, x + width / 2, y, z)
        x += width + rng.uniform(0.0, 0.15)
    return parts


# --- furniture -------------------------------------------------------------------------


def desk(rng) -> Asset:
    w, d = rng.uniform(1.2, 1.7), rng.uniform(0.65, 0.8)
    h, t = rng.uniform(0.72, 0.76), rng.uniform(0.022, 0.032)
    top = wood(rng) if rng.random() < 0.5 else laminate(rng)
    legs_look = metal(rng) if rng.random() < 0.6 else painted(rng, 0.05, 0.3)
    legs = join(
        *[
            box(
                (sx * w / 2 - 0.05 * (sx > 0) - 0.0 * (sx < 0), sy * d / 2 - 0.05 * (sy > 0), 0),
                (sx * w / 2 + 0.05 * (sx < 0), sy * d / 2 + 0.05 * (sy < 0), h - t),
            )
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]
    )
    parts = [
        Part("top", *box((-w / 2, -d / 2, h - t), (w / 2, d / 2, h)), top),
        Part("legs", *legs, legs_look),
    ]
    if rng.random() < 0.5:  # a drawer unit under one side
        s = 1 if rng.random() < 0.5 else -1
        x0, x1 = sorted((s * (w / 2 - 0.06), s * (w / 2 - 0.5)))
        parts.append(
            Part(
                "drawers",
                *box((x0, -d / 2 + 0.05, 0.02), (x1, d / 2 - 0.08, h - t - 0.05)),
                painted(rng, 0.2, 0.7),
            )
        )
    # a monitor at the back, things in front of it
    if rng.random() < 0.8:
        parts += _monitor(rng, rng.uniform(-w / 4, w / 4), -d / 2 + 0.15, h)
        parts += _keyboard(rng, rng.uniform(-w / 6, w / 6), d / 2 - 0.18, h)
        rest = clutter_on(rng, w, 0.3, h, int(rng.integers(0, 3)))
        for p in rest:  # the other things along the front edge, away from the keyboard
            p.vertices = p.vertices + np.array([0.0, d / 2 - 0.2 - p.vertices[:, 1].mean(), 0.0])
        parts += [p for p in rest if abs(p.vertices[:, 0].mean()) > 0.35]
    else:
        parts += clutter_on(rng, w, d, h, int(rng.integers(1, 5)))
    return Asset("desk", parts, "wall", {"footprint": (w, d), "height": h})


def bench(rng) -> Asset:
    """A lab bench: a grey top on a steel frame, instruments on it, a shelf above."""
    w, d, h = rng.uniform(1.5, 2.2), rng.uniform(0.7, 0.9), rng.uniform(0.85, 0.92)
    frame_look = painted(rng, 0.1, 0.5)
    top = Look("plastic", grey_colour(rng, 0.2, 0.5, 0.05), 0.5, "concrete", _seed(rng), 0.8)
    legs = join(
        *[
            box(
                (sx * (w / 2 - 0.03) - 0.025, sy * (d / 2 - 0.03) - 0.025, 0),
                (sx * (w / 2 - 0.03) + 0.025, sy * (d / 2 - 0.03) + 0.025, h - 0.03),
            )
            for sx in (-1, 1)
            for sy in (-1, 1)
        ],
        box((-w / 2 + 0.03, -d / 2 + 0.03, 0.15), (w / 2 - 0.03, d / 2 - 0.03, 0.18)),
    )
    parts = [
        Part("top", *box((-w / 2, -d / 2, h - 0.03), (w / 2, d / 2, h)), top),
        Part("frame", *legs, frame_look),
    ]
    x = -w / 2 + 0.05
    k = 0
    while x < w / 2 - 0.35:  # instruments: boxes with a dark front and knobs
        iw, idp, ih = rng.uniform(0.25, 0.45), rng.uniform(0.25, 0.4), rng.uniform(0.12, 0.3)
        if x + iw > w / 2 - 0.03:
            break
        y0 = -d / 2 + 0.05
        parts.append(
            Part(
                f"instrument{k}",
                *box((x, y0, h), (x + iw, y0 + idp, h + ih)),
                painted(rng, 0.1, 0.7),
            )
        )
        parts.append(
            Part(
                f"panel{k}",
                *box(
                    (x + 0.02, y0 + idp, h + 0.02), (x + iw * 0.6, y0 + idp + 0.003, h + ih - 0.02)
                ),
                Look("screen", grey_colour(rng, 0.01, 0.04, 0.2), 0.06),
            )
        )
        knobs = [
            cylinder(
                (x + iw * (0.7 + 0.12 * j), y0 + idp, h + ih / 2),
                (x + iw * (0.7 + 0.12 * j), y0 + idp + 0.02, h + ih / 2),
                0.012,
                10,
            )
            for j in range(2)
        ]
        parts.append(Part(f"knobs{k}", *join(*knobs), metal(rng, 0.6, 0.8)))
        x += iw + rng.uniform(0.03, 0.2)
        k += 1
    return Asset("bench", parts, "wall", {"footprint": (w, d), "height": h + 0.3})


def chair(rng) -> Asset:
    seat_h = rng.uniform(0.44, 0.52)
    fabric = Look("fabric", grey_colour(rng, 0.03, 0.25, 0.3), 0.9, "fabric", _seed(rng), 0.15)
    base = painted(rng, 0.02, 0.1) if rng.random() < 0.7 else metal(rng)
    arms = []
    for k in range(5):
        a = 2 * np.pi * k / 5
        e = np.array([np.cos(a), np.sin(a), 0.0]) * 0.3
        arms.append(cylinder((0, 0, 0.08), e + np.array([0, 0, 0.06]), 0.018, 8))
        arms.append(cylinder(e, e + np.array([0, 0, 0.06]), 0.025, 8))  # castors
    arms.append(cylinder((0, 0, 0.06), (0, 0, seat_h - 0.05), 0.025, 12))
    sw = rng.uniform(0.44, 0.5)
    seat = box((-sw / 2, -sw / 2, seat_h - 0.06), (sw / 2, sw / 2, seat_h))
    bh = rng.uniform(0.45, 0.6)
    back = join(
        box(
            (-sw / 2 + 0.02, -sw / 2 - 0.02, seat_h + 0.08),
            (sw / 2 - 0.02, -sw / 2 + 0.04, seat_h + 0.08 + bh),
        ),
        box((-0.03, -sw / 2 - 0.02, seat_h - 0.05), (0.03, -sw / 2 + 0.0, seat_h + 0.1)),
    )
    parts = [Part("base", *join(*arms), base), Part("seat", *join(seat, back), fabric)]
    return Asset("chair", parts, "floor", {"footprint": (0.62, 0.62), "height": seat_h + 0.08 + bh})


def shelf(rng) -> Asset:
    w, d, h = rng.uniform(0.8, 1.2), rng.uniform(0.3, 0.4), rng.uniform(1.2, 2.1)
    look = wood(rng) if rng.random() < 0.5 else painted(rng, 0.3, 0.8)
    t = 0.02
    n = max(2, int(h / rng.uniform(0.32, 0.4)))
    boards = [
        box((-w / 2, -d / 2, 0), (-w / 2 + t, d / 2, h)),
        box((w / 2 - t, -d / 2, 0), (w / 2, d / 2, h)),
        box((-w / 2, -d / 2, 0), (w / 2, -d / 2 + 0.01, h)),
    ]
    levels = np.linspace(0.05, h - t, n + 1)
    boards += [box((-w / 2, -d / 2, z), (w / 2, d / 2, z + t)) for z in levels]
    parts = [Part("frame", *join(*boards), look)]
    for i, z in enumerate(levels[:-1]):
        gap = levels[i + 1] - z - t - 0.01
        x = -w / 2 + t + 0.005
        k = 0
        while x < w / 2 - t - 0.03:
            if rng.random() < 0.2:  # a box on the shelf
                bw = min(rng.uniform(0.15, 0.35), w / 2 - t - x - 0.005)
                bh = min(rng.uniform(0.1, 0.3), gap)
                if bw > 0.05:
                    v = rng.uniform(0.25, 0.55)
                    parts.append(
                        Part(
                            f"box{i}_{k}",
                            *box((x, -d / 2 + 0.02, z + t), (x + bw, d / 2 - 0.03, z + t + bh)),
                            Look("paper", (v, v * 0.8, v * 0.58), 0.9),
                        )
                    )
                x += bw + rng.uniform(0.0, 0.05)
            elif rng.random() < 0.12:  # a gap
                x += rng.uniform(0.05, 0.2)
            else:  # a book, upright
                bt = min(rng.uniform(0.015, 0.05), w / 2 - t - x - 0.002)
                bh = min(rng.uniform(0.6, 0.95) * gap, 0.32)
                bd = min(rng.uniform(0.15, 0.26), d - 0.04)
                if bt > 0.008:
                    parts.append(
                        Part(
                            f"book{i}_{k}",
                            *box((x, d / 2 - 0.02 - bd, z + t), (x + bt, d / 2 - 0.02, z + t + bh)),
                            Look("paper", _mat_colour(rng), 0.7),
                        )
                    )
                x += bt + 0.001
            k += 1
    return Asset("shelf", parts, "wall", {"footprint": (w, d), "height": h})


def cabinet(rng) -> Asset:
    w, d, h = rng.uniform(0.45, 1.0), rng.uniform(0.4, 0.6), rng.uniform(0.7, 1.9)
    look = painted(rng, 0.3, 0.8) if rng.random() < 0.6 else wood(rng)
    handle = metal(rng, 0.5, 0.8)
    body = box((-w / 2, -d / 2, 0), (w / 2, d / 2, h))
    fronts, handles = [], []
    drawers = h < 1.2 and rng.random() < 0.6
    if drawers:
        n = int(rng.integers(2, 5))
        for k in range(n):
            z0, z1 = 0.04 + k * (h - 0.06) / n, 0.04 + (k + 1) * (h - 0.06) / n - 0.006
            fronts.append(box((-w / 2 + 0.01, d / 2, z0), (w / 2 - 0.01, d / 2 + 0.018, z1)))
            handles.append(
                box((-0.08, d / 2 + 0.018, z1 - 0.06), (0.08, d / 2 + 0.035, z1 - 0.045))
            )
    else:
        n = 2 if w > 0.6 else 1
        for k in range(n):
            x0 = -w / 2 + 0.01 + k * (w - 0.02) / n
            x1 = x0 + (w - 0.02) / n - 0.004
            fronts.append(box((x0, d / 2, 0.05), (x1, d / 2 + 0.02, h - 0.01)))
            hx = x1 - 0.05 if (k == 0 and n == 2) or n == 1 else x0 + 0.05
            handles.append(
                cylinder(
                    (hx, d / 2 + 0.045, h / 2 - 0.1), (hx, d / 2 + 0.045, h / 2 + 0.1), 0.008, 8
                )
            )
    parts = [Part("body", *join(body, *fronts), look), Part("handles", *join(*handles), handle)]
    if h < 1.2 and rng.random() < 0.6:
        parts += clutter_on(rng, w, d, h, int(rng.integers(1, 3)))
    return Asset("cabinet", parts, "wall", {"footprint": (w, d + 0.05), "height": h})


def door(rng) -> Asset:
    w, h = rng.uniform(0.85, 1.0), rng.uniform(2.0, 2.1)
    leaf = wood(rng) if rng.random() < 0.5 else painted(rng, 0.4, 0.85)
    frame = painted(rng, 0.5, 0.9)
    f = 0.06
    frame_m = join(
        box((-w / 2 - f, 0, 0), (-w / 2, 0.04, h + f)),
        box((w / 2, 0, 0), (w / 2 + f, 0.04, h + f)),
        box((-w / 2, 0, h), (w / 2, 0.04, h + f)),
    )
    leaf_m = box((-w / 2, 0, 0.005), (w / 2, 0.025, h))
    hx = w / 2 - 0.08
    handle = join(
        cylinder((hx, 0.025, 1.02), (hx, 0.08, 1.02), 0.01, 8),
        cylinder((hx, 0.075, 1.02), (hx - 0.13, 0.075, 1.02), 0.011, 8),
    )
    parts = [
        Part("frame", *frame_m, frame),
        Part("leaf", *leaf_m, leaf),
        Part("handle", *handle, metal(rng, 0.55, 0.8)),
    ]
    return Asset("door", parts, "wall", {"footprint": (w + 2 * f, 0.09), "height": h + f})


def whiteboard(rng) -> Asset:
    w, h = rng.uniform(1.2, 2.0), rng.uniform(0.9, 1.2)
    z0 = rng.uniform(0.85, 1.0)
    al = metal(rng, 0.55, 0.75)
    f = 0.02
    frame = join(
        box((-w / 2 - f, 0, z0 - f), (w / 2 + f, 0.025, z0)),
        box((-w / 2 - f, 0, z0 + h), (w / 2 + f, 0.025, z0 + h + f)),
        box((-w / 2 - f, 0, z0), (-w / 2, 0.025, z0 + h)),
        box((w / 2, 0, z0), (w / 2 + f, 0.025, z0 + h)),
        box((-w / 3, 0.025, z0 - f), (w / 3, 0.08, z0 - f + 0.012)),
    )  # the pen tray
    board = box((-w / 2, 0, z0), (w / 2, 0.018, z0 + h))
    white = Look("plastic", grey_colour(rng, 0.75, 0.88, 0.02), 0.08, "plaster", _seed(rng), 1.0)
    parts = [Part("frame", *frame, al), Part("board", *board, white)]
    for k in range(int(rng.integers(0, 4))):  # pens in the tray
        x = rng.uniform(-w / 3 + 0.1, w / 3 - 0.1)
        parts.append(
            Part(
                f"pen{k}",
                *cylinder((x, 0.05, z0 - f + 0.022), (x + 0.13, 0.05, z0 - f + 0.022), 0.009, 8),
                Look("plastic", _mat_colour(rng, 0.05, 0.5, 0.6), 0.3),
            )
        )
    return Asset("whiteboard", parts, "wall", {"footprint": (w + 2 * f, 0.1), "height": z0 + h + f})


def pipes(rng, length: float = 3.0) -> Asset:
    """Along +x over ``length``, against the wall (y = 0 is the wall, +y the room), hung
    0.1-0.4 m below the ceiling (z = 0 here is the ceiling: the caller puts it there)."""
    L = float(length)
    parts = []
    drop = rng.uniform(0.1, 0.4)
    if rng.random() < 0.5:  # pipes
        y = 0.06
        for k in range(int(rng.integers(1, 4))):
            r = rng.uniform(0.015, 0.06)
            y += r
            z = -drop - r
            look = metal(rng) if rng.random() < 0.5 else painted(rng, 0.2, 0.85)
            parts.append(Part(f"pipe{k}", *cylinder((-L / 2, y, z), (L / 2, y, z), r, 14), look))
            y += r + rng.uniform(0.02, 0.08)
        brackets = [
            box((x - 0.015, 0.0, -drop - 0.015), (x + 0.015, y, -drop))
            for x in np.arange(-L / 2 + 0.3, L / 2, 1.2)
        ]
        parts.append(Part("brackets", *join(*brackets), metal(rng)))
        depth = y
    else:  # a cable tray with cables, on rods from the ceiling
        w = rng.uniform(0.15, 0.4)
        y0 = 0.08
        z = -drop
        tray = join(
            box((-L / 2, y0, z - 0.006), (L / 2, y0 + w, z)),
            box((-L / 2, y0, z), (L / 2, y0 + 0.004, z + 0.06)),
            box((-L / 2, y0 + w - 0.004, z), (L / 2, y0 + w, z + 0.06)),
        )
        rods = [
            cylinder((x, y0 + e, 0.0), (x, y0 + e, z), 0.005, 6)
            for x in np.arange(-L / 2 + 0.3, L / 2, 1.2)
            for e in (0.01, w - 0.01)
        ]
        parts.append(Part("tray", *join(tray, *rods), metal(rng, 0.5, 0.7)))
        for k in range(int(rng.integers(2, 7))):
            r = rng.uniform(0.004, 0.012)
            y = rng.uniform(y0 + 0.02, y0 + w - 0.02)
            parts.append(
                Part(
                    f"cable{k}",
                    *cylinder((-L / 2, y, z + r), (L / 2, y, z + r), r, 8),
                    Look("plastic", _mat_colour(rng, 0.03, 0.5, 0.5), 0.4),
                )
            )
        depth = y0 + w
    return Asset("pipes", parts, "ceiling", {"footprint": (L, depth), "height": drop + 0.1})


BUILDERS = {
    "desk": desk,
    "chair": chair,
    "shelf": shelf,
    "cabinet": cabinet,
    "door": door,
    "whiteboard": whiteboard,
    "pipes": pipes,
    "bench": bench,
}


def build(kind: str, rng, **kw) -> Asset:
    """The asset of ``kind`` (:data:`FURNITURE_KINDS`) from ``rng`` (``length`` for
    ``pipes``), in its frame: floor-standing and wall kinds centred on x = 0 with their back
    on y = -depth/2 (doors, whiteboards: their back on y = 0), pipes against y = 0 under
    z = 0 (the ceiling)."""
    fn = BUILDERS.get(kind)
    if fn is None:
        raise ValueError(f"unknown furniture {kind!r} (one of {', '.join(FURNITURE_KINDS)})")
    return fn(rng, **kw)


def board_stand(rng, top: float) -> Asset:
    """A tripod stand whose clamp holds a board's bottom edge at height ``top``: a pole from
    the floor to the clamp, three legs spreading 0.25-0.35 m (origin on the floor under the
    pole; the clamp's jaw faces +y, the board's front)."""
    top = float(top)
    look = metal(rng, 0.1, 0.5) if rng.random() < 0.5 else painted(rng, 0.02, 0.15)
    r = rng.uniform(0.25, 0.35)
    hub = min(0.45, 0.6 * top)
    a0 = rng.uniform(0, 2 * np.pi / 3)
    legs = [cylinder((0, 0, hub), (r * np.cos(a0 + k * 2.094), r * np.sin(a0 + k * 2.094), 0.011),
                     0.01, 8) for k in range(3)]  # fmt: skip
    pole = cylinder((0, 0, 0.5 * hub), (0, 0, top - 0.01), 0.014, 10)
    clamp = box((-0.04, -0.015, top - 0.04), (0.04, 0.035, top - 0.005))
    parts = [Part("stand", *join(pole, clamp, *legs), look)]
    return Asset("stand", parts, "floor", {"height": top})
