"""``vehrecon info``: what a KITTI-layout root or calibration file holds."""

from __future__ import annotations

import argparse
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES
from vehrecon_jax.data.kitti import KittiDataset, read_calib


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "info",
        help=SUMMARIES["info"],
        description="Print the frames of a KITTI-layout root (with the files each has) or the "
        "stereo rig of a calibration file.",
    )
    parser.add_argument(
        "path", type=Path, help="a KITTI root (DIR or DIR/training) or a calib .txt"
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.path.is_file():
        rig = read_calib(args.path).rig
        print(f"{args.path}")
        print(f"  focal      {rig.fx:.4f} px (fy {rig.fy:.4f})")
        print(f"  principal  ({rig.cx:.4f}, {rig.cy:.4f}) px")
        print(f"  baseline   {rig.baseline:.5f} m")
        print(f"  cam0 -> C  {tuple(round(float(v), 5) for v in rig.offset)} m")
        return 0
    dataset = KittiDataset(args.path)
    ids = dataset.frame_ids()
    print(f"{dataset.root}: {len(ids)} frames")
    for frame in dataset.frames(ids):
        has = [
            name
            for name, ok in (
                ("right", frame.has_right),
                ("calib", frame.calib_path.is_file()),
                ("labels", frame.has_labels),
                ("velodyne", frame.has_velodyne),
            )
            if ok
        ]
        print(f"  {frame.id}: left " + " ".join(has))
    return 0
