from __future__ import annotations

import json

import jax

from tests.cnn.tiny import SIZE, TINY
from vehrecon_jax.cli import main
from vehrecon_jax.cnn.checkpoint import save_weights
from vehrecon_jax.cnn.model import init_variables
from vehrecon_jax.shape.templates import TYPE_NAMES

KEYS = (
    "keypoint_pck_0_1",
    "viewpoint_acc_22_5",
    "viewpoint_acc_45",
    "type_top1",
    "type_top2",
    "type_top3",
    "n_crops",
)


def test_eval_cnn_writes_the_validation_figures(tmp_path, capsys):
    weights = tmp_path / "w"
    save_weights(
        weights,
        init_variables(TINY, jax.random.key(0), SIZE),
        TINY,
        SIZE,
        {"type_names": list(TYPE_NAMES), "cnn_config": {"val_template_seed": 1}},
    )
    out = tmp_path / "figures.json"
    assert (
        main(["eval-cnn", "--weights", str(weights), "--json", str(out), "--n-val", "3", "--quiet"])
        == 0
    )
    figures = json.loads(out.read_text())
    assert figures["n_crops"] == 3
    for key in KEYS[:-1]:
        assert 0.0 <= figures[key] <= 1.0
    assert figures["type_top1"] <= figures["type_top2"] <= figures["type_top3"]
    assert json.loads(capsys.readouterr().out)["n_crops"] == 3


def test_eval_cnn_rejects_missing_weights(tmp_path, capsys):
    assert main(["eval-cnn", "--weights", str(tmp_path), "--json", str(tmp_path / "x.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
