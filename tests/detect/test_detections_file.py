from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.detect.detections_file import read_detections, write_detections
from vehrecon_jax.errors import InputError

SHAPE = (30, 40)


def sample():
    mask = np.zeros(SHAPE, dtype=bool)
    mask[5:20, 10:30] = True
    mask[8:10, 12:14] = False
    return [
        Detection(box=(10, 5, 29, 19), mask=mask, score=0.9, label="Car"),
        Detection(box=(1.5, 2.25, 8, 9), score=0.25, label="Van"),  # box only
    ]


@pytest.mark.parametrize("mask_format", ["rle", "png"])
def test_round_trip(tmp_path, mask_format):
    path = tmp_path / "frame.json"
    write_detections(path, sample(), SHAPE, image="left.png", mask_format=mask_format)
    back = read_detections(path, SHAPE)
    assert len(back) == 2
    np.testing.assert_array_equal(back[0].mask, sample()[0].mask)
    assert back[0].box == (10, 5, 29, 19) and back[0].score == 0.9 and back[0].label == "Car"
    assert back[1].mask is None and back[1].box == (1.5, 2.25, 8, 9)
    document = json.loads(path.read_text())
    assert document["format"] == "vehrecon-detections" and document["height"] == 30
    if mask_format == "png":
        assert (tmp_path / "frame_masks" / "0.png").is_file()


def test_empty_list_round_trips(tmp_path):
    write_detections(tmp_path / "none.json", [], SHAPE)
    assert read_detections(tmp_path / "none.json") == []


def test_external_file_with_list_counts_and_png(tmp_path):
    """A file as another tool would write it: uncompressed counts and a 16-bit PNG mask."""
    png = np.zeros(SHAPE, dtype=np.uint16)
    png[3:6, 4:9] = 7
    cv2.imwrite(str(tmp_path / "m.png"), png)
    document = {
        "format": "vehrecon-detections",
        "version": 1,
        "height": 30,
        "width": 40,
        "detections": [
            {"box": [0, 0, 1, 1], "mask": {"size": [30, 40], "counts": [0, 2, 1198]}},
            {"box": [4, 3, 8, 5], "score": 1, "mask_png": "m.png"},
        ],
    }
    (tmp_path / "ext.json").write_text(json.dumps(document))
    first, second = read_detections(tmp_path / "ext.json")
    assert first.mask.sum() == 2 and first.mask[0, 0] and first.mask[1, 0]
    assert second.mask.sum() == 15 and first.label == "Car" and first.score == 1.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": "coco"}, "not a detections file"),
        ({"version": 2}, "unsupported version"),
        ({"height": -1}, "positive integers"),
        ({"detections": {}}, "must be a list"),
        ({"detections": [{"box": [1, 2, 3]}]}, r"detections\[0\].box"),
        ({"detections": [{"box": [1, 2, 3, 4], "score": 2}]}, r"detections\[0\].score"),
        ({"detections": [{"box": [5, 2, 3, 4]}]}, "empty"),
        ({"detections": [{"box": [1, 2, 3, 4], "colour": 1}]}, "unknown keys"),
        ({"detections": [{"box": [1, 2, 3, 4], "mask_png": "missing.png"}]}, "does not exist"),
        (
            {"detections": [{"box": [1, 2, 3, 4], "mask": {"size": [3, 4], "counts": [12]}}]},
            "mask is 4x3",
        ),
    ],
)
def test_bad_files_name_the_problem(tmp_path, change, message):
    document = {"format": "vehrecon-detections", "version": 1, "height": 30, "width": 40}
    document["detections"] = []
    document.update(change)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(document))
    with pytest.raises(InputError, match=message) as info:
        read_detections(path)
    assert "bad.json" in str(info.value) or "missing.png" in str(info.value)


def test_not_json_and_wrong_image_size(tmp_path):
    (tmp_path / "x.json").write_text("{nope")
    with pytest.raises(InputError, match="not valid JSON"):
        read_detections(tmp_path / "x.json")
    write_detections(tmp_path / "y.json", sample(), SHAPE)
    with pytest.raises(InputError, match="made for a 40x30 image"):
        read_detections(tmp_path / "y.json", (31, 40))
    with pytest.raises(InputError, match="does not exist"):
        read_detections(tmp_path / "z.json")
