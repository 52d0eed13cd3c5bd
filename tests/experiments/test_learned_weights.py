"""The committed learned weights: weights-only files, made by the committed reports, and learned
on scenes of the learning part of the CAD split only (issue 22)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.experiments.scripts import load_script
from vehrecon_jax.config import WEIGHT_FIELDS, energy_weights_overrides
from vehrecon_jax.energy.total import WEIGHT_FIELD
from vehrecon_jax.shape.cad import list_cad_models

REPO = Path(__file__).resolve().parents[2]
#: config file -> the report of the run that made it (docs/results/learned_weights/)
LEARNED = {
    "learned_weights": "full_refine",
    "learned_weights_base_k_w": "base_k_w",
}


def _report(variant: str) -> dict:
    path = REPO / "docs" / "results" / "learned_weights" / f"{variant}.toml.report.json"
    return json.loads(path.read_text())


@pytest.mark.parametrize("name", sorted(LEARNED))
def test_config_holds_the_reported_weights(name):
    weights = energy_weights_overrides(REPO / "experiments" / "configs" / f"{name}.toml")["energy"]
    report = _report(LEARNED[name])
    assert report["variant"] == LEARNED[name]
    assert set(weights) <= set(WEIGHT_FIELDS)
    for term, value in report["weights"].items():
        assert weights[WEIGHT_FIELD[term]] == pytest.approx(value, rel=1e-5)
        assert value >= 0
    informative = [report["weights"][t] for t, used in report["informative"].items() if used]
    assert sum(informative) / len(informative) == pytest.approx(1.0)


@pytest.mark.parametrize("variant", sorted(set(LEARNED.values())))
def test_learned_on_the_learning_part_only(variant, shared_data):
    """Every CAD model of the learning scenes is in the learning part of the documented split
    (experiments/cad_split.py on ../shared/data/cad); the benchmark's frames show held-out
    models only, so no frame of it can be among them either."""
    split = load_script("cad_split").split_models(list_cad_models(shared_data / "cad"))
    learn = {e.model_id for e in split["learn"]}
    held_out = {e.model_id for e in split["benchmark"]}
    report = _report(variant)
    used = set(report["cad_models"])
    assert used, "the report lists no CAD model"
    assert not used & held_out
    assert used <= learn
    assert report["vehicles"] >= 50


@pytest.mark.parametrize("which", ["cluster", "appearance"])
def test_detector_verifier_learned_on_the_learning_part_only(shared_data, which):
    """The shipped detector verifiers' scenes show learning meshes only (their provenance)."""
    from vehrecon_jax.cnn.appearance import APPEARANCE_FEATURES
    from vehrecon_jax.config import SHIPPED_APPEARANCE_VERIFIER, SHIPPED_VERIFIER
    from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES
    from vehrecon_jax.detect.verifier import ClusterVerifier

    path = SHIPPED_VERIFIER if which == "cluster" else SHIPPED_APPEARANCE_VERIFIER
    verifier = ClusterVerifier.load(path)
    readable = CLUSTER_FEATURES + (APPEARANCE_FEATURES if which == "appearance" else ())
    assert set(verifier.feature_names) <= set(readable)
    split = load_script("cad_split").split_models(list_cad_models(shared_data / "cad"))
    learn = {e.model_id for e in split["learn"]}
    held_out = {e.model_id for e in split["benchmark"]}
    used = set(verifier.provenance["cad_models"])
    assert used and used <= learn and not used & held_out
    # the scenes its threshold was chosen on (--threshold-root) too
    threshold_scenes = set(verifier.provenance.get("threshold_root_cad_models", []))
    assert threshold_scenes <= learn and not threshold_scenes & held_out
    assert verifier.provenance["vehicle_detections"] >= 100


def test_box_correction_learned_on_the_learning_part_only(shared_data):
    """The shipped box correction's fit and check scenes show learning meshes only."""
    from vehrecon_jax.config import SHIPPED_BOX_CORRECTION
    from vehrecon_jax.detect.box_correction import read_box_correction

    provenance = read_box_correction(SHIPPED_BOX_CORRECTION).provenance
    split = load_script("cad_split").split_models(list_cad_models(shared_data / "cad"))
    learn = {e.model_id for e in split["learn"]}
    held_out = {e.model_id for e in split["benchmark"]}
    for key in ("meshes", "check_meshes"):
        used = set(provenance[key])
        assert used and used <= learn and not used & held_out, key
