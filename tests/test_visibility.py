"""One visibility: the render labels, the dataset, evaluate's occlusion check and the coverage
function call the same occluders (:class:`scenes.occlusion.Occluders`) and the same corner rule
(:func:`scenes.occlusion.corner_visibility`), so on one scene with boards hiding each other, a
prop, camera bodies with mirror-holder struts and a room obstacle they agree corner by corner."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from omnistereo import pipeline
from omnistereo.dataset.scene import visibility as dataset_visibility
from optimize import coverage
from render import labels, world
from scenes.occlusion import Occluders, rig_visibility
from scenes.rig import CameraEntry, Rig
from scenes.targets import Checkerboard


def _rig(struts: int = 3) -> Rig:
    """Three cameras in a row along x, looking along +y, each with a body and struts."""
    return Rig(
        method="given",
        cameras=[
            CameraEntry(
                name=name,
                position=(x, 0.0, 1.5),
                axis=(0.0, 1.0, 0.0),
                eccentricity=1.58,
                perspective_fov_deg=60.0,
                image_size=200,
                body=dict(diameter=0.07, struts=struts),
            )
            for name, x in (("a", -1.0), ("b", 0.0), ("c", 1.0))
        ],
    )


@pytest.fixture(scope="module")
def scene():
    rig = _rig()
    boards = [
        # beyond camera a, seen by b and c past a's (and b's) body and struts
        Checkerboard("side", 5, 6, 0.06, (-2.0, 0.12, 1.5), (1.0, 0.0, 0.0)),
        Checkerboard("far", 5, 6, 0.1, (-2.5, 2.5, 1.5), (1.0, -1.0, 0.0)),
        Checkerboard("near", 5, 6, 0.05, (-1.6, 1.6, 1.7), (1.0, -1.0, 0.0)),  # before far
    ]
    ball = world.mesh_prop("ball", trimesh.creation.icosphere(2, 0.12), 1)
    ball.vertices = ball.vertices + np.array([-1.7, 1.9, 1.3])  # in front of far
    box = (np.array([-0.35, 0.75, 1.6]), np.array([-0.25, 0.85, 1.8]))  # c -> near
    occ = Occluders(boards=boards, props=[ball], hardware=rig, boxes=[box])
    return rig, boards, ball, box, occ


def _same(got: dict, want: dict):
    assert got.keys() == want.keys()
    for name, (uv, vis) in want.items():
        np.testing.assert_array_equal(got[name][1], vis, err_msg=name)
        np.testing.assert_array_equal(got[name][0], uv, err_msg=name)  # NaN where unseen


def test_every_kind_of_occluder_hides_corners_here(scene):
    """The scene is a real test: taking away any one kind of occluder shows more corners."""
    rig, boards, _, _, occ = scene
    n = {e: sum(int(v.sum()) for _, v in d.values()) for e, d in rig_visibility(rig, occ).items()}
    total = sum(n.values())
    assert all(0 < k < 3 * 30 for k in n.values())  # each camera sees some corners, not all
    for less in (
        dict(props=[]),
        dict(hardware=None),
        dict(hardware=_rig(struts=0)),  # the same bodies without their struts
        dict(boxes=[]),
    ):
        more = rig_visibility(rig, dataclasses.replace(occ, **less))
        assert sum(int(v.sum()) for d in more.values() for _, v in d.values()) > total, less
    alone = sum(
        int(rig_visibility(rig, dataclasses.replace(occ, boards=[b]))[e.name][b.name][1].sum())
        for e in rig.cameras
        for b in boards
    )
    assert alone > total  # the boards hide each other too


def test_labels_dataset_pipeline_and_coverage_agree_corner_by_corner(scene):
    rig, boards, ball, box, occ = scene
    truth = rig_visibility(rig, occ)
    # the dataset: boards, props (the obstacle as the renderer's box prop) and bodies
    dataset = dataset_visibility(rig, boards, [ball, world.box_prop("box", *box, 2)])
    P = np.vstack([b.corners_world() for b in boards])
    in_view, blocked = coverage.visibility(rig, P, occ)
    seen = coverage.error_field(rig, P, occ).seen
    np.testing.assert_array_equal(seen, in_view & ~blocked)
    for i, e in enumerate(rig.cameras):
        _same(labels.corner_visibility(e, boards, occ), truth[e.name])  # the render labels
        _same(dataset[e.name], truth[e.name])
        # coverage: points, not corners (no facing side): every corner here faces every camera
        facing = np.concatenate(
            [(np.asarray(e.position) - b.corners_world()) @ b.frame()[2] > 0 for b in boards]
        )
        assert facing.all()
        want = np.concatenate([truth[e.name][b.name][1] for b in boards])
        np.testing.assert_array_equal(seen[i], want, err_msg=e.name)
    # evaluate renders boards only: its truth is the labels' observations (the boards hiding
    # each other), and the boards it renders alone are those whose corners another board hides
    # from some camera
    obs = labels.observations(rig, boards)
    hidden_by_boards = set()
    for e in rig.cameras:
        joint = labels.corner_visibility(e, boards)
        for b in boards:
            vis = joint[b.name][1]
            assert [p is not None for p in obs[e.name][b.name]] == vis.tolist()
            if (labels.corner_visibility(e, [b])[b.name][1] & ~vis).any():
                hidden_by_boards.add(b.name)
    assert hidden_by_boards == {"far"}
    assert pipeline.occluded_boards(rig, boards) == ["far"]
