"""Run folders compared apart from wall times."""

from __future__ import annotations

import json

from vehrecon_jax.runs.compare import tree_differences


def _run(folder, seconds, label="Car 0 0 0\n"):
    (folder / "json").mkdir(parents=True)
    (folder / "label_2").mkdir()
    (folder / "json/1.json").write_text(json.dumps({"vehicles": [1], "timings": {"s": seconds}}))
    (folder / "label_2/1.txt").write_text(label)


def test_timings_do_not_count_results_do(tmp_path):
    _run(tmp_path / "a", 1.0)
    _run(tmp_path / "b", 2.5)
    assert tree_differences(tmp_path / "a", tmp_path / "b") == []
    _run(tmp_path / "c", 1.0, label="Car 1 0 0\n")
    assert tree_differences(tmp_path / "a", tmp_path / "c") == ["differs: label_2/1.txt"]
    (tmp_path / "c/extra.txt").write_text("x")
    assert f"only in {tmp_path / 'c'}: extra.txt" in tree_differences(
        tmp_path / "a", tmp_path / "c"
    )


def test_manifests_compare_without_the_json_hashes_only(tmp_path):
    for name, json_hash, label_hash in (("a", "1" * 64, "2" * 64), ("b", "9" * 64, "2" * 64)):
        folder = tmp_path / name
        (folder / "manifest").mkdir(parents=True)
        files = {"json/1.json": json_hash, "label_2/1.txt": label_hash}
        (folder / "manifest/1.json").write_text(json.dumps({"fingerprint": "f", "files": files}))
    assert tree_differences(tmp_path / "a", tmp_path / "b") == []
    (tmp_path / "b/manifest/1.json").write_text(
        json.dumps({"fingerprint": "f", "files": {"json/1.json": "1" * 64, "label_2/1.txt": "3"}})
    )
    assert tree_differences(tmp_path / "a", tmp_path / "b") == ["differs: manifest/1.json"]
