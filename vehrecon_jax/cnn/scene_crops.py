"""CNN training crops cut from whole rendered street scenes, boxed as KITTI labels box cars.

The crops of :mod:`vehrecon_jax.cnn.training_data` show the shape model's surface alone, boxed
at the extent of the projected vehicle; the method sees something else: crops of real surfaces in
street scenes, boxed at the visible silhouette by a detector or a label. A network trained on the
former loses most of its viewpoint accuracy on the latter (``docs/results.md``). This module
makes training data in the domain of use:

1. A frame by :func:`vehrecon_jax.synth.frame.make_frame` (the scene renderer of the benchmark:
   street, kerbs, buildings, trees, parked rows and traffic) from the **CAD triangles** of a
   mesh library (the learning part of the split; never the held-out part; optionally also
   template vehicles of :func:`vehrecon_jax.synth.vehicles.template_vehicle_library`, the
   procedural family of the embedded default), left view only, with
   vehicles 4-60 m away, a share of them at any heading (the layout's ``free`` role) so that
   every viewpoint occurs, and the appearance randomised (:data:`~vehrecon_jax.synth.frame.
   TRAINING_LOOK`: paint colours of any hue, glass and light brightness, sun elevation and
   direction, ambient light, sky, exposure, gamma, blur, noise), plus JPEG re-compression of the
   whole frame with probability ``jpeg_probability``.
2. For every vehicle that KITTI would label (at least ``min_visible_pixels`` visible pixels,
   occlusion level at most ``max_occlusion_level``): the box of its visible instance mask (the
   label box of :mod:`vehrecon_jax.synth.labels`, pixel centres, exactly what the ``labels``
   detector hands the CNN), truncated cars included; the crop is the bilinear resize of that box
   (:func:`~vehrecon_jax.cnn.crops.crop_and_resize`).
3. Targets: the registered keypoints of the mesh (:func:`vehrecon_jax.synth.vehicles.
   registered_keypoints_function`) placed with the vehicle, projected into the crop; visible where
   the frame's z-buffer at their own pixel shows them (other vehicles, the scene and the
   vehicle's own near side occlude; a 3x3 neighbourhood, as the crop renderer uses, would mark
   12 % of the far-side keypoints that project onto a silhouette visible) and inside the box;
   wireframe-side maps from the visible pieces of the edges (:func:`~vehrecon_jax.cnn.
   training_data.side_maps`); the viewpoint ``vartheta`` of the true state
   (:func:`~vehrecon_jax.geometry.viewpoint.viewpoint_azimuth`); the type index of the mesh's
   type among the network's types.

Frame ``i`` draws from ``np.random.default_rng([seed, i])`` alone, so a data set is a pure
function of (mesh library, seed, settings, frame range) and can be extended or rendered in
parallel in any order. Crops are stored in shards of ``frames_per_shard`` frames
(``shard_00000.npz``, written atomically), so a run that is stopped loses at most one shard per
worker and ``--resume`` renders only the missing shards.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np

from vehrecon_jax.cnn.crops import crop_and_resize, image_to_crop, pixel_range_box
from vehrecon_jax.cnn.training_data import inside_box, side_maps, zbuffer_visible
from vehrecon_jax.render.rasterizer import project_points
from vehrecon_jax.shape import topology as topo

#: The arrays training reads (the batch layout of :mod:`vehrecon_jax.cnn.augment`, box sizes).
TRAINING_KEYS = (
    "images",
    "wireframe",
    "keypoints",
    "keypoint_visible",
    "viewpoint",
    "type",
    "box_wh",
)
#: Array names of a shard: the training arrays and per-crop records.
SHARD_KEYS = (*TRAINING_KEYS, "distance_m", "truncation", "occlusion_level", "frame")
#: The optional array of shards rendered with ``depth_channel``: (N, S, S) uint8, the encoded
#: relative-depth channel of :mod:`vehrecon_jax.cnn.depth_channel`.
DEPTH_KEY = "depth"


@dataclasses.dataclass(frozen=True)
class SceneCropSettings:
    """How scene crops are made (recorded in the data set's ``manifest.json``).

    Attributes:
      crop_size: S of the S x S crops (the network's input size).
      min_vehicles, max_vehicles: vehicles placed per frame (uniform; fewer when space runs out).
      min_distance_m, max_distance_m: distance of a vehicle's centre from the camera.
      free_heading_probability: share of placements at any heading anywhere on the road.
      min_visible_pixels: a vehicle with fewer visible pixels gives no crop (the synth labels'
        rule for a label row).
      min_box_height_px: smallest label box height that gives a crop.
      max_occlusion_level: KITTI occlusion level 0-3; more occluded vehicles give no crop.
      jpeg_probability, jpeg_quality: JPEG re-compression of the frame before cropping.
      wireframe_sigma: line width of the wireframe targets, a fraction of S (the CNN config's
        ``wireframe_sigma``; keypoint blobs are drawn at training time from the positions).
      randomise: use :data:`~vehrecon_jax.synth.frame.TRAINING_LOOK` (else the benchmark's look).
      depth_channel: also render the right view, match the pair with the pipeline's stereo
        matcher (:func:`vehrecon_jax.stereo.disparity.compute_disparity`, default settings, after
        the same JPEG re-compression as the left view) and store each crop's relative-depth
        channel (:data:`DEPTH_KEY`). The right view draws from the frame's generator, so the
        frames differ from those rendered without it.
      light_layout: :attr:`~vehrecon_jax.synth.frame.SynthConfig.light_layout` (the shipped
        CNN's crops had ``"one_colour"``, the default).
      box_jitter: cut a share ``box_jitter_probability`` of the crops at a box around the label
        box instead, each edge moved by ``box_jitter`` times the box's width (left, right) or
        height (top, bottom) times a standard-normal draw (:func:`~vehrecon_jax.cnn.test_time.
        offset_boxes`), clipped to the image; the targets follow the box (keypoints outside it
        are invisible). At inference the box comes from a detector, not the silhouette (issue
        17: the shipped CNN confuses front and back on 12.1 % of the demo family's detector
        boxes against 4.0 % on its label boxes; docs/results.md, Part 0l). The draws come from
        their own generator, ``default_rng([seed, index, JITTER_STREAM])``, so the frames are
        those rendered without jitter. 0 (the default, the shipped networks' crops): every crop
        at its label box.
      box_jitter_probability: the share of jittered crops (with ``box_jitter > 0``).
      turn_around: render every frame with each vehicle turned round in place
        (:attr:`~vehrecon_jax.synth.frame.SynthConfig.turn_around`): the same frames as without
        it (street, vehicles, look, boxes' jitter draws), every vehicle seen from its other end.
        A folder of these beside the folder of the same seed without it gives each crop its twin
        showing the other end at the same place, size and light, so only the end shown tells the
        viewpoint (issue 17: both shipped CNNs give a far end-on car the same viewpoint whichever
        end it shows; docs/results.md, Part 0l).
      template_parts: how the template vehicles' faces get their parts
        (:data:`vehrecon_jax.synth.TEMPLATE_PARTS`; "geometric", the default, the shipped CNN's
        crops; "topology" for ``cnn_narrow_scene_parts``, docs/results.md Part 0n).
    """

    crop_size: int = 64
    min_vehicles: int = 3
    max_vehicles: int = 10
    min_distance_m: float = 4.0
    max_distance_m: float = 60.0
    free_heading_probability: float = 0.35
    min_visible_pixels: int = 20
    min_box_height_px: float = 10.0
    max_occlusion_level: int = 2
    jpeg_probability: float = 0.5
    jpeg_quality: tuple[int, int] = (30, 95)
    wireframe_sigma: float = 0.012
    randomise: bool = True
    depth_channel: bool = False
    light_layout: str = "one_colour"
    box_jitter: float = 0.0
    box_jitter_probability: float = 0.5
    turn_around: bool = False
    template_parts: str = "geometric"

    def __post_init__(self):
        from vehrecon_jax.synth import TEMPLATE_PARTS

        if self.template_parts not in TEMPLATE_PARTS:
            raise ValueError(
                f"template_parts must be one of {TEMPLATE_PARTS}, got {self.template_parts!r}"
            )
        if not (np.isfinite(self.box_jitter) and self.box_jitter >= 0):
            raise ValueError(f"box_jitter must be finite and >= 0, got {self.box_jitter}")
        if not 0 <= self.box_jitter_probability <= 1:
            raise ValueError(
                f"box_jitter_probability must lie in [0, 1], got {self.box_jitter_probability}"
            )

    def synth_config(self):
        from vehrecon_jax.synth.frame import SynthConfig

        return SynthConfig(
            min_vehicles=self.min_vehicles,
            max_vehicles=self.max_vehicles,
            min_distance=self.min_distance_m,
            max_distance=self.max_distance_m,
            max_along_m=self.max_distance_m,
            free_heading_probability=self.free_heading_probability,
            lidar=False,
            right_view=self.depth_channel,
            light_layout=self.light_layout,
            turn_around=self.turn_around,
        )


#: ``type`` of a crop whose vehicle type is not among the network's classes (e.g. a 'sports'
#: template vehicle for a network of CAD types): it trains keypoints, wireframe and viewpoint, and
#: its type loss is 0 (:func:`type_masks`).
UNKNOWN_TYPE = -1

#: The third seed word of the box-jitter generator (``default_rng([seed, index, JITTER_STREAM])``).
JITTER_STREAM = 17


def type_index(fine_type: str, type_names) -> int:
    """Index of ``fine_type`` among ``type_names``, :data:`UNKNOWN_TYPE` when it is not there."""
    names = list(type_names)
    return names.index(fine_type) if fine_type in names else UNKNOWN_TYPE


def type_masks(types: np.ndarray, n_types: int) -> np.ndarray:
    """(N, T) bool sets of admissible types: one-hot for a known type, all True for
    :data:`UNKNOWN_TYPE` (so that -log p(set) = 0, see :func:`vehrecon_jax.cnn.train.losses`)."""
    types = np.asarray(types)
    masks = np.eye(n_types, dtype=bool)[np.clip(types, 0, None)]
    masks[types == UNKNOWN_TYPE] = True
    return masks


def jpeg_roundtrip(image: np.ndarray, quality: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB through a JPEG encoder and decoder at ``quality``."""
    ok, encoded = cv2.imencode(
        ".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    )
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return cv2.cvtColor(cv2.imdecode(encoded, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def frame_crops(
    index: int,
    seed: int,
    library,
    keypoints_of,
    type_names,
    settings: SceneCropSettings = SceneCropSettings(),
) -> list[dict]:
    """The crops of frame ``index`` (one dict per labelled vehicle, keys of :data:`SHARD_KEYS`).

    Args:
      library: list of :class:`~vehrecon_jax.synth.vehicles.VehicleModel` (CAD meshes).
      keypoints_of: VehicleModel -> (K, 3) registered keypoints in V.
      type_names: the network's type classes; a mesh whose ``fine_type`` is not among them gets
        the type :data:`UNKNOWN_TYPE`.
    """
    from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth_numpy
    from vehrecon_jax.synth.frame import TRAINING_LOOK, FrameLook, make_frame
    from vehrecon_jax.synth.frame import vehicle_vertices_in_camera as to_camera
    from vehrecon_jax.synth.labels import frame_labels

    rng = np.random.default_rng([seed, index])
    config = settings.synth_config()
    look = TRAINING_LOOK if settings.randomise else FrameLook()
    frame = make_frame(rng, library, config, look)
    image, right = frame.left, frame.right
    if settings.jpeg_probability > 0 and rng.random() < settings.jpeg_probability:
        quality = int(rng.integers(*settings.jpeg_quality, endpoint=True))
        image = jpeg_roundtrip(image, quality)
        right = None if right is None else jpeg_roundtrip(right, quality)
    depth_map = None
    if settings.depth_channel:
        from vehrecon_jax.cnn.depth_channel import depth_from_disparity
        from vehrecon_jax.stereo.disparity import compute_disparity

        depth_map = depth_from_disparity(
            compute_disparity(image, right), config.focal * config.baseline
        )
    intrinsics = config.intrinsics
    _, records = frame_labels(frame, intrinsics, settings.min_visible_pixels)
    depth = frame.view_left.depth
    size = settings.crop_size
    height, width = image.shape[:2]
    jitter_rng = np.random.default_rng([seed, index, JITTER_STREAM])
    crops = []
    for vehicle, (vis, row, _location, _ry, _alpha) in zip(frame.vehicles, records, strict=True):
        if row is None or vis.bbox is None or vis.occlusion_level > settings.max_occlusion_level:
            continue
        b = [int(x) for x in vis.bbox]
        if b[3] + 1 - b[1] < settings.min_box_height_px:
            continue
        box = pixel_range_box(b[0], b[1], b[2] + 1, b[3] + 1)
        if settings.box_jitter > 0:
            box = _jittered_label_box(box, jitter_rng, settings, width, height)
        keypoints_v = np.asarray(keypoints_of(vehicle.model), dtype=np.float64)
        keypoints_c = to_camera(frame.ground, vehicle.placement, keypoints_v)
        appearance_c = keypoints_c[topo.APPEARANCE]
        uv = project_points(appearance_c, intrinsics)
        visible = zbuffer_visible(appearance_c, uv, depth, neighbourhood=0) & inside_box(uv, box)
        wire = side_maps(
            keypoints_v,
            keypoints_c,
            intrinsics,
            depth,
            box,
            size,
            settings.wireframe_sigma,
            neighbourhood=0,
        )
        translation = np.asarray(vehicle.placement.translation, dtype=np.float64)
        extra = {}
        if depth_map is not None:
            from vehrecon_jax.cnn.depth_channel import encode, relative_depth_crop

            extra[DEPTH_KEY] = encode(relative_depth_crop(depth_map, box, size))
        crops.append(
            {
                **extra,
                "images": crop_and_resize(image, box, size),
                "wireframe": np.round(wire * 255).astype(np.uint8),
                "keypoints": ((image_to_crop(uv, box, size) + 0.5) / size).astype(np.float32),
                "keypoint_visible": visible,
                "viewpoint": np.float32(
                    viewpoint_azimuth_numpy(translation, vehicle.placement.heading)
                ),
                "type": np.int32(type_index(vehicle.model.fine_type, type_names)),
                "box_wh": np.array([box[2] - box[0], box[3] - box[1]], dtype=np.float32),
                "distance_m": np.float32(np.hypot(*translation)),
                "truncation": np.float32(vis.truncation),
                "occlusion_level": np.int8(vis.occlusion_level),
                "frame": np.int32(index),
            }
        )
    return crops


def _jittered_label_box(box, rng, settings: SceneCropSettings, width: int, height: int):
    """``box`` or, with probability ``settings.box_jitter_probability``, a box around it
    (:attr:`SceneCropSettings.box_jitter`), clipped to the image's pixel extent. Always draws five
    numbers, so a vehicle's box does not depend on the draws of the vehicles before it."""
    from vehrecon_jax.cnn.test_time import offset_boxes

    use, offsets = rng.random() < settings.box_jitter_probability, rng.standard_normal(4)
    if not use:
        return box
    moved = offset_boxes(box, offsets, settings.box_jitter)[0]
    moved[[0, 2]] = np.clip(moved[[0, 2]], -0.5, width - 0.5)
    moved[[1, 3]] = np.clip(moved[[1, 3]], -0.5, height - 0.5)
    if moved[2] - moved[0] < 1 or moved[3] - moved[1] < 1:  # clipped away: keep the label box
        return box
    return moved


def stack_crops(crops: list[dict], size: int, depth: bool = False) -> dict[str, np.ndarray]:
    """The crops of a shard as stacked arrays (empty arrays of the right shapes when none);
    with ``depth``, also :data:`DEPTH_KEY`."""
    if crops:
        keys = (*SHARD_KEYS, DEPTH_KEY) if depth else SHARD_KEYS
        return {key: np.stack([c[key] for c in crops]) for key in keys}
    empty = _empty_crops(size)
    if depth:
        empty[DEPTH_KEY] = np.zeros((0, size, size), np.uint8)
    return empty


def _empty_crops(size: int) -> dict[str, np.ndarray]:
    n_kp = len(topo.APPEARANCE)
    return {
        "images": np.zeros((0, size, size, 3), np.uint8),
        "wireframe": np.zeros((0, size, size, 4), np.uint8),
        "keypoints": np.zeros((0, n_kp, 2), np.float32),
        "keypoint_visible": np.zeros((0, n_kp), bool),
        "viewpoint": np.zeros(0, np.float32),
        "type": np.zeros(0, np.int32),
        "box_wh": np.zeros((0, 2), np.float32),
        "distance_m": np.zeros(0, np.float32),
        "truncation": np.zeros(0, np.float32),
        "occlusion_level": np.zeros(0, np.int8),
        "frame": np.zeros(0, np.int32),
    }


def shard_path(folder: Path, shard: int) -> Path:
    return Path(folder) / f"shard_{shard:05d}.npz"


def write_shard(path: Path, arrays: dict[str, np.ndarray]) -> None:
    from vehrecon_jax.data.atomic import atomic_open

    with atomic_open(path, "wb") as handle:
        np.savez(handle, **arrays)


def load_shards(folder: Path, limit: int | None = None) -> dict[str, np.ndarray]:
    """Every shard of a scene-crop folder, concatenated (in shard order); ``limit`` crops at most.
    :data:`DEPTH_KEY` is included when every shard has it.

    Raises:
      InputError: the folder has no manifest or no shard, or a shard lacks an array.
    """
    from vehrecon_jax.errors import InputError

    folder = Path(folder)
    if not (folder / "manifest.json").is_file():
        raise InputError(folder, "no manifest.json: not a folder written by `vehrecon scene-crops`")
    paths = sorted(folder.glob("shard_*.npz"))
    if not paths:
        raise InputError(folder, "no shard_*.npz: render crops first (`vehrecon scene-crops`)")
    parts = []
    for path in paths:
        with np.load(path) as data:
            missing = [k for k in SHARD_KEYS if k not in data.files]
            if missing:
                raise InputError(path, f"shard lacks the arrays {missing}")
            keys = (*SHARD_KEYS, DEPTH_KEY) if DEPTH_KEY in data.files else SHARD_KEYS
            parts.append({k: data[k] for k in keys})
    keys = set.intersection(*(set(p) for p in parts))
    out = {k: np.concatenate([p[k] for p in parts]) for k in (*SHARD_KEYS, DEPTH_KEY) if k in keys}
    if limit is not None:
        out = {k: v[:limit] for k, v in out.items()}
    return out


def check_crop_folder(
    folder: Path,
    manifest: dict,
    images: np.ndarray,
    type_names,
    input_size,
    types_of: str,
    hint: str = "",
) -> None:
    """InputError unless a crop folder's type classes are ``type_names`` (not checked when None) and
    its crops (``images`` (N, S, S, C)) are ``input_size`` px; ``types_of`` names whose type list
    it must match (e.g. "the weights'"), ``hint`` is appended to that message."""
    from vehrecon_jax.errors import InputError

    types = tuple(manifest.get("type_names", ()))
    if type_names is not None and types != tuple(type_names):
        raise InputError(
            Path(folder) / "manifest.json",
            f"crop types {types} differ from {types_of} {tuple(type_names)}{hint}",
        )
    if images.shape[1] != input_size:
        raise InputError(
            folder, f"crops are {images.shape[1]} px, the network's input {input_size}"
        )


def read_manifest(folder: Path) -> dict:
    return json.loads((Path(folder) / "manifest.json").read_text())
