import json
import math
import re

import numpy as np
import pytest

from optimize.design import design
from scenes.errors import InputError
from scenes.rig import load_rig, parse_rig, save_rig
from scenes.room import EXAMPLES, load_room

GOOD = """
[camera]
perspective_fov_deg = 60
image_size = 600

[measurement]
box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }

[placement]
box = { min = [-5.0, -0.5, 2.5], max = [5.0, 0.0, 2.5] }
"""


def write(tmp_path, text):
    p = tmp_path / "room.toml"
    p.write_text(text)
    return p


def test_example_rooms_load():
    from scenes.inputs import read_toml

    rooms = [
        p
        for p in EXAMPLES.glob("*.toml")
        if not {"dataset", "tolerances", "board", "mirror"} & set(read_toml(p))
    ]
    assert {p.name for p in rooms} >= {
        "paper-room.toml",
        "paper-lab.toml",
        "pillared-corridor.toml",
    }
    for p in rooms:  # the dataset specs beside them are read by omnistereo dataset
        load_room(p)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("image_size = 600", "image_size = 600\ncolour = 1", r"\[camera.colour\] unknown key"),
        ("max = [5.0, 2.5, 5.0]", "max = [-6.0, 2.5, 5.0]", "min > max along x"),
        ("box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }", "", "region is empty"),
        ("perspective_fov_deg = 60", "perspective_fov_deg = 180", "less than 180"),
        ("perspective_fov_deg = 60", "perspective_fov_deg = 0", "greater than or equal to 1"),
        ("image_size = 600", "image_size = 600\neccentricity = 1.0", "greater than 1"),
        ("image_size = 600", "image_size = 600\neccentricity = 0.5", "greater than 1"),
        ("image_size = 600", "image_size = 0", "image_size"),
        ("[placement]", "[placemnt]", "unknown key"),
        ("max = [5.0, 2.5, 5.0]", "max = [5.0, 2.5]", "measurement.box.max"),
        ("max = [5.0, 2.5, 5.0]", "max = [5.0, nan, 5.0]", "finite"),
        ("image_size = 600", "image_size = 600\n[[oops", "not valid TOML"),
    ],
)
def test_bad_rooms_get_one_line_errors(tmp_path, old, new, match):
    assert old in GOOD
    with pytest.raises(InputError, match=match) as info:
        load_room(write(tmp_path, GOOD.replace(old, new)))
    assert "\n" not in str(info.value)


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        load_room(tmp_path / "nope.toml")


def test_box_grid_and_corners():
    room = load_room(EXAMPLES / "paper-room.toml")
    g = room.measurement.box.grid(2.5)
    assert g.shape == (5 * 2 * 3, 3)
    assert g.min(axis=0).tolist() == [-5, 0, 0] and g.max(axis=0).tolist() == [5, 2.5, 5]
    flat = room.placement.box.grid(0.5)
    assert np.all(flat[:, 2] == 2.5)
    assert room.measurement.box.corners().shape == (8, 3)


def test_rig_round_trip(tmp_path, paper_room):
    rig = design(paper_room, "bisection")
    path = tmp_path / "rig.json"
    save_rig(rig, path)
    back = load_rig(path)
    assert back.cameras == rig.cameras
    assert back.criterion == rig.criterion
    data = json.loads(path.read_text())
    assert set(data["cameras"][0]) == {
        "name",
        "position",
        "axis",
        "eccentricity",
        "perspective_fov_deg",
        "image_size",
        "phi_max_deg",
        "mirror_rim_radius",
    }
    np.testing.assert_allclose(back.cam2worlds(), rig.cam2worlds())
    cam = back.omni_cameras()[0]
    assert math.degrees(cam.phi_max) == pytest.approx(data["cameras"][0]["phi_max_deg"])
    assert "NaN" not in path.read_text() and "Infinity" not in path.read_text()


CAM = {
    "name": "left",
    "position": [-1, 0, 0],
    "axis": [0, 1, 0],
    "eccentricity": 2.0,
    "perspective_fov_deg": 60,
    "image_size": 600,
}


def rig_dict(**over):
    a = dict(CAM)
    b = dict(CAM, name="right", position=[1, 0, 0])
    b.update(over)
    return {"cameras": [a, b]}


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"position": [-1, 0, 0]}, "coincide"),
        ({"name": "left"}, "unique"),
        ({"eccentricity": 1.0}, "greater than 1"),
        ({"perspective_fov_deg": 180}, "less than 180"),
        ({"axis": [0, 0, 0]}, "non-zero"),
        ({"phi_max_deg": 10.0}, "disagrees"),
        ({"eccentricity": 1.1}, "misses the mirror"),
        ({"lens": "fisheye"}, "unknown key"),
    ],
)
def test_bad_rigs_get_one_line_errors(over, match):
    with pytest.raises(InputError, match=match) as info:
        parse_rig(rig_dict(**over))
    assert "\n" not in str(info.value)


def test_rig_file_errors(tmp_path):
    p = tmp_path / "rig.json"
    p.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_rig(p)
    p.write_text("[]")
    with pytest.raises(InputError, match="JSON object"):
        load_rig(p)


def test_sample_counts_are_bounded_by_memory_with_the_estimate(monkeypatch, paper_room):
    import scenes.room as room_mod

    box = paper_room.measurement.box
    n = int(np.prod([float(k) for k in box.grid_counts(0.5)]))
    assert len(box.grid(0.5)) == n
    monkeypatch.setattr(room_mod, "mem_available", lambda: 4 * room_mod.BYTES_PER_SAMPLE * 100)
    with pytest.raises(
        InputError, match=re.escape(f"about {n:.3g} samples at step 0.5 m (limit 200;")
    ):
        box.grid(0.5)  # 21 x 6 x 11 = 1386 samples > 200 allowed by the memory
    monkeypatch.setattr(room_mod, "mem_available", lambda: None)  # unreadable: the fixed cap
    assert len(box.grid(0.5)) == n


@pytest.mark.parametrize(
    "key,value,match",
    [
        ("perspective_fov_deg", '"60"', "valid number"),
        ("perspective_fov_deg", "true", "valid number"),
        ("image_size", "600.0", "valid integer"),
        ("image_size", "9000", "less than or equal to 8192"),
        ("eccentricity", "1.15", "1/cos"),
    ],
)
def test_camera_numbers_are_strict_and_a_fixed_mirror_is_checked_at_load(
    tmp_path, key, value, match
):
    from scenes.room import load_room

    text = (EXAMPLES / "paper-room.toml").read_text()
    if key == "eccentricity":
        text = text.replace("image_size = 600", f"image_size = 600\n{key} = {value}")
    else:
        text = "\n".join(
            f"{key} = {value}" if line.startswith(f"{key} =") else line
            for line in text.splitlines()
        )
    (tmp_path / "r.toml").write_text(text)
    with pytest.raises(InputError, match=match):
        load_room(tmp_path / "r.toml")
