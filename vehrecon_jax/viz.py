"""Pictures people look at: fitted wireframes on the image, a bird's-eye view, a 3D view.

All functions are host-side (NumPy, OpenCV, matplotlib with the Agg backend) and write PNGs
atomically. The wireframe colours follow the paper's ASM figure: crease edges red, semantic edges
blue; edges that the visibility table marks hidden from the current viewpoint are drawn thin.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vehrecon_jax.data.atomic import atomic_write_bytes  # noqa: E402
from vehrecon_jax.energy.freespace import ground_box  # noqa: E402
from vehrecon_jax.geometry.camera import StereoRig, project  # noqa: E402
from vehrecon_jax.geometry.ground import GroundFrame, vehicle_to_camera  # noqa: E402
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth, viewpoint_elevation  # noqa: E402
from vehrecon_jax.shape.model import ShapeModel, synthesize  # noqa: E402
from vehrecon_jax.state import VehicleState  # noqa: E402

CREASE_RGB = (230, 40, 40)
SEMANTIC_RGB = (40, 90, 240)


def model_keypoints_camera(
    model: ShapeModel, frame: GroundFrame, state: VehicleState
) -> np.ndarray:
    """(K, 3) keypoints of ``M(s)`` in C."""
    keypoints_v = synthesize(model, np.asarray(state.shape, np.float32))
    return np.asarray(
        vehicle_to_camera(frame, np.asarray(state.translation), state.heading, keypoints_v)
    )


def visible_edges(model: ShapeModel, state: VehicleState, camera_height: float) -> np.ndarray:
    """(E,) bool from the model's visibility table at the state's viewpoint."""
    azimuth = float(viewpoint_azimuth(np.asarray(state.translation), state.heading))
    elevation = float(viewpoint_elevation(np.asarray(state.translation), camera_height))
    table = np.asarray(model.visibility_edges)
    a = int(np.floor(np.degrees(azimuth))) % table.shape[1]
    e = int(np.argmin(np.abs(np.asarray(model.elevations) - elevation)))
    return table[e, a]


def draw_wireframes(
    image_rgb: np.ndarray,
    rig: StereoRig,
    frame: GroundFrame,
    model: ShapeModel,
    states: Sequence[VehicleState],
    camera_height: float,
    labels: Sequence[str] | None = None,
) -> np.ndarray:
    """Fitted wireframes back-projected onto the left image (the paper's qualitative figures)."""
    canvas = np.ascontiguousarray(image_rgb.copy())
    scale = 2  # sub-pixel line positions (cv2 shift bits)
    edges = np.asarray(model.edges)
    semantic = np.asarray(model.edge_semantic)
    for index, state in enumerate(states):
        points = model_keypoints_camera(model, frame, state)
        if np.any(points[:, 2] <= 0.1):
            continue  # behind the camera: nothing sensible to draw
        uv = np.asarray(project(rig, points)) * (1 << scale)
        visible = visible_edges(model, state, camera_height)
        for (i, j), is_semantic, is_visible in zip(edges, semantic, visible, strict=True):
            colour = SEMANTIC_RGB if is_semantic else CREASE_RGB
            p, q = tuple(int(v) for v in uv[i]), tuple(int(v) for v in uv[j])
            cv2.line(canvas, p, q, colour, 2 if is_visible else 1, cv2.LINE_AA, shift=scale)
        if labels is not None:
            top = uv[np.argmin(uv[:, 1])] / (1 << scale)
            cv2.putText(
                canvas,
                labels[index],
                (int(top[0]) - 20, max(12, int(top[1]) - 6)),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (255, 255, 0),
                1,
                cv2.LINE_AA,
            )
    return canvas


def vehicle_footprint(model: ShapeModel, state: VehicleState) -> np.ndarray:
    """(4, 2) corners in G of the model's box on the ground (M_B, the position prior's box),
    counter-clockwise from the back-right corner: corners 1 and 2 are the front edge."""
    corners, _ = ground_box(state, model)
    return np.asarray(corners, dtype=np.float64)


#: Colours of the figures: chosen to stand out on the free-space map (red-yellow-green).
FITTED_COLOUR = "#1f4fff"
REFERENCE_COLOUR = "#e000e0"


def label_footprint_ground(label, rig: StereoRig, frame: GroundFrame) -> np.ndarray:
    """(4, 2) ground-frame corners of a KITTI label's box bottom (location in camera 0), in
    the devkit's corner order (:func:`vehrecon_jax.eval.box3d_overlap.bev_corners`)."""
    from vehrecon_jax.eval.box3d_overlap import bev_corners

    box = np.array([[*label.location, *label.dimensions, label.rotation_y]], dtype=np.float64)
    xz = bev_corners(box)[0]
    bottom_cam0 = np.column_stack([xz[:, 0], np.full(4, label.location[1]), xz[:, 1]])
    ground = frame.to_ground(bottom_cam0 + np.asarray(rig.offset, dtype=np.float64))
    return np.asarray(ground, dtype=np.float64)[:, :2]


def birds_eye(
    path: str | Path,
    points_ground: np.ndarray | None = None,
    free_space=None,
    footprints: Sequence[np.ndarray] = (),
    reference_footprints: Sequence[np.ndarray] = (),
    title: str = "",
    extent: tuple[float, float, float, float] | None = None,
    names: Sequence[str] = (),
) -> None:
    """Bird's-eye view in G: free-space grid with its colour bar (grey = unknown), stereo points,
    fitted boxes (blue, a dot on the front edge, ``names`` beside them) and reference boxes
    (magenta, dashed) where labels exist, and a legend.

    ``free_space`` is any object with ``rho``, ``known``, ``origin`` and ``cell_size`` (the
    stereo stage's free-space grid). x_G (forward) is drawn upwards, y_G (left) to the left.
    """
    import matplotlib.patheffects as path_effects
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(6.6, 8), dpi=110)
    handles = []
    if free_space is not None:
        rho = np.asarray(free_space.rho, dtype=np.float64)
        known = np.asarray(free_space.known, dtype=bool)
        shown = np.where(known, rho, np.nan)
        ox, oy = (float(v) for v in np.asarray(free_space.origin))
        cell = float(np.asarray(free_space.cell_size))
        nx, ny = rho.shape
        cmap = plt.get_cmap("RdYlGn").with_extremes(bad=(0.82, 0.82, 0.82))
        # plot axes: horizontal = -y_G, vertical = x_G
        image = ax.imshow(
            shown,
            origin="lower",
            cmap=cmap,
            vmin=0,
            vmax=1,
            interpolation="nearest",
            extent=(-(oy), -(oy + ny * cell), ox, ox + nx * cell),
            aspect="equal",
            alpha=0.8,
        )
        bar = fig.colorbar(image, ax=ax, fraction=0.04, pad=0.02)
        bar.set_label("free-space value rho per cell (0: occupied, 1: free)")
        handles.append(Patch(color=(0.82, 0.82, 0.82), label="no observation"))
    if points_ground is not None and len(points_ground):
        pts = np.asarray(points_ground)
        step = max(1, len(pts) // 20000)
        ax.scatter(-pts[::step, 1], pts[::step, 0], s=0.3, c="k", alpha=0.35, linewidths=0)
        handles.append(
            Line2D([], [], ls="", marker=".", color="k", alpha=0.5, label="stereo points")
        )
    outline = [path_effects.Stroke(linewidth=3.2, foreground="white"), path_effects.Normal()]
    for corners in reference_footprints:
        closed = np.vstack([corners, corners[:1]])
        ax.plot(
            -closed[:, 1], closed[:, 0], "--", color=REFERENCE_COLOUR, lw=1.6, path_effects=outline
        )
    if len(reference_footprints):
        handles.append(Line2D([], [], ls="--", color=REFERENCE_COLOUR, label="reference boxes"))
    for k, corners in enumerate(footprints):
        closed = np.vstack([corners, corners[:1]])
        ax.plot(-closed[:, 1], closed[:, 0], "-", color=FITTED_COLOUR, lw=1.8, path_effects=outline)
        front = corners[1:3].mean(axis=0)
        ax.plot(-front[1], front[0], "o", color=FITTED_COLOUR, ms=4, mec="white")
        if k < len(names):
            centre = corners.mean(axis=0)
            ax.annotate(
                names[k],
                (-centre[1], centre[0]),
                xytext=(6, 0),
                textcoords="offset points",
                color=FITTED_COLOUR,
                fontsize=8,
                weight="bold",
                path_effects=outline,
            )
    if len(footprints):
        handles.append(
            Line2D(
                [],
                [],
                color=FITTED_COLOUR,
                lw=1.8,
                marker="o",
                markevery=[1],
                label="fitted boxes (dot: front)",
            )
        )
    ax.plot(0, 0, "^", color="k", ms=8)
    handles.append(Line2D([], [], ls="", marker="^", color="k", label="camera"))
    if extent is not None:
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("-y_G (right) [m]")
    ax.set_ylabel("x_G (forward) [m]")
    ax.set_title(title or "Bird's-eye view: free space, points, boxes")
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)
    save_figure(fig, path)


def view_3d(
    path: str | Path,
    points_camera: np.ndarray | None,
    meshes: Sequence[tuple[np.ndarray, np.ndarray]] = (),
    title: str = "",
    names: Sequence[str] = (),
) -> None:
    """Oblique 3D view of the vehicles' points (coloured by height) and fitted meshes (vertices
    in C, faces), cropped to what it shows; one metre is one metre along every axis, and the
    height axis carries only a few ticks so that they stay legible."""
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(9, 6), dpi=110)
    ax = fig.add_subplot(projection="3d")
    # show C with z forward and y down as a right-handed (x, z, -y) scene
    handles = []
    scatter = None
    if points_camera is not None and len(points_camera):
        pts = np.asarray(points_camera)
        step = max(1, len(pts) // 15000)
        scatter = ax.scatter(
            pts[::step, 0],
            pts[::step, 2],
            -pts[::step, 1],
            s=0.4,
            c=-pts[::step, 1],
            cmap="viridis",
            depthshade=False,
        )
    for k, (vertices, faces) in enumerate(meshes):
        v = np.asarray(vertices)[:, [0, 2, 1]] * np.array([1, 1, -1])
        ax.add_collection3d(
            Poly3DCollection(
                v[np.asarray(faces)],
                alpha=0.35,
                facecolor="tab:red",
                edgecolor="darkred",
                linewidths=0.2,
            )
        )
        if k < len(names):
            top = v[np.argmax(v[:, 2])]
            ax.text(top[0], top[1], top[2] + 0.3, names[k], color="darkred", fontsize=8)
    if meshes:
        handles.append(Line2D([], [], color="tab:red", lw=6, alpha=0.5, label="fitted surfaces"))
    shown = [np.asarray(points_camera)] if points_camera is not None and len(points_camera) else []
    shown += [np.asarray(v) for v, _ in meshes]
    if shown:
        every = np.concatenate(shown)[:, [0, 2, 1]] * np.array([1, 1, -1])
        low, high = (
            np.percentile(every, 0.5, axis=0) - 0.5,
            np.percentile(every, 99.5, axis=0) + 0.5,
        )
        for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), low, high, strict=True):
            setter(a, b)
        span = np.maximum(high - low, 0.5)
        ax.set_box_aspect(span, zoom=1.45)
    ax.zaxis.set_major_locator(MaxNLocator(2))
    ax.tick_params(axis="z", labelsize=7, pad=0)
    ax.view_init(elev=28, azim=-62)
    ax.set_xlabel("x_C (right) [m]")
    ax.set_ylabel("z_C (forward) [m]")
    ax.set_zlabel("up [m]", labelpad=-2)
    if scatter is not None:
        bar = fig.colorbar(
            scatter,
            ax=ax,
            orientation="horizontal",
            fraction=0.035,
            pad=0.0,
            shrink=0.45,
            location="bottom",
        )
        bar.set_label("point height -y_C [m] (the camera at 0)")
        handles.append(Line2D([], [], ls="", marker=".", color="tab:green", label="vehicle points"))
    if handles:
        ax.legend(handles=handles, loc="upper left", fontsize=8)
    ax.set_title(title or "Fitted vehicles and their stereo points (oblique view)")
    save_figure(fig, path)


def save_figure(fig, path: str | Path) -> None:
    buffer = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
