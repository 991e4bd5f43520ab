"""The calibrate command's hostile inputs (issue 18): each refused with exit 2 and one line on
stderr, before any heavy work, nothing written."""

import struct
import zlib

import cv2
import numpy as np
import pytest

from calibrate.images import MAX_PIXELS, image_size, read_images
from scenes.errors import InputError


def _png_header_only(path, w, h):
    """A PNG that declares w x h pixels and holds none: decoding it would allocate, reading
    its header does not."""

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))


@pytest.fixture
def views(tmp_path):
    rng = np.random.default_rng(3)
    paths = []
    for k in range(3):
        p = tmp_path / f"v{k}.png"
        cv2.imwrite(str(p), (rng.random((120, 160)) * 255).astype(np.uint8))
        paths.append(p)
    return paths


def _run(argv, tmp_path, capfd):
    from omnistereo.cli import main

    out = tmp_path / "calib.json"
    rc = main(["calibrate", *map(str, argv), "--out", str(out)])
    err = capfd.readouterr().err
    return rc, err, out


@pytest.mark.parametrize(
    "case",
    ["tiny", "huge-board", "tiny-square", "same-image", "big-pngs", "missing", "truncated-png",
     "truncated-jpg", "not-an-image", "centre-outside"],
)  # fmt: skip
def test_calibrate_refuses_bad_input_with_one_line(case, views, tmp_path, capfd):
    board = ["--board", "6x8", "--square", "0.042"]
    a, b, c = views
    if case == "tiny":
        cv2.imwrite(str(tmp_path / "t.png"), np.zeros((2, 2), np.uint8))
        argv = [tmp_path / "t.png", b, c, *board]
    elif case == "huge-board":
        argv = [a, b, c, "--board", "100000x100000", "--square", "0.042"]
    elif case == "tiny-square":
        argv = [a, b, c, "--board", "6x8", "--square", "1e-300"]
    elif case == "same-image":
        argv = [a, a, a, a, *board]
    elif case == "big-pngs":
        big = [tmp_path / f"big{k}.png" for k in range(3)]
        for k, p in enumerate(big):
            _png_header_only(p, 20000, 20000 + k)
        argv = [*big, *board]
    elif case == "missing":
        argv = [tmp_path / "nope.png", b, c, *board]
    elif case == "truncated-png":
        data = a.read_bytes()
        (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
        argv = [tmp_path / "cut.png", b, c, *board]
    elif case == "truncated-jpg":
        _ok, enc = cv2.imencode(".jpg", cv2.imread(str(a)))
        (tmp_path / "cut.jpg").write_bytes(enc.tobytes()[: len(enc) // 2])
        argv = [tmp_path / "cut.jpg", b, c, *board]
    elif case == "not-an-image":
        (tmp_path / "x.png").write_bytes(b"hello")
        argv = [tmp_path / "x.png", b, c, *board]
    else:
        argv = [a, b, c, *board, "--center", "5000,3"]
    rc, err, out = _run(argv, tmp_path, capfd)
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("omnistereo: error:"), err
    assert not out.exists()


def test_image_sizes_come_from_the_header(tmp_path):
    """PNG, JPEG and BMP sizes read without decoding agree with OpenCV's decode."""
    img = (np.random.default_rng(1).random((37, 53)) * 255).astype(np.uint8)
    for ext in (".png", ".jpg", ".bmp"):
        ok, enc = cv2.imencode(ext, img)
        assert ok
        assert image_size(enc.tobytes(), ext) == (53, 37)
    with pytest.raises(InputError, match="truncated"):
        ok, enc = cv2.imencode(".png", img)
        image_size(enc.tobytes()[:-20], "x.png")


def test_header_limit_is_checked_before_any_decode(tmp_path, monkeypatch):
    """A 20000 x 20000 PNG is refused from its header: cv2.imdecode is never called."""
    p = tmp_path / "big.png"
    _png_header_only(p, 20000, 20000)
    assert 20000 * 20000 > MAX_PIXELS
    called = []
    monkeypatch.setattr(cv2, "imdecode", lambda *a, **k: called.append(a))
    with pytest.raises(InputError, match="pixels"):
        read_images([p])
    assert not called


def test_repeated_image_files_are_read_one_file_twice_refused(views, tmp_path):
    """Two files of the same bytes are read (the calibration uses the view once, see
    tests/test_calibrate_real.py); one file named twice is refused."""
    from calibrate.images import read_images

    a, b, _c = views
    twin = tmp_path / "twin.png"
    twin.write_bytes(a.read_bytes())
    imgs = read_images([a, b, twin])
    assert len(imgs) == 3 and np.array_equal(imgs[0], imgs[2])
    with pytest.raises(InputError, match="given twice"):
        read_images([a, b, a])


def test_too_few_different_images_refused():
    from calibrate.intrinsics import calibrate

    img = (np.random.default_rng(2).random((64, 64)) * 255).astype(np.uint8)
    with pytest.raises(InputError, match="different images"):
        calibrate([img, img.copy(), img + 1], 6, 8, 0.04, names=["a", "b", "c"])
