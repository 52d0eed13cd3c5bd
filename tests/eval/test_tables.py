"""Markdown tables and flat rows of evaluation summaries."""

from __future__ import annotations

from vehrecon_jax.eval.pose import distance_bin_summary, pose_summary
from vehrecon_jax.eval.tables import flat_rows, markdown_report, pose_table, variants_pose_table


def summary(errors_m, errors_deg):
    s = pose_summary(errors_m, errors_deg)
    s.update(recall=100.0, ap=90.0, aos=80.0, os=80.0 / 90.0 * 100)
    s["by_distance"] = distance_bin_summary([7.0] * len(errors_m), errors_m, errors_deg, None)
    return s


def results(errors_m, errors_deg):
    return {d: summary(errors_m, errors_deg) for d in ("easy", "moderate", "hard")}


def test_pose_table_rows_and_missing_values():
    table = pose_table(results([0.1, 0.6], [1.0, 30.0]))
    lines = table.splitlines()
    assert lines[0].startswith("|  | n | recall % | t25 % |")
    assert lines[2] == (
        "| easy | 2 | 100.0 | 50.0 | 50.0 | 100.0 | 50.0 | 50.0 | 50.0 | 50.0 | 0.35 | 0.37 "
        "| 15.5 | 21.5 | 90.00 | 80.00 | 88.89 |"
    )
    empty = pose_table(results([], []))
    assert "| easy | 0 | 100.0 | - | - |" in empty


def test_variants_table_has_one_row_per_variant_and_difficulty():
    table = variants_pose_table({"base": results([0.1], [1.0]), "full": results([0.5], [2.0])})
    body = table.splitlines()[2:]
    assert [row.split(" | ")[:2] for row in body] == [
        ["| easy", "base"],
        ["| easy", "full"],
        ["| moderate", "base"],
        ["| moderate", "full"],
        ["| hard", "base"],
        ["| hard", "full"],
    ]


def test_flat_rows_for_csv():
    rows = flat_rows({"base": results([0.1, 0.3], [1.0, 3.0])})
    assert len(rows) == 3 and rows[0]["variant"] == "base" and rows[0]["difficulty"] == "easy"
    assert rows[0]["t25"] == 50.0 and rows[0]["5-10_n"] == 2 and rows[0][">20_n"] == 0
    assert all(not isinstance(v, list | dict) for row in rows for v in row.values())


def test_markdown_report_has_every_table():
    text = markdown_report(results([0.1], [1.0]))
    for title in ("Tab. PoseResults", "Tab. EvalLongLat", "Tab. ResultsDistance", "EvalShapeKITTI"):
        assert title in text
