"""The settings fingerprint changes with the config, the seed, the shape model or the CNN weights,
and says which."""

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
