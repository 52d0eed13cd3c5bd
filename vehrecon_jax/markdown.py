"""Markdown tables, as every report of the package writes them (GitHub's pipe tables)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence


def table_lines(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """The lines of a pipe table: the header, the ``|---|`` rule, one line per row (cells are
    written as given: format them first)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """:func:`table_lines` joined by newlines (no trailing newline)."""
    return "\n".join(table_lines(header, rows))
