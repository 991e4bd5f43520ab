"""One calibration fit per distinct input, shared between the commands of a test (or a test
module): ``calibrate``, ``calibrate --report``/``--twin`` and ``calibrate-rig`` each call
:func:`calibrate.intrinsics.calibrate`; given the same pixels and arguments they get the fit
already made (a deep copy; the fit is deterministic: its threads do independent items)."""

from __future__ import annotations

import copy
import hashlib
import inspect

import numpy as np


def share_calibrations(monkeypatch, done: dict | None = None) -> list:
    """Patch the calibrate function the commands call; ``done`` (key -> Calibration) may be
    kept across tests. Returns the list of the calls that reused a fit."""
    import calibrate.intrinsics as ci
    import calibrate.stereo as cs

    real = getattr(ci.calibrate, "__wrapped__", ci.calibrate)
    sig = inspect.signature(real)
    done = {} if done is None else done
    hits: list = []

    def shared(images, *args, **kw):
        pix = tuple(hashlib.sha256(np.ascontiguousarray(im).tobytes()).hexdigest() for im in images)
        call = sig.bind(images, *args, **kw)
        call.apply_defaults()
        key = (pix, repr({k: v for k, v in call.arguments.items() if k != "images"}))
        if key in done:
            hits.append(key)
        else:
            done[key] = real(images, *args, **kw)
        return copy.deepcopy(done[key])

    shared.__wrapped__ = real
    monkeypatch.setattr(ci, "calibrate", shared)
    monkeypatch.setattr(cs, "calibrate", shared)
    return hits
