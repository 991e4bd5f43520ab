"""``omnistereo unwarp SOURCE IMAGE... --to equirect|cube|rectified --out DIR``: exact
panoramas of omni-images through the camera of a rig or calibration JSON."""

from __future__ import annotations

from pathlib import Path

from omnistereo.commands import add

VIEWS = ("equirect", "cube", "rectified")
FRAMES = ("axis", "world")
MAX_PANO_SIDE = 8192


def add_parser(sub) -> None:
    x = add(sub, "unwarp")
    x.add_argument("source", type=Path, help="rig JSON or CALIB.json (the camera model)")
    x.add_argument(
        "images", type=Path, nargs="+", help="omni-images (rectified: one per camera, in order)"
    )
    x.add_argument("--to", choices=VIEWS, default="equirect", help="the view to write")
    x.add_argument("--camera", help="the camera of SOURCE that took the image (default: first)")
    x.add_argument(
        "--pair",
        help="rectified: the two cameras, 'a,b' (default: the rig's first two)",
    )
    x.add_argument(
        "--frame",
        choices=FRAMES,
        default="axis",
        help="equirect/cube: zenith on the optical axis, or world up (needs a rig pose)",
    )
    x.add_argument(
        "--width", type=int, default=2048, help="equirect width, px (height = width / 2)"
    )
    x.add_argument("--size", type=int, default=512, help="cube face side, px")
    x.add_argument("--out", type=Path, required=True, help="output folder")
    x.set_defaults(func=run)


def _read(path: Path, cam):
    import cv2
    import numpy as np

    from scenes.errors import InputError

    if not path.is_file():
        raise InputError(f"{path}: no such image file")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{path}: not an image OpenCV can read")
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    if (img.shape[1], img.shape[0]) != tuple(cam.size):
        raise InputError(
            f"{path}: image is {img.shape[1]}x{img.shape[0]}, the camera's is "
            f"{cam.size[0]}x{cam.size[1]}"
        )
    return np.ascontiguousarray(img)


def _pick(cams, name):
    from scenes.errors import InputError

    if name is None:
        return cams[0]
    for c in cams:
        if c[0] == name:
            return c
    raise InputError(f"no camera named {name!r} (cameras: {', '.join(c[0] for c in cams)})")


def run(args) -> int:
    import numpy as np

    from scenes import panorama as pano
    from scenes.errors import InputError
    from scenes.exports import load_cameras
    from scenes.outputs import atomic_dir, check_output, encode_png, write_bytes, write_json

    for flag, v, hi in (("--width", args.width, MAX_PANO_SIDE), ("--size", args.size, 4096)):
        if not 8 <= v <= hi or (flag == "--width" and v % 2):
            raise InputError(f"{flag} must be {'an even number ' if flag == '--width' else ''}"
                             f"in [8, {hi}], got {v}")  # fmt: skip
    check_output(args.out, kind="unwarp", inputs=(args.source, *args.images))
    cams = load_cameras(args.source)
    files: dict[str, bytes] = {}
    W, H = args.width, args.width // 2
    info: dict = {"kind": "unwarp", "view": args.to, "convention": "scenes/panorama.py"}
    if args.to == "rectified":
        names = args.pair.split(",") if args.pair else [c[0] for c in cams[:2]]
        if len(names) != 2 or len(cams) < 2:
            raise InputError("rectified needs a rig with two cameras (--pair a,b)")
        pair = [_pick(cams, n) for n in names]
        if len(args.images) != 2:
            raise InputError("rectified takes two images, one per camera of the pair")
        R = pano.rectified_pano2world(pair[0][2][:3, 3], pair[1][2][:3, 3])
        info.update(
            pano2world=R.tolist(),
            baseline_m=float(np.linalg.norm(pair[1][2][:3, 3] - pair[0][2][:3, 3])),
            cameras=names,
            width=W,
            height=H,
        )
        for (name, cam, T), path in zip(pair, args.images, strict=True):
            img = _read(path, cam)
            uv, ok = pano.equirect_map(cam, W, H, T[:3, :3].T @ R)
            files[f"{name}_rectified.png"] = encode_png(pano.remap(img, uv, ok), rgb=False)
            files[f"{name}_rectified_valid.png"] = encode_png(
                np.where(ok, 255, 0).astype(np.uint8), rgb=False
            )
    else:
        name, cam, T = _pick(cams, args.camera)
        if args.frame == "world" and np.allclose(T, np.eye(4)) and len(cams) == 1:
            raise InputError("--frame world needs a posed camera (a rig JSON)")
        R = pano.axis_up() if args.frame == "axis" else pano.world_up(T)
        info.update(camera=name, frame=args.frame, pano2cam=R.tolist())
        stems = [p.stem for p in args.images]
        if len(set(stems)) != len(stems):
            raise InputError("two images share a file name stem (their panoramas would collide)")
        for path in args.images:
            img = _read(path, cam)  # BGR as read: written back unchanged (rgb=False)
            stem = path.stem
            if args.to == "equirect":
                uv, ok = pano.equirect_map(cam, W, H, R)
                views = {f"{stem}_equirect": (uv, ok)}
                info.update(width=W, height=H)
            else:
                views = {f"{stem}_{k}": v for k, v in pano.cube_maps(cam, args.size, R).items()}
                info.update(size=args.size, faces=[f[0] for f in pano.CUBE_FACES])
            for key, (uv, ok) in views.items():
                files[f"{key}.png"] = encode_png(pano.remap(img, uv, ok), rgb=False)
                files[f"{key}_valid.png"] = encode_png(
                    np.where(ok, 255, 0).astype(np.uint8), rgb=False
                )
    with atomic_dir(args.out, kind="unwarp") as tmp:
        for fn, data in files.items():
            write_bytes(tmp / fn, data)
        write_json(tmp / "unwarp.json", {**info, "files": sorted(files)})
    print(f"wrote {args.out} ({len(files)} files)")
    return 0
