"""Error figures of ``vehrecon evaluate --plots DIR``: where a pose estimator's errors lie.

From the per-vehicle records of :func:`vehrecon_jax.eval.kitti_results.evaluate_pairs`
(``per_vehicle=True``), one curve per prediction folder, for the cars within the moderate level
(easy ones included, as the devkit counts them):

- ``heading_error_histogram.png``: the heading errors in 5 deg bins on 0-180 deg; front/back
  flips (the method's main failure) pile up near 180 deg.
- ``cumulative_errors.png``: the share of matched cars with position error <= t (0-2 m) and with
  heading error <= theta (0-180 deg), with the paper's thresholds marked (0.25, 0.5, 0.75 m; 5,
  10, 22.5 deg).
- ``error_by_distance.png``: median position and heading error per 10 m distance bin, with the
  number of cars per bin.

Figures carry no machine path (titles name the runs only).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

#: Difficulty whose matched cars the figures show.
FIGURE_LEVEL = "moderate"

POSITION_THRESHOLDS_M = (0.25, 0.5, 0.75)
HEADING_THRESHOLDS_DEG = (5.0, 10.0, 22.5)
DISTANCE_BIN_M = 10.0


def _errors(vehicles: Sequence[Mapping], level: str = FIGURE_LEVEL):
    chosen = [v for v in vehicles if v.get(level)]
    position = np.array([v["position_error_m"] for v in chosen], dtype=np.float64)
    heading = np.array([v["heading_error_deg"] for v in chosen], dtype=np.float64)
    distance = np.array([v["distance_m"] for v in chosen], dtype=np.float64)
    return position, heading, distance


def cumulative_share(errors: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Percent of ``errors`` at or below each value of ``grid``."""
    errors = np.sort(np.asarray(errors, dtype=np.float64))
    if errors.size == 0:
        return np.zeros_like(grid, dtype=np.float64)
    return 100.0 * np.searchsorted(errors, grid, side="right") / errors.size


def error_figures(folder: str | Path, runs: Mapping[str, Sequence[Mapping]]) -> list[Path]:
    """Write the three figures (module docstring) for ``runs`` (name -> per-vehicle records)
    into ``folder``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import ScalarFormatter

    from vehrecon_jax.viz import save_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    errors = {name: _errors(vehicles) for name, vehicles in runs.items()}
    colours = {name: plt.get_cmap("tab10")(i % 10) for i, name in enumerate(runs)}
    written = []

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    bins = np.arange(0.0, 180.0 + 5.0, 5.0)
    for name, (_, heading, _) in errors.items():
        ax.hist(
            heading,
            bins=bins,
            histtype="step",
            lw=1.6,
            color=colours[name],
            label=f"{name} (n={heading.size}, >90 deg: {int(np.sum(heading > 90))})",
        )
    ax.axvline(90.0, color="0.5", ls=":", lw=1)
    # linear up to 5 cars, logarithmic above: a few flips stay visible beside hundreds of hits
    ax.set_yscale("symlog", linthresh=5)
    top = max(
        (int(np.histogram(h, bins)[0].max()) for _, h, _ in errors.values() if h.size), default=1
    )
    ax.set_yticks([t for t in (0, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000) if t <= max(top, 2)])
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.set_xlim(0, 180)
    ax.set_xticks(np.arange(0, 181, 30))
    ax.set_xlabel("heading error [deg]")
    ax.set_ylabel("matched cars per 5 deg bin")
    ax.set_title(f"Heading errors ({FIGURE_LEVEL}); flips gather near 180 deg")
    ax.legend(loc="upper center", fontsize=8)
    written.append(folder / "heading_error_histogram.png")
    save_figure(fig, written[-1])

    fig, (ax_t, ax_h) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    grid_t = np.linspace(0.0, 2.0, 401)
    grid_h = np.linspace(0.0, 180.0, 721)
    for name, (position, heading, _) in errors.items():
        ax_t.plot(grid_t, cumulative_share(position, grid_t), color=colours[name], label=name)
        ax_h.plot(grid_h, cumulative_share(heading, grid_h), color=colours[name], label=name)
    for t in POSITION_THRESHOLDS_M:
        ax_t.axvline(t, color="0.6", ls=":", lw=1)
    for t in HEADING_THRESHOLDS_DEG:
        ax_h.axvline(t, color="0.6", ls=":", lw=1)
    ax_h.set_xscale("symlog", linthresh=10)
    ax_h.set_xlim(0, 180)
    ax_h.set_xticks([0, 5, 10, 22.5, 45, 90, 180], ["0", "5", "10", "22.5", "45", "90", "180"])
    for ax, label in ((ax_t, "position error t [m]"), (ax_h, "heading error [deg]")):
        ax.set_ylim(0, 100)
        ax.set_xlabel(label)
        ax.set_ylabel("matched cars with error <= x [%]")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    ax_t.set_title(f"Cumulative position error ({FIGURE_LEVEL})")
    ax_h.set_title(f"Cumulative heading error ({FIGURE_LEVEL})")
    written.append(folder / "cumulative_errors.png")
    save_figure(fig, written[-1])

    fig, (ax_t, ax_h) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    far = max((float(d.max()) for _, _, d in errors.values() if d.size), default=DISTANCE_BIN_M)
    edges = np.arange(0.0, far + DISTANCE_BIN_M, DISTANCE_BIN_M)
    centres = 0.5 * (edges[:-1] + edges[1:])
    width = DISTANCE_BIN_M / (len(errors) + 1)
    for k, (name, (position, heading, distance)) in enumerate(errors.items()):
        index = np.digitize(distance, edges) - 1
        counts = np.array([np.sum(index == b) for b in range(len(centres))])
        med_t = np.array(
            [np.median(position[index == b]) if c else np.nan for b, c in enumerate(counts)]
        )
        med_h = np.array(
            [np.median(heading[index == b]) if c else np.nan for b, c in enumerate(counts)]
        )
        offset = (k - (len(errors) - 1) / 2) * width
        ax_t.bar(centres + offset, med_t, width, color=colours[name], label=name)
        ax_h.bar(centres + offset, med_h, width, color=colours[name], label=name)
        for x, c, value in zip(centres + offset, counts, med_t, strict=True):
            if c:
                ax_t.annotate(str(c), (x, value), ha="center", va="bottom", fontsize=6)
    for ax, label in ((ax_t, "median position error [m]"), (ax_h, "median heading error [deg]")):
        ax.set_xticks(edges)
        ax.set_xlabel("distance from the camera [m] (numbers: cars per bin)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=8)
    ax_t.set_title(f"Position error by distance ({FIGURE_LEVEL})")
    ax_h.set_title(f"Heading error by distance ({FIGURE_LEVEL})")
    written.append(folder / "error_by_distance.png")
    save_figure(fig, written[-1])
    return written
