"""``vehrecon info``: what a KITTI-layout root or calibration file holds."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES
from vehrecon_jax.data.kitti import KittiDataset, read_calib, read_disparity_png, read_image
from vehrecon_jax.errors import InputError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "info",
        help=SUMMARIES["info"],
        description="Print the frames of a KITTI-layout root with the files each has, each one "
        "read and checked (calibration parsed, image sizes compared, label rows parsed, "
        "Velodyne and disparity files read), or the stereo rig of a calibration file. With "
        "--assets, the model assets shipped in the package and their licence terms. Exits 2 "
        "when a file it lists cannot be read.",
    )
    parser.add_argument(
        "path", type=Path, nargs="?", help="a KITTI root (DIR or DIR/training) or a calib .txt"
    )
    parser.add_argument(
        "--assets",
        action="store_true",
        help="list the shipped model assets with their terms (MIT or non-commercial) and data "
        "cards",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.assets:
        _print_assets()
        if args.path is None:
            return 0
    if args.path is None:
        raise InputError(None, "give a KITTI root or a calibration file (or --assets)")
    if args.path.is_file():
        rig = read_calib(args.path).rig
        print(f"{args.path}")
        print(f"  focal      {rig.fx:.4f} px (fy {rig.fy:.4f})")
        print(f"  principal  ({rig.cx:.4f}, {rig.cy:.4f}) px")
        print(f"  baseline   {rig.baseline:.5f} m")
        print(f"  cam0 -> C  {tuple(round(float(v), 5) for v in rig.offset)} m")
        return 0
    if not args.path.exists():
        raise InputError(args.path, "no such file or folder")
    dataset = KittiDataset(args.path)
    ids = dataset.frame_ids()
    print(f"{dataset.root}: {len(ids)} frames")
    n_bad = 0
    for frame in dataset.frames(ids):
        found, problems = inspect_frame(frame)
        print(f"  {frame.id}: " + "; ".join(found))
        for problem in problems:
            print(f"    problem: {problem}")
        n_bad += bool(problems)
    if n_bad:
        print(
            f"error: {n_bad} of {len(ids)} frames have files that cannot be read", file=sys.stderr
        )
        return 2
    return 0


def inspect_frame(frame) -> tuple[list[str], list[str]]:
    """What a frame holds, each file read: ``(found, problems)`` as printable lines."""
    found, problems = [], []

    def attempt(name, read):
        try:
            found.append(read())
        except (InputError, OSError, ValueError) as exc:
            problems.append(f"{name}: {exc}")

    left = read_image(frame.left_path)
    found.append(f"left {left.shape[1]}x{left.shape[0]}")
    if frame.has_right:

        def right():
            image = read_image(frame.right_path)
            if image.shape[:2] != left.shape[:2]:
                raise InputError(
                    frame.right_path,
                    f"right image is {image.shape[1]}x{image.shape[0]}, left "
                    f"{left.shape[1]}x{left.shape[0]}",
                )
            return "right"

        attempt("right", right)
    if frame.calib_path.is_file():

        def calib():
            rig = read_calib(frame.calib_path).rig
            return f"calib f {rig.fx:.1f} px, baseline {rig.baseline:.3f} m"

        attempt("calib", calib)
    if frame.has_labels:

        def labels():
            rows = frame.load_labels()
            cars = sum(label.type in ("Car", "Van", "Truck") for label in rows)
            return f"labels {len(rows)} rows ({cars} Car/Van/Truck)"

        attempt("labels", labels)
    if frame.has_velodyne:
        attempt("velodyne", lambda: f"velodyne {len(frame.load_velodyne())} points")
    for folder in DISPARITY_FOLDERS:
        path = frame.path(folder, ".png")
        if path.is_file():

            def disparity(path=path, folder=folder):
                values = read_disparity_png(path)
                if values.shape[:2] != left.shape[:2]:
                    raise InputError(
                        path, f"{values.shape[1]}x{values.shape[0]}, not the image size"
                    )
                return f"{folder} ({100.0 * float((values > 0).mean()):.0f} % valid)"

            attempt(folder, disparity)
    return found, problems


#: Disparity folders of the KITTI stereo layouts (ground truth and precomputed).
DISPARITY_FOLDERS = ("disp_occ_0", "disp_noc_0", "ref_disparity_engelmann")


def _print_assets() -> None:
    from importlib import resources

    from vehrecon_jax.asset_terms import MIT, terms_of

    folder = resources.files("vehrecon_jax") / "assets"
    print("shipped model assets (vehrecon_jax/assets; NOTICE and data_cards/ say more):")
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".report.json") or entry.name.startswith((".", "_")):
            continue
        terms = terms_of(entry.name)
        label = "MIT" if terms.terms == MIT else "NON-COMMERCIAL research use only"
        print(f"  {entry.name:28s} {label:34s} {terms.what} (data_cards/{terms.data_card})")
