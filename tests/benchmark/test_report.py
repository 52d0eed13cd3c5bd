"""The generated Markdown section replaces only itself; the line fit is exact on a line."""

from __future__ import annotations

import pytest

from vehrecon_jax.benchmark.report import BEGIN, END, linear_fit, update_markdown


def test_update_markdown_keeps_other_sections(tmp_path):
    path = tmp_path / "benchmarks.md"
    path.write_text("# Benchmarks\n\n## Stereo\n\nkeep me\n", encoding="utf-8")
    update_markdown(path, f"{BEGIN}\nfirst\n{END}\n")
    update_markdown(path, f"{BEGIN}\nsecond\n{END}\n")
    text = path.read_text(encoding="utf-8")
    assert "keep me" in text and "second" in text and "first" not in text
    assert text.count(BEGIN) == 1 and text.count(END) == 1
    assert text.index("## Stereo") < text.index(BEGIN)


def test_update_markdown_keeps_text_after_the_section(tmp_path):
    path = tmp_path / "benchmarks.md"
    path.write_text(f"head\n{BEGIN}\nold\n{END}\ntail\n", encoding="utf-8")
    update_markdown(path, f"{BEGIN}\nnew\n{END}\n")
    assert path.read_text(encoding="utf-8") == f"head\n{BEGIN}\nnew\n{END}\ntail\n"


def test_linear_fit():
    fit = linear_fit([1, 2, 4, 8], [3.0, 5.0, 9.0, 17.0])
    assert fit["slope"] == pytest.approx(2.0)
    assert fit["intercept"] == pytest.approx(1.0)
    assert fit["r2"] == pytest.approx(1.0)
