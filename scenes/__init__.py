"""The world model of omnistereo: camera, rig, room, targets, Mitsuba scene builders.

Every other stage imports from here; this package imports none of them.
"""

from scenes.camera import OmniCamera, eccentricity_for_view, phi_from_tau, resolution
from scenes.errors import InputError

__all__ = ["InputError", "OmniCamera", "eccentricity_for_view", "phi_from_tau", "resolution"]
