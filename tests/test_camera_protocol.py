"""The camera package's contract: every camera of the model offers the one protocol, and the
examples in each module's "Convention" block run as written."""

from __future__ import annotations

import doctest
import importlib

import numpy as np
import pytest

from scenes.camera import AssemblyErrors, BuiltCamera, CameraModel, MeiCamera, OmniCamera


def _cameras():
    omni = OmniCamera.from_fov(1.6, 60.0, 64)
    built = BuiltCamera(omni, AssemblyErrors(pinhole_offset_mm=(0.2, 0.0, 0.1)))
    return {"omni": omni, "mei": omni.as_mei(), "built": built}


@pytest.mark.parametrize("name", ["omni", "mei", "built"])
def test_every_camera_offers_the_protocol(name):
    cam = _cameras()[name]
    assert isinstance(cam, CameraModel)
    P = np.array([[0.3, -0.2, 1.0], [0.0, 0.5, 0.2]])
    uv, ok = cam.project(P)
    assert uv.shape == (2, 2) and ok.all()
    back = cam.unproject(uv)
    rays = back[-2]
    assert back[-1].all() and rays.shape == (2, 3)
    assert cam.project_jacobian(P).shape == (2, 2, 3)
    assert cam.valid_mask().shape == cam.size[::-1]
    assert cam.in_view(P).all()


def test_a_camera_without_the_methods_is_not_one():
    assert not isinstance(object(), CameraModel)
    assert isinstance(
        MeiCamera(xi=0.9, fx=50, fy=50, cx=31.5, cy=31.5, width=64, height=64), CameraModel
    )


@pytest.mark.parametrize("module", ["frames", "mei", "hyperbolic", "built"])
def test_convention_examples_run(module):
    mod = importlib.import_module(f"scenes.camera.{module}")
    result = doctest.testmod(mod, verbose=False)
    assert result.attempted > 0 and result.failed == 0
