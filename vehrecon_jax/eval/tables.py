"""Markdown tables of an evaluation summary, laid out like the paper's tables.

``pose_table`` follows Tab. "PoseResults" (plus recall and the devkit's AP / AOS / OS),
``lateral_longitudinal_table`` Tab. "EvalLongLat", ``distance_table`` Tab. "ResultsDistance"
and ``shape_table`` Tabs. "EvalShapeKITTI" / "EvalShapeIcsens" (dimensions, Velodyne RMSE,
keypoint RMSE) with the type accuracy of Tab. "CategoryClassResults". Missing values (empty
samples) print as ``-``.
"""

from __future__ import annotations

from vehrecon_jax.eval.difficulty import DIFFICULTIES
from vehrecon_jax.markdown import table as markdown_table


def _fmt(value, digits: int) -> str:
    if value is None:
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}f}"


POSE_COLUMNS = (
    ("n", "n", 0),
    ("recall", "recall %", 1),
    ("t25", "t25 %", 1),
    ("t50", "t50 %", 1),
    ("t75", "t75 %", 1),
    ("theta5", "θ5 %", 1),
    ("theta10", "θ10 %", 1),
    ("theta22_5", "θ22.5 %", 1),
    ("t75_theta5", "t75+θ5 %", 1),
    ("median_t_m", "med t [m]", 2),
    ("mad_t_m", "MAD t [m]", 2),
    ("median_theta_deg", "med θ [°]", 1),
    ("mad_theta_deg", "MAD θ [°]", 1),
    ("ap", "AP %", 2),
    ("aos", "AOS %", 2),
    ("os", "OS %", 2),
)


def pose_table(results: dict, label: str = "") -> str:
    header = ["", *[title for _, title, _ in POSE_COLUMNS]]
    rows = [
        [
            f"{label} {d}".strip(),
            *[_fmt(results[d].get(key), digits) for key, _, digits in POSE_COLUMNS],
        ]
        for d in DIFFICULTIES
    ]
    return markdown_table(header, rows)


def variants_pose_table(results_by_variant: dict[str, dict]) -> str:
    """Tab. "PoseResults" proper: per difficulty one row per variant (in the dict's order)."""
    header = ["", "variant", *[title for _, title, _ in POSE_COLUMNS]]
    rows = [
        [d, variant, *[_fmt(results[d].get(key), digits) for key, _, digits in POSE_COLUMNS]]
        for d in DIFFICULTIES
        for variant, results in results_by_variant.items()
    ]
    return markdown_table(header, rows)


def flat_rows(results_by_variant: dict[str, dict]) -> list[dict]:
    """One dict per (variant, difficulty) with every scalar of the summary (for CSV files);
    distance bins become ``<bin>_<key>`` columns.
    """
    rows = []
    for variant, results in results_by_variant.items():
        for d in DIFFICULTIES:
            row = {"variant": variant, "difficulty": d}
            for key, value in results[d].items():
                if key == "by_distance":
                    for entry in value:
                        for bin_key in ("n", "median_t_m", "median_theta_deg"):
                            row[f"{entry['bin']}_{bin_key}"] = entry[bin_key]
                elif not isinstance(value, list | dict):
                    row[key] = value
            rows.append(row)
    return rows


def lateral_longitudinal_table(results: dict) -> str:
    keys = ["t25_lat", "t50_lat", "t75_lat", "t25_lon", "t50_lon", "t75_lon"]
    header = ["%", *keys]
    rows = [[d, *[_fmt(results[d].get(k), 1) for k in keys]] for d in DIFFICULTIES]
    return markdown_table(header, rows)


def distance_table(results: dict) -> str:
    bins = results[DIFFICULTIES[0]]["by_distance"]
    header = ["", "", *[row["bin"] + " m" for row in bins]]

    def span(pair, digits):
        lo, hi = pair
        if lo is None:
            return "-"
        return f">{lo:.{digits}f}" if hi is None else f"{lo:.{digits}f}-{hi:.{digits}f}"

    rows = [["", "σ_x [m]", *[span(row["sigma_x_m"], 2) for row in bins]]]
    for d in DIFFICULTIES:
        by = results[d]["by_distance"]
        rows.append([d, "n", *[str(row["n"]) for row in by]])
        rows.append([d, "ε^θ_Med [°]", *[_fmt(row["median_theta_deg"], 1) for row in by]])
        rows.append([d, "ε_p [m]", *[span(row["perpendicular_m"], 2) for row in by]])
        rows.append([d, "ε^t_Med [m]", *[_fmt(row["median_t_m"], 2) for row in by]])
    return markdown_table(header, rows)


def shape_table(results: dict) -> str:
    keys = [
        ("dim_length_m", "length [m]", 2),
        ("dim_width_m", "width [m]", 2),
        ("dim_height_m", "height [m]", 2),
        ("velodyne_rmse_median_m", "Velodyne median [m]", 2),
        ("velodyne_rmse_mean_m", "Velodyne mean [m]", 2),
        ("velodyne_n", "Velodyne n", 0),
        ("keypoint_rmse_m", "ε_rms^K [m]", 2),
        ("keypoint_n", "keypoint n", 0),
        ("type_top1", "type top-1 %", 1),
        ("type_top2", "top-2 %", 1),
        ("type_top3", "top-3 %", 1),
        ("type_n", "type n", 0),
    ]
    header = ["", *[title for _, title, _ in keys]]
    rows = [[d, *[_fmt(results[d].get(k), digits) for k, _, digits in keys]] for d in DIFFICULTIES]
    return markdown_table(header, rows)


def markdown_report(results: dict) -> str:
    """All four tables with headings."""
    return (
        "\n\n".join(
            [
                "### Pose (Tab. PoseResults) and 2D detection (devkit AP/AOS/OS, R40)",
                pose_table(results),
                "### Lateral / longitudinal position (Tab. EvalLongLat)",
                lateral_longitudinal_table(results),
                "### By distance (Tab. ResultsDistance)",
                distance_table(results),
                "### Shape and type (Tabs. EvalShapeKITTI, EvalShapeIcsens, CategoryClassResults)",
                shape_table(results),
            ]
        )
        + "\n"
    )
