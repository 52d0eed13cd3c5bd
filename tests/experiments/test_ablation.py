"""experiments/ablation.py's tables, provenance and figures on a hand-made evaluation (the
end-to-end run is in experiments/README.md: it reconstructs every variant, too slow for a test)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from tests.experiments.scripts import EXPERIMENTS, load_script
from vehrecon_jax.config import load_config
from vehrecon_jax.data.kitti import Label
from vehrecon_jax.eval.kitti_results import FramePair, evaluate_pairs
from vehrecon_jax.eval.tables import POSE_COLUMNS


@pytest.fixture(scope="module")
def ablation():
    return load_script("ablation")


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
    configs = {"full": load_config(EXPERIMENTS / "configs" / "full.toml")}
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


NO_CNN = {"cnn": {"weights": "none"}}


def _committed_configs(overrides=None):
    """The committed variant configs, without a CNN unless ``overrides`` names one (as
    ``ablation.py --cnn-weights none``)."""
    return {
        v: load_config(EXPERIMENTS / "configs" / f"{v}.toml", overrides or NO_CNN)
        for v in ("base", "base_s", "base_s_p_o", "base_k_w", "full", "full_refine")
    }


def test_without_cnn_the_cnn_variants_are_identical_to_earlier_ones(ablation):
    configs = _committed_configs()
    assert not any(c.cnn.enabled for c in configs.values())
    twins = ablation.identical_variants(configs)
    # base_k_w without keypoint/wireframe is (3d, shape_mean) = base; full without keypoint,
    # wireframe, orientation is {3d, position, shape} = base_s_p_o without orientation;
    # full_refine differs from both by refine.
    assert twins == {
        "base": None,
        "base_s": None,
        "base_s_p_o": None,
        "base_k_w": "base",
        "full": "base_s_p_o",
        "full_refine": None,
    }
    titles = ablation.display_titles(twins)
    assert titles["base_k_w"] == "Base+K+W (= Base)" and titles["base"] == "Base"


def test_with_cnn_weights_every_variant_is_its_own_run(ablation):
    twins = ablation.identical_variants(_committed_configs({"cnn": {"weights": "some/cnn"}}))
    assert set(twins.values()) == {None}


def test_any_other_difference_keeps_variants_apart(ablation):
    configs = _committed_configs()
    configs["base_k_w"] = load_config(
        EXPERIMENTS / "configs" / "base_k_w.toml", {"energy": {"w_3d": 0.5}, **NO_CNN}
    )
    assert ablation.identical_variants(configs)["base_k_w"] is None
    key = ablation.effective_config(configs["full"])
    assert key.energy.terms == ("3d", "position", "shape") and key.smc.refine is False


def test_tables_name_the_variant_a_run_stands_for(ablation, results, tmp_path):
    twins = {"base": None, "base_k_w": "base"}
    titles = ablation.display_titles(twins)
    markdown, _, rows = ablation.summary_table(
        {"base": results, "base_k_w": results}, POSE_COLUMNS, titles
    )
    assert "| easy | Base+K+W (= Base) | 2 |" in markdown
    assert [r[1] for r in rows[:2]] == ["base", "base_k_w"]  # CSV keeps the variant ids
    distance, _, _ = ablation.distance_tables({"base_k_w": results}, titles)
    assert "#### Base+K+W (= Base)" in distance
    info = {"active_terms": [("3d", "shape_mean")], "frames": 1, "vehicles": 2}
    configs = _committed_configs()
    _, _, variant_rows = ablation.variants_table({"base": info, "base_k_w": info}, configs, twins)
    assert variant_rows[0][-1] == "reconstructed"
    assert variant_rows[1][-1].startswith("identical effective config to Base")


def test_main_reconstructs_identical_variants_once(ablation, results, tmp_path, monkeypatch):
    calls = []

    def fake_reconstruct(argv):
        run_dir = Path(argv[argv.index("--out") + 1])
        (run_dir / "json").mkdir(parents=True, exist_ok=True)
        document = {"energy_terms": ["3d"], "vehicles": [{}], "detector": "labels"}
        (run_dir / "json" / "000000.json").write_text(json.dumps(document))
        calls.append(run_dir.name)
        return 0

    monkeypatch.setattr(ablation.cli, "main", fake_reconstruct)
    monkeypatch.setattr(ablation, "evaluate_folder", lambda *a, **k: results)
    monkeypatch.setattr(ablation, "resolve_label_root", lambda root: root)
    out = tmp_path / "out"
    argv = ["--root", str(tmp_path), "--out", str(out), "--detector", "labels"]
    argv += ["--cnn-weights", "none"]
    assert ablation.main(argv) == 0
    assert calls == ["base", "base_s", "base_s_p_o", "full_refine"]
    for variant in ("base_k_w", "full"):
        assert json.loads((out / "evaluation" / f"{variant}.json").read_text()) == json.loads(
            (
                out
                / "evaluation"
                / f"{ablation.identical_variants(_committed_configs())[variant]}.json"
            ).read_text()
        )
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["runs"]["full"]["identical_to"] == "base_s_p_o"
    assert "Full (= Base+S+P+O)" in (out / "pose.md").read_text()
    calls.clear()
    assert ablation.main([*argv, "--rerun-identical", "--variants", "base,base_k_w"]) == 0
    assert calls == ["base", "base_k_w"]


def test_energy_weights_apply_to_every_variant(ablation, tmp_path):
    weights = tmp_path / "w.toml"
    weights.write_text("[energy]\nw_3d = 2.5\nw_wireframe = 0.25\n")
    args = ablation.parse_args(
        ["--root", "r", "--out", "o", "--energy-weights", str(weights), "--cnn-weights", "c"]
    )
    for variant in ("full", "base_k_w"):
        config = ablation.variant_config(variant, args)
        assert config.energy.variant == variant
        assert (config.energy.w_3d, config.energy.w_wireframe) == (2.5, 0.25)
        assert config.energy.w_keypoint == 1.0
