from __future__ import annotations

import pytest

from tests.stereo.synthetic_scene import CAMERA_HEIGHT, RIG, Box, car, render
from vehrecon_jax.config import DetectConfig
from vehrecon_jax.detect.detection import box_iou, mask_box
from vehrecon_jax.detect.stereo_detector import detect_vehicles
from vehrecon_jax.stereo.scene_layout import scene_layout_from_disparity

CARS = [
    car(2.5, 11.0),  # seen from behind, to the right
    Box((-5.1, -0.9), (CAMERA_HEIGHT - 1.45, CAMERA_HEIGHT), (19.1, 20.9)),  # crossing
]
POLE = Box((1.0, 1.15), (CAMERA_HEIGHT - 3.5, CAMERA_HEIGHT), (16.0, 16.15))
WALL = Box((-12.0, 12.0), (CAMERA_HEIGHT - 2.2, CAMERA_HEIGHT), (32.0, 32.4))
HEDGE = Box((4.5, 5.5), (CAMERA_HEIGHT - 1.6, CAMERA_HEIGHT), (6.0, 24.0))  # long, car-high


def test_finds_exactly_the_cars_of_a_synthetic_street():
    scene = render([*CARS, POLE, WALL, HEDGE])
    layout = scene_layout_from_disparity(scene.disparity, RIG)
    detections = detect_vehicles(layout, RIG)
    assert len(detections) == 2
    for k in range(2):
        truth = tuple(float(v) for v in mask_box(scene.instance == k))
        best = max(detections, key=lambda d: box_iou(d.box, truth))
        assert box_iou(best.box, truth) > 0.8
        mask_iou = (best.mask & (scene.instance == k)).sum() / (
            best.mask | (scene.instance == k)
        ).sum()
        assert mask_iou > 0.8
    assert all(0 < d.score <= 1 for d in detections)


def test_two_cars_parked_nose_to_tail_are_split():
    """Two cars 0.6 m apart in a row along the curb form one bird's-eye cluster first."""
    scene = render([car(2.5, 9.0), car(2.5, 13.8)])
    detections = detect_vehicles(scene_layout_from_disparity(scene.disparity, RIG), RIG)
    assert len(detections) == 2


def _best_iou(boxes, config, target=0):
    scene = render(boxes)
    detections = detect_vehicles(scene_layout_from_disparity(scene.disparity, RIG), RIG, config)
    truth = tuple(float(v) for v in mask_box(scene.instance == target))
    return max((box_iou(d.box, truth) for d in detections), default=0.0), len(detections)


def test_structure_cells_free_a_car_parked_against_a_tall_wall():
    """A 3 m wall 0.1 m beside the car joins its cluster, whose roof is then the wall's (no
    detection); with the structure test the wall's cells drop out and the car is boxed alone."""
    wall = Box((3.5, 3.8), (CAMERA_HEIGHT - 3.0, CAMERA_HEIGHT), (14.0, 30.0))
    street = [car(2.5, 20.0), wall]
    assert _best_iou(street, DetectConfig()) == (0.0, 0)
    iou, count = _best_iou(street, DetectConfig(structure_height_m=2.0, structure_min_fraction=0.2))
    assert iou > 0.95 and count == 1


def test_a_canopy_above_the_car_stays_out_of_its_mask():
    """Points 2.6-2.95 m up over the car's footprint (a low canopy) stretch its mask upwards
    until the box is too tall for a car; capped at the cluster's top + 0.3 m they do not."""
    canopy = Box((1.0, 4.0), (CAMERA_HEIGHT - 2.95, CAMERA_HEIGHT - 2.6), (9.0, 13.0))
    street = [car(2.5, 11.0), canopy]
    assert _best_iou(street, DetectConfig())[0] < 0.5
    assert _best_iou(street, DetectConfig(mask_top_margin_m=0.3))[0] > 0.95


def test_two_cars_side_by_side_are_cut_across():
    """Two cars 0.4 m apart side by side make one cluster 4 m wide (too wide for a car: no
    detection); cut across at the one empty bin between them, each car is boxed."""
    street = [car(0.8, 12.0), car(3.0, 12.0)]
    assert _best_iou(street, DetectConfig()) == (0.0, 0)
    config = DetectConfig(split_width_m=3.4)
    for target in (0, 1):
        iou, count = _best_iou(street, config, target)
        assert count == 2 and iou > 0.9


def test_empty_street_has_no_detections():
    scene = render([POLE])
    assert detect_vehicles(scene_layout_from_disparity(scene.disparity, RIG), RIG) == []


@pytest.mark.shared
@pytest.mark.slow
def test_real_frames(kitti_data):
    """000046: the crossing car at IoU >= 0.7 with ref_detection; stereo_rcnn_demo: >= 5 of its
    parked cars (each detection checked against boxes read off the image by hand)."""
    from vehrecon_jax.data.kitti import read_calib, read_labels, read_stereo_pair
    from vehrecon_jax.stereo.scene_layout import scene_layout

    root = kitti_data / "stereo2015_000046"
    left, right = read_stereo_pair(root / "image_2/000046_10.png", root / "image_3/000046_10.png")
    rig = read_calib(root / "calib/000046_10.txt").rig
    detections = detect_vehicles(scene_layout(left, right, rig), rig)
    reference = read_labels(root / "ref_detection/000046_10.txt")[0].bbox
    assert max(box_iou(d.box, reference) for d in detections) >= 0.7

    demo = kitti_data / "stereo_rcnn_demo"
    left, right = read_stereo_pair(demo / "image_2/000000.png", demo / "image_3/000000.png")
    rig = read_calib(demo / "calib/000000.txt").rig
    detections = detect_vehicles(scene_layout(left, right, rig), rig)
    # visible extents of the parked cars (x1, y1, x2, y2), read off image_2 by eye
    parked = [
        (826, 185, 1241, 374),  # blue estate, right, truncated
        (735, 185, 905, 308),  # dark hatchback
        (685, 180, 770, 255),  # red car
        (647, 178, 690, 212),  # teal car
        (670, 178, 720, 225),  # dark car behind the red one
        (470, 181, 541, 235),  # dark car, left side of the road
    ]
    found = {k for k, box in enumerate(parked) for d in detections if box_iou(d.box, box) >= 0.5}
    assert len(found) >= 5


@pytest.mark.shared
@pytest.mark.slow
def test_real_frames_verified(kitti_data):
    """The verified detector (experiments/configs/detector/verified.toml) keeps the crossing car
    of 000046 (a verifier reading box width dropped it: a crossing car's box is as wide as a
    wall's) and boxes five parked cars of stereo_rcnn_demo, each once, and nothing else."""
    from pathlib import Path

    from vehrecon_jax.config import load_config
    from vehrecon_jax.data.kitti import read_calib, read_labels, read_stereo_pair
    from vehrecon_jax.pipeline import stages

    config = load_config(
        Path(__file__).resolve().parents[2] / "experiments/configs/detector/verified.toml"
    )

    def detections_of(root, frame):
        left, right = read_stereo_pair(root / f"image_2/{frame}.png", root / f"image_3/{frame}.png")
        rig = read_calib(root / f"calib/{frame}.txt").rig
        layout = stages.frame_layout(left, right, rig, config)
        return stages.detect(layout, rig, config.detect, None, image_shape=left.shape[:2])

    root = kitti_data / "stereo2015_000046"
    reference = read_labels(root / "ref_detection/000046_10.txt")[0].bbox
    assert max(box_iou(d.box, reference) for d in detections_of(root, "000046_10")) >= 0.7

    detections = detections_of(kitti_data / "stereo_rcnn_demo", "000000")
    parked = [  # as in test_real_frames, read off image_2 by eye
        (826, 185, 1241, 374),
        (735, 185, 905, 308),
        (685, 180, 770, 255),
        (647, 178, 690, 212),
        (670, 178, 720, 225),
        (470, 181, 541, 235),
    ]
    partners = [
        [k for k, box in enumerate(parked) if box_iou(d.box, box) >= 0.5] for d in detections
    ]
    found = [k for p in partners for k in p[:1]]
    assert len(set(found)) >= 5 and len(found) == len(set(found)) == len(detections)


@pytest.mark.shared
@pytest.mark.slow
def test_real_frames_appearance_verifier(kitti_data):
    """The detector of experiments/configs/detector/appearance.toml (the verified rules, then the
    appearance verifier on the shipped CNN's heatmaps): on 000046 the crossing car and nothing
    else (the keep-right sign that the cluster verifier keeps is dropped); on stereo_rcnn_demo
    every parked car whose body is in view once, nothing else (the car hidden behind the red one,
    a 23 px sliver, is dropped)."""
    from pathlib import Path

    from vehrecon_jax.config import load_config
    from vehrecon_jax.data.kitti import read_calib, read_stereo_pair
    from vehrecon_jax.pipeline.cache import reconstructor_for

    config = load_config(
        Path(__file__).resolve().parents[2] / "experiments/configs/detector/appearance.toml"
    )
    reconstructor = reconstructor_for(config)

    def detections_of(root, frame):
        left, right = read_stereo_pair(root / f"image_2/{frame}.png", root / f"image_3/{frame}.png")
        rig = read_calib(root / f"calib/{frame}.txt").rig
        layout = reconstructor.layout(left, right, rig)
        detections = reconstructor.detect(layout, rig)
        return reconstructor.detector_output(left, right, rig, layout, detections)

    from vehrecon_jax.data.kitti import read_labels

    root = kitti_data / "stereo2015_000046"
    reference = read_labels(root / "ref_detection/000046_10.txt")[0].bbox
    (car_46,) = detections_of(root, "000046_10")
    assert box_iou(car_46.box, reference) >= 0.7

    detections = detections_of(kitti_data / "stereo_rcnn_demo", "000000")
    parked = [  # as in test_real_frames, read off image_2 by eye, and one more beyond them
        (826, 185, 1241, 374),
        (735, 185, 905, 308),
        (685, 180, 770, 255),
        (647, 178, 690, 212),
        (470, 181, 541, 235),
        (634, 178, 651, 205),  # dark car at about 43 m, beyond the teal one
    ]
    partners = [
        [k for k, box in enumerate(parked) if box_iou(d.box, box) >= 0.5] for d in detections
    ]
    found = [k for p in partners for k in p[:1]]
    assert sorted(found) == list(range(len(parked))) and len(detections) == len(parked)
    hidden = (670, 178, 720, 225)  # the dark car behind the red one
    assert all(box_iou(d.box, hidden) < 0.5 for d in detections)
