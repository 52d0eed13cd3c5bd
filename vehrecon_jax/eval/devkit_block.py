"""The KITTI devkit's detection block: Car AP for bbox / bev / 3d and AOS, R11 and R40, at the
strict (0.7, 0.7, 0.7) and the loose (0.7, 0.5, 0.5) overlaps, printed the way the devkit's
python port prints it (OpenPCDet / mmdetection3d ``get_official_eval_result``), so that
figures can be set beside theirs line by line::

    Car AP@0.70, 0.70, 0.70:
    bbox AP:90.7769, 89.8973, 88.8122
    bev  AP:90.0097, 87.9282, 86.4528
    3d   AP:88.6137, 78.6245, 77.2193
    aos  AP:90.75, 89.71, 88.58
    Car AP_R40@0.70, 0.70, 0.70:
    ...

Columns are easy, moderate, hard. The overlaps are minimum IoUs for bbox, bev and 3d in that
order (the bbox threshold is 0.7 in both blocks, as there). Each figure is
:func:`vehrecon_jax.eval.detection.evaluate_detection` with the metric and overlap of its row.
"""

from __future__ import annotations

from collections.abc import Sequence

from vehrecon_jax.eval.detection import FrameObjects, evaluate_detection
from vehrecon_jax.eval.difficulty import DIFFICULTIES

#: (bbox, bev, 3d) minimum overlaps of the two blocks the devkit's python port prints for Car.
CAR_OVERLAPS = ((0.7, 0.7, 0.7), (0.7, 0.5, 0.5))

#: With fewer counted references than recall positions, R40's i-th position is not recall i/40
#: (each true positive moves one position) and a single object can never score above 0.
R40_MIN_OBJECTS = 40


def devkit_evaluation(
    ground_truth: Sequence[FrameObjects],
    detections: Sequence[FrameObjects],
    class_name: str = "Car",
    overlaps: Sequence[Sequence[float]] = CAR_OVERLAPS,
) -> dict:
    """AP (bbox, bev, 3d) and AOS per difficulty, R40 and R11, for each overlap triple; JSON-ready.

    Returns ``{"class", "n_gt": {difficulty: n}, "blocks": [{"min_overlap": {"bbox", "bev",
    "3d"}, "R40": {"bbox"|"bev"|"3d"|"aos": {difficulty: percent}}, "R11": {...}}]}``; ``aos``
    is None when a detection carries no orientation (alpha -10).
    """
    cache: dict[tuple[str, float, str], object] = {}
    n_gt: dict[str, int] = {}
    blocks = []
    for triple in overlaps:
        block: dict = {
            "min_overlap": dict(zip(("bbox", "bev", "3d"), map(float, triple), strict=True)),
            "R40": {"bbox": {}, "bev": {}, "3d": {}, "aos": {}},
            "R11": {"bbox": {}, "bev": {}, "3d": {}, "aos": {}},
        }
        for metric, min_overlap in block["min_overlap"].items():
            for d in DIFFICULTIES:
                key = (metric, min_overlap, d)
                if key not in cache:
                    cache[key] = evaluate_detection(
                        ground_truth, detections, d, class_name, min_overlap, metric
                    )
                result = cache[key]
                n_gt[d] = result.n_gt
                block["R40"][metric][d] = result.ap
                block["R11"][metric][d] = result.ap_r11
                if metric == "bbox":
                    block["R40"]["aos"][d] = result.aos
                    block["R11"]["aos"][d] = result.aos_r11
        blocks.append(block)
    return {"class": class_name, "n_gt": n_gt, "blocks": blocks}


def devkit_text(evaluation: dict) -> str:
    """The devkit's printout of :func:`devkit_evaluation` (module docstring)."""
    name = evaluation["class"]
    lines = []
    for block in evaluation["blocks"]:
        triple = ", ".join(f"{block['min_overlap'][m]:.2f}" for m in ("bbox", "bev", "3d"))
        for recall, title in (("R11", "AP"), ("R40", "AP_R40")):
            figures = block[recall]
            lines.append(f"{name} {title}@{triple}:")
            for metric, label in (("bbox", "bbox"), ("bev", "bev "), ("3d", "3d  ")):
                values = ", ".join(f"{figures[metric][d]:.4f}" for d in DIFFICULTIES)
                lines.append(f"{label} AP:{values}")
            if all(figures["aos"][d] is not None for d in DIFFICULTIES):
                values = ", ".join(f"{figures['aos'][d]:.2f}" for d in DIFFICULTIES)
                lines.append(f"aos  AP:{values}")
    return "\n".join(lines) + "\n"


def few_objects_warnings(evaluation: dict, minimum: int = R40_MIN_OBJECTS) -> list[str]:
    """One line per difficulty with fewer than ``minimum`` counted reference objects."""
    warnings = []
    for d in DIFFICULTIES:
        n = evaluation["n_gt"].get(d, 0)
        if n < minimum:
            reason = (
                "AP is 0 by construction"
                if n <= 1
                else "each true positive advances one of the 40 recall positions, so AP "
                "is not the area under the precision-recall curve"
            )
            warnings.append(
                f"{d}: {n} reference {evaluation['class']} object(s), fewer than {minimum}: "
                f"{reason}; read R40 figures with care"
            )
    return warnings
