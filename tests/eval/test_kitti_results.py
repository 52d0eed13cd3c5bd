"""evaluate_pairs(per_vehicle=True): one record per matched pair, consistent with the summaries."""

from __future__ import annotations

import dataclasses
import math

import pytest

from vehrecon_jax.data.kitti import Label
from vehrecon_jax.eval.kitti_results import FramePair, evaluate_pairs


def _car(x: float, z: float, heading: float, box, score=None, kind="Car") -> Label:
    return Label(kind, 0.0, 0, 0.0, box, (1.5, 1.8, 4.2), (x, 1.6, z), heading, score)


def test_per_vehicle_records_hold_each_matched_pair():
    references = [
        _car(0.0, 10.0, 0.0, (500, 150, 700, 250)),
        _car(3.0, 20.0, 3.10, (800, 160, 900, 195)),
        _car(-5.0, 30.0, 1.0, (100, 170, 160, 200)),  # missed
    ]
    predictions = [
        _car(3.0, 20.5, -3.10, (801, 160, 900, 195), 0.9),  # crosses +-180 degrees
        _car(0.3, 10.4, 0.1, (502, 150, 700, 250), 0.8),
    ]
    pairs = [FramePair("000007", predictions, references, None, None, None)]
    results = evaluate_pairs(pairs, pose_types=("car",), per_vehicle=True)
    records = sorted(results["vehicles"], key=lambda r: r["ref_row"])
    assert [(r["frame"], r["pred_row"], r["ref_row"]) for r in records] == [
        ("000007", 1, 0),
        ("000007", 0, 1),
    ]
    assert records[0]["position_error_m"] == pytest.approx(0.5)
    assert records[0]["heading_error_deg"] == pytest.approx(math.degrees(0.1), rel=1e-6)
    assert records[1]["position_error_m"] == pytest.approx(0.5)
    assert records[1]["heading_error_deg"] == pytest.approx(math.degrees(2 * math.pi - 6.2))
    assert records[0]["distance_m"] == pytest.approx(10.0, abs=0.5)
    assert all(r["velodyne_rmse_m"] is None for r in records)  # no Velodyne, no meshes
    assert all(r["easy"] is False for r in records if r["ref_row"] == 1)  # 35 px tall: moderate
    assert results["moderate"]["n"] == sum(r["moderate"] for r in records) == 2
    assert all(r["pred_type"] is None and r["ref_type"] is None for r in records)  # no extras
    assert "vehicles" not in evaluate_pairs(pairs)


def test_per_vehicle_records_carry_the_fitted_and_true_types():
    references = [_car(0.0, 10.0, 0.0, (500, 150, 700, 250))]
    predictions = [_car(0.3, 10.4, 0.1, (502, 150, 700, 250), 0.8)]
    pair = FramePair(
        "000007",
        predictions,
        references,
        None,
        None,
        None,
        prediction_extras={0: {"type_distribution": {"sedan": 0.3, "SUV": 0.7}}},
        reference_extras={0: {"type": "sedan"}},
    )
    (record,) = evaluate_pairs([pair], pose_types=("car",), per_vehicle=True)["vehicles"]
    assert (record["pred_type"], record["ref_type"]) == ("SUV", "sedan")
    uniform = dataclasses.replace(
        pair, prediction_extras={0: {"type_distribution": {"sedan": 0.5, "SUV": 0.5}}}
    )
    (record,) = evaluate_pairs([uniform], pose_types=("car",), per_vehicle=True)["vehicles"]
    assert record["pred_type"] is None  # a tie names no type
