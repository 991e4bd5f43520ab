"""Names that the one name rule allows ('.', '-', '_') survive every place they become a key:
file names, label keys and Mitsuba object keys (Mitsuba reserves '.')."""

import json

from omnistereo.cli import main
from render.scene import scene_key

RIG = {
    "method": "test",
    "cameras": [
        {
            "name": n,
            "position": [x, -0.5, 1.0],
            "axis": [a, 1.0, 0.0],
            "eccentricity": 2.0,
            "perspective_fov_deg": 60.0,
            "image_size": 96,
        }
        for n, x, a in (("cam.left-1", -1.0, 0.5), ("cam_right", 1.0, -0.5))
    ],
}


def test_scene_key_is_injective_and_has_no_dot():
    names = ["a.b", "a-b", "a_b", "a-db", "a.-b", "a-.b", "a--b", "a..b"]
    keys = [scene_key(n) for n in names]
    assert len(set(keys)) == len(names)
    assert all("." not in k for k in keys)


def test_render_with_dotted_camera_and_board_names(tmp_path, capsys):
    (tmp_path / "rig.json").write_text(json.dumps(RIG))
    (tmp_path / "t.toml").write_text(
        '[[board]]\nname = "b.1-x"\nrows = 5\ncols = 6\nsquare = 0.08\n'
        "center = [0.0, 1.0, 1.0]\nnormal = [0.0, -1.0, 0.0]\n"
    )
    out = tmp_path / "r"
    argv = ["render", str(tmp_path / "rig.json"), "--targets", str(tmp_path / "t.toml")]
    assert main([*argv, "--out", str(out), "--spp", "1"]) == 0
    labels = json.loads((out / "labels.json").read_text())
    assert set(labels["observations"]) == {"cam.left-1", "cam_right"}
    for cam in labels["cameras"].values():
        assert (out / cam["image"]).is_file()
    assert list(labels["observations"]["cam.left-1"]) == ["b.1-x"]
    seen = [p for p in labels["observations"]["cam.left-1"]["b.1-x"] if p is not None]
    assert seen, "the board should be in view of the left camera"
