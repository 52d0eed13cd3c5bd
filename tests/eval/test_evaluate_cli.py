"""`vehrecon evaluate` end to end on a small KITTI-layout folder written here: predictions are the
references perturbed by known amounts, so every metric has a value known in advance.

Layout: 10 frames. Each holds five easy cars in slots j = 0..4, on viewing rays of direction
(+-0.6, 0, 0.8) from the left camera centre at ground distances 7.5, 12.5, 17.5, 25 and 30 m
(one per distance bin, two in the last); rays and displacements are multiples of (0.6, 0.8) so
the 2-decimal KITTI text keeps them exact. Slot j gets the position error

    j = 0: 0.1 m along the ray, 1: 0.3 m across, 2: 0.6 m along, 3: 1.0 m across, 4: none,

and the heading error m = (j + frame) % 5 -> 3, 7.5, 15, 30, 0 degrees (slot 0's reference
heading sits at 3.12 rad so that its 3 degree error crosses +-180 degrees). Every (j, m) pair
occurs twice among the 50 easy cars. Besides, each frame has a van with a car prediction on it
(ignored), a DontCare area with a prediction inside (not a false positive), a moderate car
(occlusion 1) predicted exactly; frame 0 has a hard car (occlusion 2) that is missed, frame 1 a
low-scoring false positive. Frames 0 and 5 carry Velodyne points 1 mm inside slot 4's box faces
and a fitted mesh 0.1 m inside the box (RMSE 0.099 m). All scores are 1 but the false one, so at
every recall position all hits count and AOS = AP * mean orientation similarity. Vehicle extras
(``vehicles/<id>.json``) give every easy car the reference type "sedan", ranked 0, 1, 2, 3, 0 in
the predicted type distribution of slots 0..4, and keypoints off by 0, 0.1, 0.2, 0.3, 0.4 m.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from vehrecon_jax.cli import main
from vehrecon_jax.data.kitti import (
    Calibration,
    Label,
    read_calib,
    read_labels,
    read_velodyne,
    write_calib,
    write_labels,
    write_velodyne,
)
from vehrecon_jax.eval.shape import box_to_camera, velodyne_surface_rmse
from vehrecon_jax.geometry.label_pose import alpha_from_rotation_y, wrap_angle_np

FX, CX, CY, BASELINE, OFFSET_X = 721.5377, 609.5593, 172.854, 0.54, 0.06
DIMS = (1.5, 1.8, 4.0)  # h, w, l
DISTANCES = (7.5, 12.5, 17.5, 25.0, 30.0)
POSITION_ERROR = ((0.1, "lon"), (0.3, "lat"), (0.6, "lon"), (1.0, "lat"), (0.0, "lon"))
HEADING_ERROR_DEG = (3.0, 7.5, 15.0, 30.0, 0.0)
N_FRAMES = 10
VELODYNE_FRAMES = (0, 5)
TYPE_RANK = (0, 1, 2, 3, 0)
KEYPOINT_ERROR_M = (0.0, 0.1, 0.2, 0.3, 0.4)
KEYPOINTS_V = [[2.0, 0.9, 0.3], [-2.0, 0.9, 0.3], [1.0, -0.8, 1.4], [-1.5, 0.0, 1.45]]
TYPES = ("compact", "sedan", "SUV", "estate", "sports", "truck", "van")


def calibration():
    k = np.array([[FX, 0, CX], [0, FX, CY], [0, 0, 1.0]])
    p2 = np.hstack([k, (k @ np.array([OFFSET_X, 0, 0]))[:, None]])
    p3 = p2.copy()
    p3[0, 3] -= FX * BASELINE
    velo_to_cam = np.array([[0, -1.0, 0, 0], [0, 0, -1.0, 0], [1.0, 0, 0, 0]])
    return Calibration(P2=p2, P3=p3, R0_rect=np.eye(3), Tr_velo_to_cam=velo_to_cam)


def box(slot, height=60.0):
    return (10.0 + 120.0 * slot, 150.0, 110.0 + 120.0 * slot, 150.0 + height)


def label(kind, slot, location, ry, occluded=0, score=None):
    return Label(
        kind,
        0.0,
        occluded,
        float(alpha_from_rotation_y(ry, location)),
        box(slot),
        DIMS,
        tuple(float(v) for v in location),
        float(ry),
        score,
    )


def round2(values):
    return tuple(round(float(v), 2) for v in values)


def write_dataset(tmp_path, heading_flip=False):
    gt_root, pred_dir = tmp_path / "kitti", tmp_path / "pred"
    calib = calibration()
    for frame in range(N_FRAMES):
        frame_id = f"{frame:06d}"
        refs, preds = [], []
        for j in range(5):
            side = 1.0 if (j + frame) % 2 else -1.0
            ray = np.array([0.6 * side, 0.0, 0.8])
            across = np.array([0.8, 0.0, -0.6 * side])
            location = round2(np.array([-OFFSET_X, 1.65, 0.0]) + DISTANCES[j] * ray)
            ry = 3.12 if j == 0 else round(-1.5 + 0.3 * j, 2)
            size, direction = POSITION_ERROR[j]
            shift = size * (ray if direction == "lon" else across)
            heading = HEADING_ERROR_DEG[(j + frame) % 5]
            pred_ry = math.pi if heading_flip else math.radians(heading)
            pred_location = round2(np.asarray(location) + (0 if heading_flip else shift))
            pred_ry = round(float(wrap_angle_np(ry + pred_ry)), 2)
            refs.append(label("Car", j, location, ry))
            preds.append(label("Car", j, pred_location, pred_ry, score=1.0))
        van_location = (4.0, 1.65, 20.0)
        refs.append(label("Van", 5, van_location, 0.0))
        preds.append(label("Car", 5, van_location, 0.0, score=1.0))
        refs.append(
            Label(
                "DontCare",
                -1,
                -1,
                -10,
                (730.0, 140.0, 850.0, 230.0),
                (-1, -1, -1),
                (-1000, -1000, -1000),
                -10,
            )
        )
        preds.append(label("Car", 6, (5.0, 1.65, 40.0), 0.0, score=1.0))
        moderate_location = (-3.0, 1.65, 22.0)
        refs.append(label("Car", 7, moderate_location, 1.0, occluded=1))
        preds.append(label("Car", 7, moderate_location, 1.0, score=1.0))
        if frame == 0:
            refs.append(label("Car", 8, (6.0, 1.65, 35.0), 0.5, occluded=2))
        if frame == 1:
            preds.append(label("Car", 9, (-6.0, 1.65, 30.0), 0.5, score=0.5))
        write_extras(gt_root, pred_dir, frame_id)
        write_labels(gt_root / "label_2" / f"{frame_id}.txt", refs)
        write_labels(pred_dir / "label_2" / f"{frame_id}.txt", preds)
        write_calib(gt_root / "calib" / f"{frame_id}.txt", calib)
        if frame in VELODYNE_FRAMES and not heading_flip:
            write_vehicle_scan(gt_root, pred_dir, frame_id, refs[4])
    return gt_root, pred_dir


def write_extras(gt_root: Path, pred_dir: Path, frame_id: str):
    """Reference type and keypoints of slots 0..4 (as ``vehrecon synth`` writes them, plus a
    vehicle without a label row); predicted distributions and keypoints in label-row order.
    """
    refs = [{"label_row": j, "type": "sedan", "keypoints_v": KEYPOINTS_V} for j in range(5)]
    refs.append({"label_row": None, "type": "van"})
    preds = []
    for j in range(5):
        # sedan gets the (rank + 1)-th highest probability
        others = [t for t in TYPES if t != "sedan"]
        order = others[: TYPE_RANK[j]] + ["sedan"] + others[TYPE_RANK[j] :]
        probs = {name: 0.4 - 0.05 * k for k, name in enumerate(order)}
        keypoints = (np.array(KEYPOINTS_V) + [KEYPOINT_ERROR_M[j], 0.0, 0.0]).tolist()
        preds.append({"type_distribution": probs, "keypoints_v": keypoints})
    for root, document in ((gt_root, {"vehicles": refs}), (pred_dir, {"vehicles": preds})):
        (root / "vehicles").mkdir(parents=True, exist_ok=True)
        (root / "vehicles" / f"{frame_id}.json").write_text(json.dumps(document))


def write_vehicle_scan(gt_root, pred_dir, frame_id, ref):
    """Points 1 mm inside five faces of the reference box; the mesh 0.1 m inside it."""
    h, w, length = DIMS
    g = np.linspace(-0.4, 0.4, 3)
    zs = (0.5, 1.0)
    pts = []
    for sign in (-1, 1):
        pts += [[sign * (length / 2 - 0.001), y, z] for y in g for z in zs]
        pts += [[3 * x, sign * (w / 2 - 0.001), z] for x in g for z in zs]
    pts += [[3 * x, y, h - 0.001] for x in g for y in g]
    cam = box_to_camera(np.array(pts), ref.location, ref.rotation_y)
    road = box_to_camera(
        np.array([[0.0, 0.0, -0.2], [1.0, 0.5, -0.2]]), ref.location, ref.rotation_y
    )
    cam = np.vstack([cam, road])
    velo = np.stack([cam[:, 2], -cam[:, 0], -cam[:, 1], np.ones(len(cam))], axis=1)
    write_velodyne(gt_root / "velodyne" / f"{frame_id}.bin", velo)
    mesh = trimesh.creation.box(extents=(length - 0.2, w - 0.2, h - 0.2))
    mesh.apply_translation((0.0, 0.0, h / 2))
    (pred_dir / "mesh").mkdir(exist_ok=True)
    mesh.export(str(pred_dir / "mesh" / f"{frame_id}_4.obj"))


def run_cli(gt_root, pred_dir, out, *extra):
    return main(
        ["evaluate", "--pred", str(pred_dir), "--gt", str(gt_root), "--json", str(out), *extra]
    )


def expected_similarity(gt_root, pred_dir, difficulty_rows):
    """Mean (1 + cos(alpha_ref - alpha_pred)) / 2 over the hits, from the files as written."""
    values = []
    for frame in range(N_FRAMES):
        refs = read_labels(gt_root / "label_2" / f"{frame:06d}.txt")
        preds = read_labels(pred_dir / "label_2" / f"{frame:06d}.txt")
        for row in difficulty_rows:
            values.append((1 + math.cos(refs[row].alpha - preds[row].alpha)) / 2)
    return float(np.mean(values))


def test_evaluate_end_to_end(tmp_path, capsys):
    gt_root, pred_dir = write_dataset(tmp_path)
    out = tmp_path / "eval.json"
    assert run_cli(gt_root, pred_dir, out, "--velodyne") == 0
    results = json.loads(out.read_text())
    easy, moderate, hard = results["easy"], results["moderate"], results["hard"]

    assert (easy["n_gt"], easy["n"], easy["recall"]) == (50, 50, 100.0)
    assert (easy["t25"], easy["t50"], easy["t75"]) == (40.0, 60.0, 80.0)
    assert (easy["theta5"], easy["theta10"], easy["theta22_5"]) == (40.0, 60.0, 80.0)
    # t75 and theta5 together: position slots 0, 1, 2, 4 with heading 3 or 0 degrees: 16 of 50
    assert easy["t75_theta5"] == 32.0
    assert easy["median_t_m"] == pytest.approx(0.3, abs=1e-6)
    # |d - 0.3| over 0, 0.1, 0.3, 0.6, 1.0 (10 each) -> 0.3 is the median deviation
    assert easy["mad_t_m"] == pytest.approx(0.3 * 1.4826, abs=1e-5)
    # ry is stored with 2 decimals (0.3 degree steps), so heading figures hold to 0.3 degrees
    assert easy["median_theta_deg"] == pytest.approx(7.5, abs=0.3)
    assert easy["mad_theta_deg"] == pytest.approx(7.5 * 1.4826, abs=1.0)
    # lateral: slots 1 (0.3) and 3 (1.0) are off across the ray, 0 and 2 along it
    assert (easy["t25_lat"], easy["t50_lat"], easy["t75_lat"]) == (60.0, 80.0, 80.0)
    assert (easy["t25_lon"], easy["t50_lon"], easy["t75_lon"]) == (80.0, 80.0, 100.0)
    assert easy["dim_length_m"] == 0.0 and easy["dim_height_m"] == 0.0

    bins = {row["bin"]: row for row in easy["by_distance"]}
    assert [bins[b]["n"] for b in ("5-10", "10-15", "15-20", ">20")] == [10, 10, 10, 20]
    assert bins["5-10"]["median_t_m"] == pytest.approx(0.1, abs=1e-6)
    assert bins["10-15"]["median_t_m"] == pytest.approx(0.3, abs=1e-6)
    assert bins[">20"]["median_t_m"] == pytest.approx(0.5, abs=1e-6)  # 1.0 and 0.0, 10 each
    fb = FX * BASELINE
    assert bins["5-10"]["sigma_x_m"] == pytest.approx([25 / fb, 100 / fb])

    # every car box is predicted exactly and scored 1: AP 100 at easy and moderate
    assert easy["ap"] == pytest.approx(100.0) and moderate["ap"] == pytest.approx(100.0)
    similarity_easy = expected_similarity(gt_root, pred_dir, range(5))
    assert easy["aos"] == pytest.approx(100.0 * similarity_easy, abs=1e-6)
    assert easy["os"] == pytest.approx(100.0 * similarity_easy, abs=1e-6)
    # moderate adds the ten exact occlusion-1 cars (row 7)
    similarity_moderate = expected_similarity(gt_root, pred_dir, [0, 1, 2, 3, 4, 7])
    assert moderate["aos"] == pytest.approx(100.0 * similarity_moderate, abs=1e-6)
    assert (moderate["n_gt"], moderate["n"]) == (60, 60)
    assert moderate["t25"] == pytest.approx(100 * 30 / 60)

    # hard: the missed occlusion-2 car; 60 hits of 61 cars
    assert (hard["n_gt"], hard["n"]) == (61, 60)
    assert hard["recall"] == pytest.approx(100 * 60 / 61)
    # the devkit's recall sampling: the 59th hit (recall 0.967) takes the step 39/40 and the
    # last hit is always kept, so 60 hits of 61 fill all 41 positions and AP stays 100
    assert hard["ap"] == pytest.approx(100.0)

    # Velodyne: slot 4 of frames 0 and 5 (exact pose) with points 0.099 m from the mesh
    assert easy["velodyne_n"] == 2
    assert easy["velodyne_rmse_median_m"] == pytest.approx(0.099, abs=1e-4)
    assert easy["velodyne_rmse_mean_m"] == pytest.approx(0.099, abs=1e-4)

    # types: ranks 0, 1, 2, 3, 0 -> top-1 2/5, top-2 3/5, top-3 4/5
    assert (easy["type_top1"], easy["type_top2"], easy["type_top3"]) == (40.0, 60.0, 80.0)
    assert easy["type_n"] == 50
    # keypoints: d_rms = 0, 0.1, ..., 0.4 (10 each) -> sqrt(mean(d^2)) = sqrt(0.06)
    assert easy["keypoint_rmse_m"] == pytest.approx(math.sqrt(0.06))
    assert easy["keypoint_n"] == 50
    assert moderate["type_n"] == 50  # the occlusion-1 cars have no extras

    printed = capsys.readouterr().out
    assert "| easy | 50 | 100.0 | 40.0 | 60.0 | 80.0 | 40.0 | 60.0 | 80.0 | 32.0 |" in printed
    assert "Tab. EvalLongLat" in printed and "σ_x [m]" in printed


def test_pose_types_can_add_vans(tmp_path):
    """With --pose-types Car,Van the ten easy vans (predicted exactly) join the pose metrics;
    AP stays the devkit's car evaluation.
    """
    gt_root, pred_dir = write_dataset(tmp_path)
    out = tmp_path / "eval.json"
    assert run_cli(gt_root, pred_dir, out, "--pose-types", "Car,Van") == 0
    easy = json.loads(out.read_text())["easy"]
    assert (easy["n_gt"], easy["n"], easy["recall"]) == (60, 60, 100.0)
    assert easy["t25"] == pytest.approx(100 * 30 / 60)
    assert easy["ap"] == pytest.approx(100.0)
    assert run_cli(gt_root, pred_dir, out, "--pose-types", "Bus") == 2


def test_flipped_headings_zero_aos_and_wrap_to_180(tmp_path):
    gt_root, pred_dir = write_dataset(tmp_path, heading_flip=True)
    out = tmp_path / "eval.json"
    assert run_cli(gt_root, pred_dir, out) == 0
    easy = json.loads(out.read_text())["easy"]
    assert easy["t25"] == 100.0
    assert easy["theta22_5"] == 0.0
    assert easy["median_theta_deg"] == pytest.approx(180.0, abs=0.3)
    assert easy["ap"] == pytest.approx(100.0)
    # alpha flipped with the heading (within the 2-decimal rounding): AOS and OS ~ 0
    assert easy["aos"] == pytest.approx(0.0, abs=1e-3)
    assert easy["os"] == pytest.approx(0.0, abs=1e-3)
    assert easy["velodyne_n"] == 0 and easy["velodyne_rmse_median_m"] is None


def test_prediction_without_score_is_an_input_error(tmp_path, capsys):
    gt_root, pred_dir = write_dataset(tmp_path)
    path = pred_dir / "label_2" / "000003.txt"
    lines = path.read_text().splitlines()
    lines[1] = " ".join(lines[1].split()[:15])
    path.write_text("\n".join(lines) + "\n")
    assert run_cli(gt_root, pred_dir, tmp_path / "eval.json") == 2
    err = capsys.readouterr().err
    assert "000003.txt:2" in err and "score" in err
    assert not (tmp_path / "eval.json").exists()


def test_predicted_frame_without_reference_is_an_input_error(tmp_path, capsys):
    gt_root, pred_dir = write_dataset(tmp_path)
    (gt_root / "label_2" / "000004.txt").unlink()
    assert run_cli(gt_root, pred_dir, tmp_path / "eval.json") == 2
    assert "000004.txt" in capsys.readouterr().err


def test_prediction_folder_without_labels_is_an_input_error(tmp_path, capsys):
    gt_root, _ = write_dataset(tmp_path)
    (tmp_path / "empty").mkdir()
    assert run_cli(gt_root, tmp_path / "empty", tmp_path / "eval.json") == 2
    assert "label_2" in capsys.readouterr().err


def test_missing_prediction_file_counts_its_cars_as_misses(tmp_path, capsys):
    """A reference frame without a prediction file (a frame that failed) is never dropped: its
    five easy cars are misses, it is listed and warned about; --refuse-missing stops like the
    devkit; --frames restricts the reference set (then nothing is missing)."""
    gt_root, pred_dir = write_dataset(tmp_path)
    (pred_dir / "label_2" / "000004.txt").unlink()
    out = tmp_path / "eval.json"
    assert run_cli(gt_root, pred_dir, out) == 0
    results = json.loads(out.read_text())
    assert results["missing_predictions"] == ["000004"]
    easy = results["easy"]
    assert (easy["n_gt"], easy["n"]) == (50, 45)
    assert easy["recall"] == pytest.approx(90.0)
    assert "1 reference frame(s) have no prediction file" in capsys.readouterr().err

    assert run_cli(gt_root, pred_dir, out, "--refuse-missing") == 2
    assert "000004" in capsys.readouterr().err

    others = ",".join(f"{f:06d}" for f in range(N_FRAMES) if f != 4)
    assert run_cli(gt_root, pred_dir, out, "--frames", others, "--refuse-missing") == 0
    results = json.loads(out.read_text())
    assert results["missing_predictions"] == []
    assert (results["easy"]["n_gt"], results["easy"]["n"]) == (45, 45)


def test_real_kitti_frames(shared_data, tmp_path):
    """The three KITTI training frames in ../shared (Pedestrian, Truck, Cyclist, Misc, DontCare
    rows, sentinels, real calib and Velodyne): predictions are the reference rows moved 0.3 m
    to the right, each with its reference box as the fitted mesh.
    """
    root = shared_data / "kitti" / "object_vis" / "training"
    if not (root / "label_2").is_dir():
        pytest.skip(f"needs {root}/label_2")
    pred_dir = tmp_path / "pred"
    for path in sorted((root / "label_2").glob("*.txt")):
        rows = []
        for row, ref in enumerate(read_labels(path)):
            x, y, z = ref.location
            moved = ref.location if ref.type == "DontCare" else (x + 0.3, y, z)
            rows.append(
                Label(
                    ref.type,
                    ref.truncated,
                    ref.occluded,
                    ref.alpha,
                    ref.bbox,
                    ref.dimensions,
                    moved,
                    ref.rotation_y,
                    1.0,
                )
            )
            if ref.type in ("Car", "Van", "Truck"):
                h, w, length = ref.dimensions
                mesh = trimesh.creation.box(extents=(length, w, h))
                # the reference box seen from the moved pose: centre R (ref - pred) in V
                c, s = math.cos(ref.rotation_y), math.sin(ref.rotation_y)
                mesh.apply_translation((-0.3 * c, -0.3 * s, h / 2))
                (pred_dir / "mesh").mkdir(parents=True, exist_ok=True)
                mesh.export(str(pred_dir / "mesh" / f"{path.stem}_{row}.obj"))
        write_labels(pred_dir / "label_2" / path.name, rows)
    out = tmp_path / "eval.json"
    assert run_cli(root, pred_dir, out, "--velodyne") == 0
    results = json.loads(out.read_text())
    # one car is moderate (33 px high, 34 m away); the other (22 px) is in no level
    moderate = results["moderate"]
    assert (moderate["n_gt"], moderate["n"]) == (1, 1)
    assert (moderate["t25"], moderate["t50"], moderate["theta5"]) == (0.0, 100.0, 100.0)
    assert moderate["median_t_m"] == pytest.approx(0.3, abs=1e-9)
    assert moderate["median_theta_deg"] == 0.0
    assert moderate["velodyne_n"] == 1
    # the mesh is the reference box wherever the estimate puts its frame, so the RMSE is that of
    # the laser points to the reference box itself
    ref = read_labels(root / "label_2" / "000002.txt")[-1]
    calib = read_calib(root / "calib" / "000002.txt")
    points = calib.velodyne_to_cam0(read_velodyne(root / "velodyne" / "000002.bin"))
    h, w, length = ref.dimensions
    box = trimesh.creation.box(extents=(length, w, h))
    box.apply_translation((0.0, 0.0, h / 2))
    expected, n_points = velodyne_surface_rmse(
        points,
        ref.location,
        ref.rotation_y,
        ref.dimensions,
        ref.location,
        ref.rotation_y,
        box.vertices,
        box.faces,
    )
    assert n_points > 20
    assert moderate["velodyne_rmse_median_m"] == pytest.approx(expected, abs=1e-5)
    assert results["easy"]["n_gt"] == 0 and results["easy"]["t25"] is None
    assert results["settings"]["rig_for_depth_sigma"]["fx"] == pytest.approx(707.0493)


def test_prints_the_devkit_block_without_json(tmp_path, capsys):
    gt_root, pred_dir = write_dataset(tmp_path)
    assert main(["evaluate", "--pred", str(pred_dir), "--gt", str(gt_root)]) == 0
    lines = capsys.readouterr().out.splitlines()
    start = lines.index("Car AP@0.70, 0.70, 0.70:")
    assert lines[start + 1].startswith("bbox AP:100.0000, 100.0000, 100.0000")
    assert lines[start + 2].startswith("bev  AP:") and lines[start + 3].startswith("3d   AP:")
    for header in ("Car AP_R40@0.70, 0.70, 0.70:", "Car AP@0.70, 0.50, 0.50:"):
        assert header in lines
    assert any(line.startswith("| easy | 50 |") for line in lines)  # the paper's tables follow


def test_devkit_figures_in_the_json_agree_with_the_printout(tmp_path, capsys):
    gt_root, pred_dir = write_dataset(tmp_path)
    out = tmp_path / "eval.json"
    assert run_cli(gt_root, pred_dir, out) == 0
    results = json.loads(out.read_text())
    strict_r40 = results["devkit"]["blocks"][0]["R40"]
    printed = capsys.readouterr().out.splitlines()
    row = printed[printed.index("Car AP_R40@0.70, 0.70, 0.70:") + 2]
    values = [float(v) for v in row.split(":", 1)[1].split(",")]
    assert values == pytest.approx(
        [strict_r40["bev"][d] for d in ("easy", "moderate", "hard")], abs=1e-4
    )
    assert results["easy"]["ap_bev"] == strict_r40["bev"]["easy"]
    # exact boxes of slot 4 and the moderate cars, 1 m off for slot 3: bev below bbox
    assert 0 < strict_r40["bev"]["easy"] < results["easy"]["ap"]


def test_split_file_selects_frames(tmp_path, capsys):
    gt_root, pred_dir = write_dataset(tmp_path)
    split = tmp_path / "val.txt"
    split.write_text("000000\n000001\n\n# a comment\n")
    out = tmp_path / "eval.json"
    assert run_cli(gt_root, pred_dir, out, "--split", str(split)) == 0
    assert json.loads(out.read_text())["easy"]["n_gt"] == 10
    assert "fewer than 40" in capsys.readouterr().err  # 10 easy cars: R40 warned about
    split.write_text("../000000\n")
    assert run_cli(gt_root, pred_dir, out, "--split", str(split)) == 2
    err = capsys.readouterr().err
    assert "val.txt:1" in err and "not a frame id" in err


def test_plots_write_the_error_figures(tmp_path, capsys):
    gt_root, pred_dir = write_dataset(tmp_path)
    plots = tmp_path / "plots"
    assert (
        main(
            [
                "evaluate",
                "--pred",
                str(pred_dir),
                "--gt",
                str(gt_root),
                "--plots",
                str(plots),
                "--compare",
                f"again={pred_dir}",
            ]
        )
        == 0
    )
    for name in ("heading_error_histogram", "cumulative_errors", "error_by_distance"):
        data = (plots / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert main(["evaluate", "--pred", str(pred_dir), "--gt", str(gt_root), "--compare", "x"]) == 2
    assert "NAME=PRED" in capsys.readouterr().err


def test_cumulative_share_by_hand():
    from vehrecon_jax.eval.figures import cumulative_share

    share = cumulative_share(np.array([0.1, 0.3, 0.3, 0.9]), np.array([0.0, 0.1, 0.3, 1.0]))
    np.testing.assert_allclose(share, [0.0, 25.0, 75.0, 100.0])


def test_frame_ids_with_path_separators_are_refused(tmp_path, capsys):
    gt_root, pred_dir = write_dataset(tmp_path)
    code = main(["evaluate", "--pred", str(pred_dir), "--gt", str(gt_root), "--frames", "../x"])
    assert code == 2
    assert "--frames: frame id '../x'" in capsys.readouterr().err
