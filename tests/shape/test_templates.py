"""Procedural templates: requested dimensions, paper statistics, type ordering."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.shape import templates


@pytest.mark.parametrize("type_name", templates.TYPE_NAMES)
def test_template_has_requested_dimensions(type_name):
    points = templates.template_keypoints(4.4, 1.85, 1.5, type_name)
    np.testing.assert_allclose(templates.keypoint_dimensions(points), [4.4, 1.85, 1.5], atol=1e-9)
    assert points[:, 2].min() >= 0


def test_exemplar_set_follows_paper_statistics():
    exemplars, labels = templates.template_exemplars()
    assert len(exemplars) == 36 and set(labels) == set(templates.TYPE_NAMES)
    dims = templates.keypoint_dimensions(exemplars)
    for k, name in enumerate(("length", "width", "height")):
        mean, std, hi, lo = templates.PAPER_OVERALL[name]
        assert abs(dims[:, k].mean() - mean) < 0.06, name
        assert abs(dims[:, k].std(ddof=1) - std) < 0.1, name
        assert dims[:, k].min() >= lo - 1e-9 and dims[:, k].max() <= hi + 1e-9, name


def test_exemplar_set_is_deterministic():
    a, la = templates.template_exemplars(3)
    b, lb = templates.template_exemplars(3)
    np.testing.assert_array_equal(a, b)
    assert la == lb
