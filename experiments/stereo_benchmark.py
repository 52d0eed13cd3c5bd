"""Regenerates the "Stereo" section's numbers of docs/benchmarks.md and the figures in docs/stereo/.

    .venv/bin/python experiments/stereo_benchmark.py [--shared ../shared] [--out docs/stereo]

Measures, on the machine it runs on:
- disparity D1 / density / time per frame of SGBM (tuned defaults and OpenCV-sample settings) and
  ELAS (if pyelas is installed) on KITTI 2015 000046 and on skimage's Middlebury Motorcycle; the
  Engelmann et al. precomputed map on 000046 for reference;
- the ground plane of 000046 against ``planes/`` and of stereo_rcnn_demo against a RANSAC plane
  fitted to the Velodyne scan's ground;
- the stereo detector on both frames (IoU with ``ref_detection``; detections on the demo);
- figures: disparity maps, free-space bird's-eye view, detection overlays.
Writes ``<out>/stereo_benchmark.json`` with every figure above.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vehrecon_jax.config import SceneConfig, StereoConfig  # noqa: E402
from vehrecon_jax.data.kitti import (  # noqa: E402
    read_calib,
    read_disparity_png,
    read_labels,
    read_stereo_pair,
    read_velodyne,
    write_image,
)
from vehrecon_jax.detect.detection import box_iou  # noqa: E402
from vehrecon_jax.detect.overlay import detections_overlay  # noqa: E402
from vehrecon_jax.detect.stereo_detector import detect_vehicles  # noqa: E402
from vehrecon_jax.geometry.ground import GroundPlane  # noqa: E402
from vehrecon_jax.stereo.disparity import compute_disparity, elas_available  # noqa: E402
from vehrecon_jax.stereo.disparity_metrics import d1_error  # noqa: E402
from vehrecon_jax.stereo.ground_plane import (  # noqa: E402
    OBJECT,
    fit_plane_ransac,
    plane_difference,
)
from vehrecon_jax.stereo.scene_layout import scene_layout_from_disparity  # noqa: E402

#: OpenCV's stereo_match sample settings, the "raw SGBM" baseline.
OPENCV_SAMPLE = {"pre_filter_cap": 63, "uniqueness_ratio": 10, "speckle_window_size": 100}


def timed_disparity(left, right, config: StereoConfig, repeats: int = 5):
    """Median wall-clock and CPU seconds (all threads of this process) per frame. The CPU time
    is the figure to compare across runs on a shared machine, where wall-clock time depends on
    what else runs."""
    compute_disparity(left, right, config)  # warm-up (allocations, ELAS tables)
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        disparity = compute_disparity(left, right, config)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return disparity, float(np.median(wall)), float(np.median(cpu))


def disparity_rows(name, left, right, truth, base: StereoConfig, extra_rows=()):
    rows, maps = [], {}
    variants = [
        ("sgbm (defaults)", base),
        ("sgbm (OpenCV sample)", dataclasses.replace(base, **OPENCV_SAMPLE)),
    ]
    if elas_available():
        variants.append(("elas", dataclasses.replace(base, matcher="elas")))
    for label, config in variants:
        disparity, seconds, cpu_seconds = timed_disparity(left, right, config)
        score = d1_error(disparity, truth)
        row = {"frame": name, "method": label, "seconds": seconds, "cpu_seconds": cpu_seconds}
        rows.append({**row, **score._asdict()})
        maps[label] = disparity
    for label, disparity in extra_rows:
        rows.append(
            {
                "frame": name,
                "method": label,
                "seconds": None,
                "cpu_seconds": None,
                **d1_error(disparity, truth)._asdict(),
            }
        )
        maps[label] = disparity
    return rows, maps


def velodyne_ground_plane(calib, velodyne, scene: SceneConfig) -> GroundPlane:
    """RANSAC plane of the LiDAR points in C, under the same prior, within the stereo range."""
    points = calib.velodyne_to_cam0(velodyne) + calib.rig.offset
    near = (points[:, 2] > 2.0) & (points[:, 2] < scene.ransac_max_depth_m) & (points[:, 1] > 0)
    near &= np.abs(points[:, 0]) < 15.0
    plane, _, _ = fit_plane_ransac(points[near], scene, source="velodyne")
    return plane


def free_space_figure(layout, path: Path, title: str) -> None:
    grid = layout.free_space
    rho = np.where(grid.known, grid.rho, np.nan)
    l = float(grid.cell_size)
    nx, ny = rho.shape
    x0, y0 = float(grid.origin[0]), float(grid.origin[1])
    fig, ax = plt.subplots(figsize=(7, 8))
    cmap = plt.get_cmap("RdYlGn").copy()
    cmap.set_bad("0.85")
    # horizontal axis: -y_G (to the right, as in the image); vertical: x_G (forward)
    image = ax.imshow(
        rho[:, ::-1],
        origin="lower",
        extent=(-(y0 + ny * l), -y0, x0, x0 + nx * l),
        cmap=cmap,
        vmin=0,
        vmax=1,
        interpolation="nearest",
    )
    rng = np.random.default_rng(0)
    objects = np.flatnonzero(layout.ground.labels == OBJECT)
    objects = objects[rng.permutation(objects.size)[:15000]]
    xy = layout.frame.to_ground(layout.cloud.points[objects].astype(np.float64))
    ax.scatter(-xy[:, 1], xy[:, 0], s=0.3, c="k", alpha=0.5, label="object points (subset)")
    ax.plot([0], [0], "b^", ms=9, label="camera")
    ax.set_xlim(-15, 15)
    ax.set_ylim(0, 40)
    ax.set_aspect("equal")
    ax.set_xlabel("right of the camera: -y_G [m]")
    ax.set_ylabel("forward: x_G [m]")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.colorbar(image, ax=ax, label="rho_g (free-space probability; grey = unknown)", shrink=0.7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def half_size(image):
    """Figures are stored at half resolution (enough to judge; keeps the repository small)."""
    return cv2.resize(
        image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA
    )


def disparity_figure(maps: dict, truth, path: Path, vmax: float) -> None:
    panels = [("ground truth", truth), *maps.items()]
    height, width = truth.shape
    panel_h = 8.0 * height / width
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, (panel_h + 0.3) * len(panels)))
    cmap = plt.get_cmap("turbo").copy()
    cmap.set_bad("white")
    for ax, (name, disparity) in zip(axes, panels, strict=True):
        shown = np.where(np.isfinite(disparity) & (disparity > 0), disparity, np.nan)
        ax.imshow(shown, cmap=cmap, vmin=0, vmax=vmax, interpolation="nearest")
        ax.set_title(f"{name} (white: invalid)", fontsize=9)
        ax.axis("off")
    fig.subplots_adjust(left=0.01, right=0.99, top=0.97, bottom=0.01, hspace=0.25)
    fig.savefig(path, dpi=70)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    default_shared = Path(
        os.environ.get("VEHRECON_SHARED", Path(__file__).resolve().parents[1] / ".." / "shared")
    )
    parser.add_argument("--shared", type=Path, default=default_shared)
    parser.add_argument("--out", type=Path, default=Path("docs/stereo"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    kitti = args.shared / "data" / "kitti"
    stereo, scene = StereoConfig(), SceneConfig()
    results: dict = {
        "elas_available": elas_available(),
        "cpu_count": os.cpu_count(),
        "load_average_at_start": os.getloadavg(),
    }

    # ---- disparity: KITTI 2015 000046
    root = kitti / "stereo2015_000046"
    left, right = read_stereo_pair(root / "image_2/000046_10.png", root / "image_3/000046_10.png")
    truth = read_disparity_png(root / "disp_occ_0/000046_10.png")
    engelmann = read_disparity_png(root / "ref_disparity_engelmann/000046_10.png")
    rows, maps = disparity_rows(
        "kitti2015_000046",
        left,
        right,
        truth,
        stereo,
        [("Engelmann et al. (precomputed)", engelmann)],
    )
    disparity_figure(maps, truth, args.out / "disparity_000046.png", vmax=96)
    # ---- disparity: Middlebury Motorcycle (quarter size, disparities < 64)
    import skimage.data

    m_left, m_right, m_truth = skimage.data.stereo_motorcycle()
    m_truth = np.where(np.isfinite(m_truth), m_truth, 0.0)  # NaN / inf: no ground truth
    m_rows, m_maps = disparity_rows(
        "middlebury_motorcycle",
        m_left,
        m_right,
        m_truth,
        dataclasses.replace(stereo, num_disparities=64),
    )
    disparity_figure(m_maps, m_truth, args.out / "disparity_motorcycle.png", vmax=64)
    results["disparity"] = rows + m_rows

    # ---- scene layout of 000046: ground plane vs planes/, detector vs ref_detection
    rig = read_calib(root / "calib/000046_10.txt").rig
    start = time.perf_counter()
    layout = scene_layout_from_disparity(maps["sgbm (defaults)"], rig, stereo, scene)
    layout_seconds = time.perf_counter() - start
    coefficients = (root / "planes/000046_10.txt").read_text().split("\n")[3].split()
    reference = GroundPlane.from_coefficients(*(float(v) for v in coefficients))
    angle, height = plane_difference(layout.ground.plane, reference)
    start = time.perf_counter()
    detections = detect_vehicles(layout, rig)
    detect_seconds = time.perf_counter() - start
    ref_box = read_labels(root / "ref_detection/000046_10.txt")[0].bbox
    ious = [box_iou(d.box, ref_box) for d in detections]
    write_image(args.out / "detections_000046.png", half_size(detections_overlay(left, detections)))
    results["kitti2015_000046"] = {
        "layout_seconds": layout_seconds,
        "detect_seconds": detect_seconds,
        "plane": {
            "normal": layout.ground.plane.normal.tolist(),
            "camera_height": layout.ground.plane.offset,
        },
        "reference_plane": {"normal": reference.normal.tolist(), "camera_height": reference.offset},
        "plane_angle_deg": angle,
        "plane_height_diff_m": height,
        "n_detections": len(detections),
        "best_iou_with_ref_detection": max(ious, default=0.0),
        "boxes": [list(d.box) for d in detections],
    }

    # ---- stereo_rcnn_demo: ground vs Velodyne, free space, detections
    demo = kitti / "stereo_rcnn_demo"
    calib = read_calib(demo / "calib/000000.txt")
    d_left, d_right = read_stereo_pair(demo / "image_2/000000.png", demo / "image_3/000000.png")
    d_layout = scene_layout_from_disparity(
        compute_disparity(d_left, d_right, stereo), calib.rig, stereo, scene
    )
    lidar_plane = velodyne_ground_plane(calib, read_velodyne(demo / "velodyne/000000.bin"), scene)
    angle, height = plane_difference(d_layout.ground.plane, lidar_plane)
    d_detections = detect_vehicles(d_layout, calib.rig)
    write_image(
        args.out / "detections_stereo_rcnn_demo.png",
        half_size(detections_overlay(d_left, d_detections)),
    )
    free_space_figure(
        d_layout,
        args.out / "free_space_stereo_rcnn_demo.png",
        "stereo_rcnn_demo: free-space grid (0.25 m)",
    )
    grid = d_layout.free_space
    results["stereo_rcnn_demo"] = {
        "plane": {
            "normal": d_layout.ground.plane.normal.tolist(),
            "camera_height": d_layout.ground.plane.offset,
        },
        "velodyne_plane": {
            "normal": lidar_plane.normal.tolist(),
            "camera_height": lidar_plane.offset,
        },
        "plane_angle_deg": angle,
        "plane_height_diff_m": height,
        "grid_shape": list(grid.rho.shape),
        "grid_known_fraction": float(grid.known.mean()),
        "n_detections": len(d_detections),
        "boxes": [list(d.box) for d in d_detections],
    }
    (args.out / "stereo_benchmark.json").write_text(
        json.dumps(results, indent=1, default=float) + "\n"
    )
    print(json.dumps(results, indent=1, default=float))


if __name__ == "__main__":
    main()
