"""The settings fingerprint changes with the config, the seed, the shape model, the CNN weights or
the detector's files, and says which."""

from __future__ import annotations

import dataclasses

from vehrecon_jax.config import Config, load_config
from vehrecon_jax.runs.fingerprint import differences, fingerprint_id, run_fingerprint


def _config(**smc):
    base = Config()
    return dataclasses.replace(base, cnn=dataclasses.replace(base.cnn, weights="none"), **smc)


def test_same_settings_same_id():
    assert fingerprint_id(run_fingerprint(_config())) == fingerprint_id(run_fingerprint(_config()))


def test_seed_and_config_change_it_and_are_named():
    a = run_fingerprint(_config())
    b = run_fingerprint(_config(seed=1))
    assert fingerprint_id(a) != fingerprint_id(b)
    lines = differences(a, b)
    assert "seed: 0 -> 1" in lines and any(line.startswith("config_sha256") for line in lines)


def test_cnn_weights_are_hashed_by_content(tmp_path):
    weights = tmp_path / "w"
    weights.mkdir()
    (weights / "cnn.json").write_text("{}")
    (weights / "weights.msgpack").write_bytes(b"\x00" * 10)
    config = load_config(None, {"cnn": {"weights": str(weights)}})
    first = run_fingerprint(config)["cnn_weights_sha256"]
    (weights / "weights.msgpack").write_bytes(b"\x01" * 10)
    run_fingerprint.cache_clear()
    assert run_fingerprint(config)["cnn_weights_sha256"] != first


def test_shape_model_is_hashed(tmp_path):
    asset = tmp_path / "m.npz"
    asset.write_bytes(b"model")
    config = load_config(None, {"shape": {"asm_path": str(asset)}})
    components = run_fingerprint(config)
    assert components["shape_model_sha256"] and components["code_version"]


def test_detector_files_are_hashed_by_content(tmp_path):
    # a verifier, box correction or detections file rewritten at the same path must not let
    # --resume keep frames made with the old one
    correction = tmp_path / "box.json"
    detections = tmp_path / "detections"
    detections.mkdir()
    (detections / "000000.txt").write_text("Car 0 0 0 1 2 3 4\n")
    correction.write_text('{"offsets": 1}')
    config = load_config(
        None,
        {
            "cnn": {"weights": "none"},
            "detect": {
                "box_correction": str(correction),
                "source": str(detections),
                "appearance_verifier": str(tmp_path / "missing.json"),
            },
        },
    )
    first = run_fingerprint(config)
    files = first["detector_files_sha256"]
    assert set(files) == {"box_correction", "detections", "appearance_verifier"}
    assert files["appearance_verifier"] is None  # missing: the run itself reports it
    correction.write_text('{"offsets": 2}')
    (detections / "000000.txt").write_text("Car 0 0 0 1 2 3 5\n")
    run_fingerprint.cache_clear()
    second = run_fingerprint(config)
    changed = differences(first, second)
    assert fingerprint_id(first) != fingerprint_id(second)
    assert [line.split(":")[0] for line in changed] == ["detector_files_sha256"]
    assert second["detector_files_sha256"]["box_correction"] != files["box_correction"]
    assert second["detector_files_sha256"]["detections"] != files["detections"]


def test_default_detector_reads_no_files():
    assert run_fingerprint(_config())["detector_files_sha256"] == {}
