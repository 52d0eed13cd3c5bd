"""experiments/compare_runs.py: rows per difficulty, run and variant; best values marked."""

from __future__ import annotations

import json

import pytest

from tests.experiments.scripts import load_script


@pytest.fixture(scope="module")
def compare():
    return load_script("compare_runs")


def _evaluation(folder, variant, t25, median_t):
    (folder / "evaluation").mkdir(parents=True, exist_ok=True)
    level = {"n": 10, "recall": 90.0, "t25": t25, "median_t_m": median_t}
    data = {d: dict(level) for d in ("easy", "moderate", "hard")}
    (folder / "evaluation" / f"{variant}.json").write_text(json.dumps(data))


def test_rows_follow_runs_then_variants_and_mark_the_best(compare, tmp_path):
    _evaluation(tmp_path / "a", "base", 40.0, 0.30)
    _evaluation(tmp_path / "a", "full", 50.0, 0.35)
    _evaluation(tmp_path / "b", "full", 45.0, 0.25)
    rows = compare.load_runs(
        [("paper", tmp_path / "a"), ("long", tmp_path / "b")], ["base", "full"]
    )
    assert [(label, variant) for label, variant, _ in rows] == [
        ("paper", "base"),
        ("paper", "full"),
        ("long", "full"),
    ]
    table = compare.compare_table(rows, bold=True).splitlines()
    assert len(table) == 2 + 3 * 3  # header, rule, 3 difficulties x 3 rows
    easy = [line for line in table if line.startswith("| easy |")]
    assert easy[0].startswith("| easy | paper | Base | 10 | 90.0 | 40.0 |")
    assert "| **50.0** |" in easy[1] and "| **0.25** |" in easy[2]  # max t25, min median
    assert "**10**" not in "".join(easy)  # counts are never marked
    assert "| - |" in easy[0]  # a metric the evaluation lacks


def test_bad_arguments_name_the_problem(compare, tmp_path):
    with pytest.raises(Exception, match="LABEL=OUT"):
        compare.parse_run("no-separator")
    with pytest.raises(SystemExit, match="no evaluation"):
        compare.load_runs([("x", tmp_path)], ["base"])
    _evaluation(tmp_path / "c", "base", 1.0, 1.0)
    with pytest.raises(SystemExit, match="none of the variants"):
        compare.load_runs([("x", tmp_path / "c")], ["full"])
