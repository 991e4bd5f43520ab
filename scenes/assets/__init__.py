"""Procedural scene content as plain geometry and material descriptions: furniture, clutter
and people for furnished rooms, made by the project (no downloads, no renderer imports).

Every builder takes a ``numpy.random.Generator`` and returns an :class:`Asset`: triangle
meshes in metres in the asset's own frame (origin on the floor at the middle of its
footprint, +z up, +y its front, which faces the room), each part with a :class:`Look` (what
it is made of). The same generator state gives the same bytes.

=============== ==================================================================
``desk``        a desk (wood or laminate top, metal legs) with clutter on it:
                monitor(s) with a screen, keyboard, books, papers, mug, laptop, box
``chair``       an office chair (five-star base, post, seat, back)
``shelf``       an open shelf unit with books and boxes
``cabinet``     a metal or wooden cabinet with doors or drawers and handles
``door``        a door leaf in its frame, on a wall
``whiteboard``  a whiteboard in an aluminium frame with a pen tray, on a wall
``pipes``       pipes or a cable tray with cables along a wall below the ceiling
``bench``       a lab bench with instrument boxes (dark fronts, knobs)
=============== ==================================================================

:func:`person` builds the articulated human proxy (:mod:`scenes.assets.person`),
:func:`board_stand` a tripod stand that holds a board by its bottom edge.
"""

from scenes.assets.core import LOOK_KINDS, Asset, Look, Part
from scenes.assets.furniture import FURNITURE_KINDS, WALL_KINDS, board_stand, build
from scenes.assets.person import person

__all__ = [
    "FURNITURE_KINDS",
    "LOOK_KINDS",
    "WALL_KINDS",
    "Asset",
    "Look",
    "Part",
    "board_stand",
    "build",
    "person",
]
