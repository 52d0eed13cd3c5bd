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
