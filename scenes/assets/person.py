"""An articulated human proxy: head, neck, torso, pelvis, upper and lower arms, hands, thighs,
shins and shoes as rounded meshes with plausible proportions (ratios of the stature, after
standard anthropometric tables), in clothing colours; the arms posed by two-bone inverse
kinematics so that the hands hold given grip points (a calibration board at its edges) or
hang at the sides.

Frame: origin on the floor between the feet, +y the way the person faces, +z up.
"""

from __future__ import annotations

import numpy as np

from scenes.assets.core import Asset, Look, Part, box, capsule, grey_colour, join, sphere

#: joint heights and lengths as fractions of the stature
PROPORTIONS = {
    "knee": 0.285,
    "hip": 0.53,
    "waist": 0.62,
    "shoulder": 0.815,
    "neck": 0.87,
    "head": 0.935,
    "shoulder_half": 0.112,
    "hip_half": 0.055,
    "upper_arm": 0.186,
    "forearm": 0.15,
}
#: how far a hand wraps onto a board's front face, metres (fingers)
FINGER_REACH = 0.035


def kneel_drop(height: float) -> float:
    """How much lower the hips (and all above them) are on one knee, metres."""
    return (PROPORTIONS["hip"] - PROPORTIONS["knee"]) * height


def shoulders(height: float, kneel: bool = False) -> np.ndarray:
    """(2, 3) left and right shoulder joints of a person of ``height`` (their frame),
    standing or on one knee."""
    P = PROPORTIONS
    z = P["shoulder"] * height - (kneel_drop(height) if kneel else 0.0)
    w = P["shoulder_half"] * height
    return np.array([[-w, 0.0, z], [w, 0.0, z]])


def arm_reach(height: float) -> float:
    """Shoulder to wrist with the arm straight, metres."""
    return (PROPORTIONS["upper_arm"] + PROPORTIONS["forearm"]) * height


def _elbow(S, W, a: float, b: float, pole) -> np.ndarray | None:
    """Two-bone IK: the elbow for shoulder ``S``, wrist ``W``, bone lengths ``a``, ``b``,
    bent toward ``pole``; None when ``W`` is out of reach."""
    d = W - S
    D = float(np.linalg.norm(d))
    if D > 0.985 * (a + b) or D < abs(a - b) + 1e-3:
        return None
    u = d / D
    cos_a = (a * a + D * D - b * b) / (2 * a * D)
    p = np.asarray(pole, dtype=float) - np.dot(pole, u) * u
    if np.linalg.norm(p) < 1e-6:
        p = np.cross(u, [0.0, 0.0, 1.0])
    p /= np.linalg.norm(p)
    return S + a * (cos_a * u + np.sqrt(max(1 - cos_a * cos_a, 0.0)) * p)


def _clothes(rng) -> dict:
    tone = rng.uniform(0.25, 0.75)  # linear skin albedo, light to dark
    skin = (tone, 0.72 * tone, 0.58 * tone)
    shirt = grey_colour(rng, 0.04, 0.7, 0.35)
    trousers = grey_colour(rng, 0.02, 0.3, 0.3, hue=rng.uniform(3.5, 4.5))
    hair = grey_colour(rng, 0.01, 0.25, 0.3, hue=0.5)
    seed = int(rng.integers(2**31))
    return {
        "skin": Look("skin", skin, 0.45),
        "shirt": Look("fabric", shirt, 0.9, "fabric", seed, 0.12),
        "trousers": Look("fabric", trousers, 0.9, "fabric", seed + 1, 0.12),
        "shoes": Look("plastic", grey_colour(rng, 0.01, 0.08, 0.2), 0.35),
        "hair": Look("fabric", hair, 0.8),
    }


def person(rng, height: float | None = None, grips=None, kneel: bool = False) -> Asset | None:
    """A person of ``height`` metres (None: 1.55-1.95 m from ``rng``), standing or (``kneel``)
    on the right knee, the left foot forward (to hold a board low).

    ``grips``: None (arms hanging) or two ``(point, edge, outward, normal)`` in the person's
    frame, left hand first: the point on a board's edge to hold, the edge's direction, the
    board's in-plane direction out of the edge, and the board's normal (its front, toward the
    cameras). Each hand straddles the edge, its fingers :data:`FINGER_REACH` onto the front,
    the wrist behind the board. None when a grip is out of reach."""
    P = PROPORTIONS
    H = float(rng.uniform(1.55, 1.95)) if height is None else float(height)
    look = _clothes(rng)
    build = rng.uniform(0.9, 1.15)  # girth
    S = shoulders(H, kneel)
    drop = kneel_drop(H) if kneel else 0.0
    parts = []
    # legs, pelvis, torso, neck, head
    knee, hip = P["knee"] * H, P["hip"] * H - drop
    legs, shoes = [], []
    for s in (-1, 1):
        x = s * P["hip_half"] * H * 1.25
        if not kneel:
            legs.append(capsule((x, 0.0, hip), (x, 0.01, knee), 0.07 * build, (1.0, 1.0)))
            legs.append(capsule((x, 0.01, knee), (x * 1.05, 0.0, 0.09), 0.052 * build))
            shoes.append(box((x - 0.05, -0.06, 0.0), (x + 0.05, 0.2, 0.08)))
        elif s < 0:  # the left foot forward: thigh ahead, shin down
            k = (x, (P["hip"] - P["knee"]) * H, knee)
            legs.append(capsule((x, 0.0, hip), k, 0.07 * build))
            legs.append(capsule(k, (x, k[1], 0.09), 0.052 * build))
            shoes.append(box((x - 0.05, k[1] - 0.06, 0.0), (x + 0.05, k[1] + 0.2, 0.08)))
        else:  # the right knee on the floor: thigh down, shin back along the floor
            k = (x, -0.02, 0.06)
            back = -(knee - 0.09)
            legs.append(capsule((x, 0.0, hip), k, 0.07 * build))
            legs.append(capsule(k, (x, back, 0.055), 0.052 * build))
            shoes.append(box((x - 0.05, back - 0.2, 0.0), (x + 0.05, back + 0.02, 0.08)))
    pelvis = capsule(
        (-P["hip_half"] * H, 0, hip + 0.03),
        (P["hip_half"] * H, 0, hip + 0.03),
        0.11 * build,
        (1.0, 0.85),
    )
    parts.append(Part("legs", *join(*legs, pelvis), look["trousers"], smooth=True))
    parts.append(Part("shoes", *join(*shoes), look["shoes"]))
    torso = capsule(
        (0, 0, P["waist"] * H - 0.04),
        (0, 0, S[0, 2] - 0.06),
        0.17 * build,
        (1.0, 0.62),
        x_axis=(1.0, 0.0, 0.0),
    )
    yoke = capsule(
        S[0] + np.array([0.03, 0, -0.02]), S[1] + np.array([-0.03, 0, -0.02]), 0.065 * build
    )
    parts.append(Part("torso", *join(torso, yoke), look["shirt"], smooth=True))
    head_z = P["head"] * H - drop
    r_head = 0.058 * H
    neck = capsule((0, 0, S[0, 2] - 0.02), (0, 0.01, P["neck"] * H - drop + 0.02), 0.05)
    head = sphere((0, 0.01, head_z), r_head, (0.82, 0.95, 1.08))
    parts.append(Part("head", *join(neck, head), look["skin"], smooth=True))
    hair = sphere((0, -0.012, head_z + 0.015), r_head * 1.04, (0.84, 0.96, 1.04))
    parts.append(Part("hair", *hair, look["hair"], smooth=True))
    # arms
    a, b = P["upper_arm"] * H, P["forearm"] * H
    sleeves, skin = [], []
    for k, s in enumerate((-1, 1)):
        Sk = S[k]
        if grips is None:
            W = Sk + np.array([s * 0.06, 0.03, -(a + b) * 0.97])
            pole = np.array([s * 0.2, -1.0, 0.0])
            E = _elbow(Sk, W, a, b, pole)
            hand = capsule(
                W + np.array([0, 0.01, -0.02]),
                W + np.array([0, 0.02, -0.11]),
                0.03,
                (0.6, 1.0),
                x_axis=(1.0, 0.0, 0.0),
            )
        else:
            g, e, o, n = (np.asarray(x, dtype=float) for x in grips[k])
            W = g + 0.055 * o - 0.035 * n
            pole = np.array([s * 0.7, -0.3, -1.0])
            E = _elbow(Sk, W, a, b, pole)
            palm = capsule(
                g + 0.012 * o - 0.035 * e, g + 0.012 * o + 0.035 * e, 0.026, (1.0, 0.55), x_axis=o
            )
            tip = g - (FINGER_REACH - 0.012) * o + 0.011 * n
            fingers = capsule(tip - 0.03 * e, tip + 0.03 * e, 0.012)
            back = capsule(W, g + 0.02 * o - 0.012 * n, 0.028, (1.0, 0.6), x_axis=e)
            hand = join(palm, fingers, back)
        if E is None:
            return None
        sleeves.append(capsule(Sk, E, 0.047 * build))
        sleeves.append(capsule(E, W + 0.3 * (E - W) / np.linalg.norm(E - W), 0.041 * build))
        skin.append(capsule(E + 0.7 * (W - E), W, 0.032))
        skin.append(hand)
    parts.append(Part("sleeves", *join(*sleeves), look["shirt"], smooth=True))
    parts.append(Part("hands", *join(*skin), look["skin"], smooth=True))
    return Asset("person", parts, "floor", {"height": H, "kneel": bool(kneel)})
