"""Pipe tables: header, rule, rows, cells as given."""

from __future__ import annotations

from vehrecon_jax.markdown import table, table_lines


def test_table_by_hand():
    assert table(["a", "b"], [["1", "2"], ["x", ""]]) == "| a | b |\n|---|---|\n| 1 | 2 |\n| x |  |"


def test_no_rows_is_header_and_rule():
    assert table_lines(["only"], []) == ["| only |", "|---|"]
