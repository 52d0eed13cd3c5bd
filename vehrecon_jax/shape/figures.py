"""Figures of a learned ASM: the paper's ASM figure (mean model and every type mode, crease edges
red, semantic edges blue, mesh black, appearance keypoints green), the usual principal-mode
figure (mean -k sigma, mean, mean +k sigma along each of the first modes) and the
RMSE-vs-components figure ("RMSE of the ASM fitting to the individual considered vehicle
types")."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from vehrecon_jax.data.atomic import atomic_write_bytes
from vehrecon_jax.shape import topology as topo


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw_model(ax, points, title, half_extent, elev=18, azim=35):
    body = points
    for tri in topo.FACES:
        loop = body[np.r_[tri, tri[0]]]
        ax.plot(loop[:, 0], loop[:, 1], loop[:, 2], color="0.15", lw=0.25, alpha=0.5)
    for (a, b), semantic in zip(topo.EDGES, topo.EDGE_SEMANTIC, strict=True):
        seg = body[[a, b]]
        ax.plot(
            seg[:, 0], seg[:, 1], seg[:, 2], color="tab:blue" if semantic else "tab:red", lw=1.4
        )
    app = body[topo.APPEARANCE]
    ax.scatter(app[:, 0], app[:, 1], app[:, 2], color="tab:green", s=7, depthshade=False)
    ax.set_title(title, fontsize=9)
    ax.view_init(elev=elev, azim=azim)
    hx, hy, z = half_extent  # the same box for every panel, so that sizes compare
    ax.set_xlim(-hx, hx)
    ax.set_ylim(-hy, hy)
    ax.set_zlim(0, z)
    ax.set_box_aspect((2 * hx, 2 * hy, z), zoom=1.3)
    ax.set_axis_off()


def _save(fig, path: Path) -> None:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(path, buffer.getvalue())


def modes_figure(path: str | Path, mean, basis, type_names, type_modes, subtitle: str = "") -> None:
    """Mean model and ``M(gamma^tau)`` of every type (paper's ASM figure)."""
    plt = _pyplot()
    n = 1 + len(type_names)
    cols = 4
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(3.4 * cols, 3.0 * rows))
    shapes = [np.asarray(mean)] + [
        np.asarray(mean) + np.tensordot(np.asarray(g), np.asarray(basis), axes=(-1, 0))
        for g in type_modes
    ]
    titles = ["mean"] + [
        f"{t}: gamma=({', '.join(f'{v:+.2f}' for v in g)})"
        for t, g in zip(type_names, type_modes, strict=True)
    ]
    stacked = np.stack(shapes)
    half_extent = (
        float(np.abs(stacked[..., 0]).max()) + 0.05,
        float(np.abs(stacked[..., 1]).max()) + 0.05,
        float(stacked[..., 2].max()) + 0.05,
    )
    for i, (shape, title) in enumerate(zip(shapes, titles, strict=True)):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        _draw_model(ax, shape, title, half_extent)
    fig.suptitle(
        "ASM: mean and type modes (crease red, semantic blue, mesh black, appearance green)"
        + (f"\n{subtitle}" if subtitle else ""),
        fontsize=10,
    )
    _save(fig, Path(path))
    plt.close(fig)


def sigma_modes_figure(
    path: str | Path, mean, basis, k: float = 2.0, n_modes: int = 3, subtitle: str = ""
) -> None:
    """``mean + c * basis[s]`` for c = -k, 0, +k (rows: the first ``n_modes`` modes; ``basis``
    is the pre-scaled ``sigma_s e_s``, so c counts standard deviations of the learning set).

    Each mode is drawn from the side and from above (the views in which length, height, width
    and the roof line change), in one box for all panels so that sizes compare; the
    outline of the mean is repeated in grey under every panel.
    """
    plt = _pyplot()
    mean = np.asarray(mean, dtype=np.float64)
    basis = np.asarray(basis, dtype=np.float64)
    n_modes = min(n_modes, len(basis))
    factors = (-k, 0.0, k)
    shapes = [[mean + c * basis[s] for c in factors] for s in range(n_modes)]
    every = np.concatenate([np.stack(row) for row in shapes]).reshape(-1, 3)
    low, high = every.min(axis=0) - 0.1, every.max(axis=0) + 0.1
    views = (((0, 2), "side: length x, height z"), ((0, 1), "top: length x, width y"))
    fig, axes = plt.subplots(
        n_modes,
        2 * len(factors),
        figsize=(2.4 * 2 * len(factors), 1.45 * n_modes + 0.9),
        squeeze=False,
        layout="constrained",
    )

    def outline(ax, points, i, j, **style):
        for (a, b), semantic in zip(topo.EDGES, topo.EDGE_SEMANTIC, strict=True):
            colour = style.get("color") or ("tab:blue" if semantic else "tab:red")
            ax.plot(points[[a, b], i], points[[a, b], j], color=colour, lw=style.get("lw", 1.1))

    for s in range(n_modes):
        for v, ((i, j), label) in enumerate(views):
            for f, c in enumerate(factors):
                ax = axes[s, v * len(factors) + f]
                outline(ax, mean, i, j, color="0.8", lw=2.2)
                outline(ax, shapes[s][f], i, j)
                ax.set_xlim(low[i], high[i])
                ax.set_ylim(low[j], high[j])
                ax.set_aspect("equal")
                ax.set_xticks([])
                ax.set_yticks([])
                ax.set_title(
                    f"mode {s + 1}: {c:+.0f} sigma" + (f"\n{label}" if s == 0 else ""),
                    fontsize=8,
                )
    fig.suptitle(
        f"ASM principal modes: mean -{k:g} sigma, mean, mean +{k:g} sigma "
        "(crease edges red, semantic edges blue, mean outline grey)"
        + (f"\n{subtitle}" if subtitle else ""),
        fontsize=10,
    )
    _save(fig, Path(path))
    plt.close(fig)


def rmse_figure(path: str | Path, type_names, rmse: np.ndarray, subtitle: str = "") -> None:
    """RMSE (m) of ``M(gamma^tau)`` vs ``m^tau`` as a function of the number of components."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    n = np.arange(1, rmse.shape[1] + 1)
    for name, row in zip(type_names, rmse, strict=True):
        ax.plot(n, row, marker="o", ms=3, label=name)
    ax.set_xlabel("number of principal components n_s")
    ax.set_ylabel("keypoint RMSE of the type mode [m]")
    ax.set_title(
        "RMSE of the ASM fitting to the vehicle types" + (f"\n{subtitle}" if subtitle else ""),
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, Path(path))
    plt.close(fig)


def registration_figure(path: str | Path, items) -> None:
    """Registered templates over their CAD's outer surface: side, front and top views.

    ``items``: iterable of (title, outer-surface points (N, 3), keypoints (K, 3)), all in V.
    """
    plt = _pyplot()
    items = list(items)
    fig, axes = plt.subplots(len(items), 3, figsize=(15, 2.8 * len(items)), squeeze=False)
    views = (
        ((0, 2), 1, "side (x, z), left half"),
        ((1, 2), 0, "front (y, z), front half"),
        ((0, 1), 2, "top (x, y), upper half"),
    )
    for row, (title, points, keypoints) in zip(axes, items, strict=True):
        for ax, ((i, j), cut, label) in zip(row, views, strict=True):
            sel = points[:, cut] > (0.6 if cut == 2 else 0.0)
            ax.scatter(points[sel, i], points[sel, j], s=0.3, c="0.6")
            for (a, b), semantic in zip(topo.EDGES, topo.EDGE_SEMANTIC, strict=True):
                ax.plot(
                    keypoints[[a, b], i],
                    keypoints[[a, b], j],
                    color="tab:blue" if semantic else "tab:red",
                    lw=0.8,
                )
            app = keypoints[topo.APPEARANCE]
            ax.plot(app[:, i], app[:, j], "o", color="tab:green", ms=2.5)
            ax.set_aspect("equal")
            ax.set_title(f"{title}: {label}", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle("Registered templates (wireframe) on the CAD outer surface (grey)", fontsize=10)
    _save(fig, Path(path))
    plt.close(fig)
