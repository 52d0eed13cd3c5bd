"""experiments/ablation.py's tables, provenance and figures on a hand-made evaluation (the
end-to-end run is in experiments/README.md: it reconstructs every variant, too slow for a test)."""

from __future__ import annotations

import csv
import importlib.util
import io
import json
from pathlib import Path

import pytest

from vehrecon_jax.config import load_config
from vehrecon_jax.data.kitti import Label
from vehrecon_jax.eval.kitti_results import FramePair, evaluate_pairs
from vehrecon_jax.eval.tables import POSE_COLUMNS

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "ablation.py"


@pytest.fixture(scope="module")
def ablation():
    spec = importlib.util.spec_from_file_location("ablation", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _car(x, z, heading, box, score=None):
    return Label("Car", 0.0, 0, 0.0, box, (1.5, 1.8, 4.2), (x, 1.6, z), heading, score)


@pytest.fixture(scope="module")
def results():
    references = [
        _car(0.0, 10.0, 0.0, (500, 150, 700, 250)),
        _car(3.0, 22.0, 1.0, (800, 160, 900, 210)),
    ]
    predictions = [
        _car(0.1, 10.0, 0.02, (500, 150, 700, 250), 0.9),
        _car(3.0, 23.0, 1.2, (800, 160, 900, 210), 0.8),
    ]
    pairs = [FramePair("000000", predictions, references, None, None, None)]
    return evaluate_pairs(pairs, per_vehicle=True)


def test_pose_table_has_a_row_per_difficulty_and_variant(ablation, results):
    by_variant = {"base": results, "full": results}
    markdown, header, rows = ablation.summary_table(by_variant, POSE_COLUMNS)
    assert len(markdown.splitlines()) == 2 + 3 * 2
    assert "| easy | Full | 2 |" in markdown
    text = ablation._csv(header, rows, "python experiments/ablation.py --root R")
    lines = text.splitlines()
    assert lines[0] == "# made by: python experiments/ablation.py --root R"
    table = list(csv.DictReader(io.StringIO("\n".join(lines[1:]))))
    easy_base = next(r for r in table if r["difficulty"] == "easy" and r["variant"] == "base")
    assert float(easy_base["t25"]) == pytest.approx(50.0)  # 0.1 m hit, 1.0 m miss
    assert float(easy_base["theta5"]) == pytest.approx(50.0)  # 1.1 and 11.5 degrees


def test_distance_table_rows_per_bin(ablation, results):
    markdown, header, rows = ablation.distance_tables({"base": results})
    assert "#### Base" in markdown
    assert len(rows) == 3 * 4  # difficulties x distance bins
    easy = {r[2]: r for r in rows if r[1] == "easy"}
    assert easy["5-10"][3] == 0 and easy["10-15"][3] == 1 and easy[">20"][3] == 1


def test_variants_table_reads_the_active_terms_back(ablation, tmp_path):
    run = tmp_path / "runs" / "full"
    (run / "json").mkdir(parents=True)
    document = {"energy_terms": ["3d", "shape", "position"], "vehicles": [{}, {}]}
    document |= {"detector": "labels", "cnn_weights": None, "shape_model": "default"}
    (run / "json" / "000000.json").write_text(json.dumps(document))
    provenance = {"full": ablation.run_provenance(run)}
    assert provenance["full"]["frames"] == 1 and provenance["full"]["vehicles"] == 2
    configs = {"full": load_config(SCRIPT.parent / "configs" / "full.toml")}
    markdown, _, rows = ablation.variants_table(provenance, configs)
    named, active = rows[0][1], rows[0][2]
    assert "keypoint" in named and "orientation" in named
    assert active == "3d, shape, position"
    assert "| Full |" in markdown


def test_type_scores_and_figures(ablation, results, tmp_path):
    run = tmp_path / "run"
    (run / "vehicles").mkdir(parents=True)
    extras = [
        {"row": 0, "type_distribution": {"sedan": 0.6, "suv": 0.3, "van": 0.1}},
        {"row": 1, "type_distribution": {"sedan": 0.2, "suv": 0.4, "van": 0.4}},
    ]
    (run / "vehicles" / "000000.json").write_text(json.dumps(extras))
    scores, uniform = ablation.matched_type_scores(run, results)
    assert not uniform
    assert sorted(scores["easy"]) == [(0.4, 0.4), (0.6, 0.3)]
    ablation.type_score_figure(tmp_path / "types.png", scores, uniform, "cmd")
    ablation.velodyne_figure(tmp_path / "velodyne.png", {"base": results}, "cmd")
    for name in ("types.png", "velodyne.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
