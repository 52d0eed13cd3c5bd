from __future__ import annotations

import json

import jax
import numpy as np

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
    weights = _tiny_weights(tmp_path)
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


def _tiny_weights(tmp_path):
    weights = tmp_path / "w"
    save_weights(
        weights,
        init_variables(TINY, jax.random.key(0), SIZE),
        TINY,
        SIZE,
        {"type_names": list(TYPE_NAMES), "cnn_config": {"val_template_seed": 1}},
    )
    return weights


def test_eval_cnn_on_cad_meshes_uses_their_registrations(tmp_path):
    """--cad: crops of the registered CAD vehicles (the registration cache is pre-filled with
    a template's keypoints so the test does not spend seconds registering a box)."""
    import trimesh

    from vehrecon_jax.shape.templates import template_keypoints

    cad = tmp_path / "cad"
    cad.mkdir()
    trimesh.creation.box(extents=(4.5, 1.9, 1.7)).export(cad / "my_suv_01.obj")
    cache = tmp_path / "registrations"
    cache.mkdir()
    keypoints = np.asarray(template_keypoints(4.5, 1.9, 1.7, "SUV"), float)
    record = {"model": "obj/my_suv_01", "type": "SUV", "keypoints_v": keypoints.tolist()}
    (cache / "obj__my_suv_01.json").write_text(json.dumps(record))
    out = tmp_path / "figures.json"
    args = ["eval-cnn", "--weights", str(_tiny_weights(tmp_path)), "--json", str(out)]
    args += ["--cad", str(cad), "--registrations", str(cache), "--n-val", "2", "--quiet"]
    assert main(args) == 0
    figures = json.loads(out.read_text())
    assert figures["n_crops"] == 2 and figures["cad_models"] == ["obj/my_suv_01"]
    assert figures["type_top3"] >= figures["type_top1"]


def test_eval_cnn_rejects_cad_types_unknown_to_the_weights(tmp_path, capsys):
    import trimesh

    cad = tmp_path / "cad"
    cad.mkdir()
    trimesh.creation.box(extents=(4.5, 1.9, 1.7)).export(cad / "bus.obj")
    (cad / "bus.json").write_text('{"type": "bus"}')
    args = ["eval-cnn", "--weights", str(_tiny_weights(tmp_path)), "--json", "x.json"]
    assert main(args + ["--cad", str(cad), "--quiet"]) == 2
    assert "bus" in capsys.readouterr().err
