"""One stereo frame in, vehicle estimates out: the whole method as a chain of plain stages.

``stereo pair + calib -> disparity -> points -> ground plane -> free-space grid -> detections ->
CNN observations -> per-vehicle Observation -> SMC (all vehicles of the frame batched) ->
estimates`` (the README's data flow; frames and signs: ``docs/conventions.md``). Every stage is
swappable by config (matcher, detector, variant, CNN weights) and every intermediate is kept in
:class:`FrameResult` for debugging and pictures.

:class:`Reconstructor` holds what is expensive to make and safe to reuse across frames: the shape
model, the CNN and the jitted energy (one compilation per shape bucket for a whole run).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.config import Config, EnergyConfig
from vehrecon_jax.data.kitti import Calibration, Label
from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.detect.under_vehicle import ground_under_vehicles
from vehrecon_jax.energy.heatmap import pad_heatmaps
from vehrecon_jax.energy.observation import Observation, freespace_window, make_observation
from vehrecon_jax.energy.total import active_terms, energy_terms, make_energy_fn, weight
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig, project
from vehrecon_jax.geometry.ground import GroundFrame, vehicle_to_camera
from vehrecon_jax.geometry.label_pose import state_to_label_pose
from vehrecon_jax.inference.batching import (
    OBSERVATION_PAD_VALUES,
    OBSERVATION_VARIABLE_AXES,
    infer_vehicles,
    stack_observations,
)
from vehrecon_jax.inference.initialisation import initial_particle
from vehrecon_jax.shape.model import ShapeModel, synthesize
from vehrecon_jax.state import VehicleState
from vehrecon_jax.stereo.freespace import grid_without
from vehrecon_jax.stereo.scene_layout import SceneLayout, scene_layout, scene_layout_from_disparity
from vehrecon_jax.stereo.vehicle_points import (
    NoVehiclePoints,
    VehicleObservation,
    extract_vehicle_points,
)
from vehrecon_jax.variants import CNN_TERMS

log = logging.getLogger(__name__)

DEFAULT_CONFIG = Config()  # frozen, so one shared default is safe

#: Free-space window of the position prior, in cells (48 x 0.25 m = 12 m around the vehicle).
FREESPACE_WINDOW_CELLS = 48


#: KITTI class written for each model type when the type distribution is informative.
KITTI_CLASS_OF_TYPE = {"van": "Van", "truck": "Truck"}


@dataclasses.dataclass
class VehicleEstimate:
    """The reconstruction of one detected vehicle.

    Attributes:
      detection: the detection it was fitted to.
      state: the estimate s = (t, theta, gamma) (NumPy).
      energy: total energy of the estimate; ``terms`` its unweighted terms by name.
      sampled_energy, best_energy: the paper's last-iteration best and the best ever seen.
      type_probs: the type distribution used by the shape prior (uniform without a CNN).
      type_names: names of ``type_probs``' entries.
      keypoints: (K, 3) keypoints of M(s) in C.
      keypoints_v: (K, 3) keypoints of M(gamma) in the vehicle frame V.
      label: the KITTI label row of the estimate (camera-0 frame, as KITTI).
      turned: the sampler's result turned by 180 degrees had the lower energy and was taken
        instead (``[smc] front_back_check``).
    """

    detection: Detection
    state: VehicleState
    energy: float
    terms: dict[str, float]
    sampled_energy: float
    best_energy: float
    type_probs: np.ndarray
    type_names: tuple[str, ...]
    keypoints: np.ndarray
    keypoints_v: np.ndarray
    label: Label
    turned: bool = False

    def to_json(self) -> dict:
        return {
            "t": [float(v) for v in np.asarray(self.state.translation)],
            "theta": float(self.state.heading),
            "gamma": [float(v) for v in np.asarray(self.state.shape)],
            "type_distribution": dict(
                zip(self.type_names, map(float, self.type_probs), strict=True)
            ),
            "energy": self.energy,
            "energy_terms": self.terms,
            "sampled_energy": self.sampled_energy,
            "best_energy_seen": self.best_energy,
            "turned_front_back": self.turned,
            "detection_box": list(self.detection.box),
            "detection_score": self.detection.score,
            "detection_source": self.detection.source,
            "label": {
                "type": self.label.type,
                "alpha": self.label.alpha,
                "bbox": list(self.label.bbox),
                "dimensions_hwl": list(self.label.dimensions),
                "location": list(self.label.location),
                "rotation_y": self.label.rotation_y,
                "score": self.label.score,
            },
        }


@dataclasses.dataclass
class FrameResult:
    """Everything one frame produced, intermediates included.

    ``skipped`` lists (detection index, reason) for detections that could not be fitted (no
    stereo points, ...); ``timings`` holds seconds per stage. ``layout.free_space`` is the grid
    the position prior read: without the ground seen under the detected vehicles when
    ``[scene] clear_under_vehicles`` (the detector ran on the full grid).
    """

    layout: SceneLayout
    rig: StereoRig
    detections: list[Detection]
    observations: list[Observation]
    estimates: list[VehicleEstimate]
    skipped: list[tuple[int, str]]
    timings: dict[str, float]
    cnn_used: bool


def vehicle_dimensions(keypoints_v: np.ndarray) -> tuple[float, float, float]:
    """KITTI (h, w, l) of a model: the extent of its keypoints in V."""
    extent = keypoints_v.max(axis=0) - keypoints_v.min(axis=0)
    return float(extent[2]), float(extent[1]), float(extent[0])


def projected_box(
    rig: StereoRig, keypoints_c: np.ndarray, image_shape: tuple[int, int]
) -> tuple[float, float, float, float]:
    """2D box of the projected model, clipped to the image (KITTI's label_2 box)."""
    uv = np.asarray(project(rig, keypoints_c[keypoints_c[:, 2] > 0.1]))
    if len(uv) == 0:
        return (0.0, 0.0, 0.0, 0.0)
    height, width = image_shape
    u0, v0 = np.clip(uv.min(axis=0), 0, [width - 1, height - 1])
    u1, v1 = np.clip(uv.max(axis=0), 0, [width - 1, height - 1])
    return (float(u0), float(v0), float(u1), float(v1))


def estimate_label(
    state: VehicleState,
    model: ShapeModel,
    frame: GroundFrame,
    rig: StereoRig,
    image_shape: tuple[int, int],
    kitti_class: str,
    score: float,
) -> tuple[Label, np.ndarray, np.ndarray]:
    """The KITTI label of a state, and the model's keypoints in C and in V."""
    keypoints_v = np.asarray(synthesize(model, jnp.asarray(state.shape)), dtype=np.float64)
    translation = np.asarray(state.translation, dtype=np.float64)
    keypoints_c = np.asarray(
        vehicle_to_camera(frame, translation, float(state.heading), keypoints_v), np.float64
    )
    location, rotation_y, alpha = state_to_label_pose(frame, rig, translation, float(state.heading))
    label = Label(
        type=kitti_class,
        truncated=-1.0,
        occluded=-1,
        alpha=alpha,
        bbox=projected_box(rig, keypoints_c, image_shape),
        dimensions=vehicle_dimensions(keypoints_v),
        location=tuple(float(v) for v in location),
        rotation_y=rotation_y,
        score=float(score),
    )
    return label, keypoints_c, keypoints_v


def energy_config_for(energy: EnergyConfig, has_cnn: bool) -> EnergyConfig:
    """The energy section actually used: without a CNN, the CNN terms of the variant are dropped.

    The shape prior stays: with a uniform type distribution it penalises the mean distance to
    all type modes, which is what the paper's prior reduces to without type information.
    """
    if has_cnn:
        return energy
    terms = tuple(t for t in active_terms(energy) if t not in CNN_TERMS)
    if terms != active_terms(energy):
        log.info(
            "no CNN weights: energy terms %s (variant %s without %s)",
            terms,
            energy.variant,
            ", ".join(t for t in active_terms(energy) if t in CNN_TERMS),
        )
    return dataclasses.replace(energy, terms=terms)


class Reconstructor:
    """The method with its expensive parts loaded once; call :meth:`reconstruct_frame`.

    Args:
      config: the whole config (stages read their own sections).
      model: the shape model (default: :func:`vehrecon_jax.shape.load_shape_model_from_config`).
      cnn: a CNN predictor with ``predict(left, right, boxes_l, boxes_r, heatmap_size)``, or None
        for no CNN: then the CNN's observations are uninformative (zero heatmaps, uniform
        viewpoint and type distributions), which makes the CNN terms constant.

    Two steps beyond the paper are config switches, so ``config.toml`` records them:
    ``[scene] clear_under_vehicles`` (:meth:`free_space_for_prior`) and ``[smc]
    front_back_check`` (:meth:`_turn_if_lower`).
    """

    def __init__(
        self,
        config: Config = DEFAULT_CONFIG,
        model: ShapeModel | None = None,
        cnn=None,
    ):
        if model is None:
            from vehrecon_jax.shape import load_shape_model_from_config

            model = load_shape_model_from_config(config.shape)
        self.config = config
        self.model = model
        cnn_types = tuple(getattr(cnn, "type_names", ()) or ())
        if cnn_types and model.type_names and cnn_types != tuple(model.type_names):
            # type_probs are read by index: re-express the CNN's distribution over the shape
            # model's types by name (types the CNN does not know get probability 0)
            if not hasattr(cnn, "with_type_order"):
                raise InputError(
                    config.cnn.weights_path or "CNN weights",
                    f"CNN types {cnn_types} differ from the shape model's "
                    f"{tuple(model.type_names)} ([shape].asm_path)",
                )
            unknown = sorted(set(model.type_names) - set(cnn_types))
            cnn = cnn.with_type_order(model.type_names)
            if unknown:
                log.info("CNN knows no %s: those types get type probability 0", unknown)
        self.cnn = cnn
        self.energy_config = energy_config_for(config.energy, has_cnn=cnn is not None)
        self.energy_fn = make_energy_fn(model, self.energy_config)
        energy_config = self.energy_config
        self._terms_fn = jax.jit(jax.vmap(lambda s, o: energy_terms(s, o, model, energy_config)))

    # -- stages ---------------------------------------------------------------------------------

    def layout(self, left, right, rig: StereoRig, disparity=None) -> SceneLayout:
        if disparity is not None:
            return scene_layout_from_disparity(
                disparity, rig, self.config.stereo, self.config.scene
            )
        return scene_layout(left, right, rig, self.config.stereo, self.config.scene)

    def detect(
        self,
        layout: SceneLayout,
        rig: StereoRig,
        labels: Sequence[Label] | None = None,
        detections_path: str | Path | None = None,
        image_shape: tuple[int, int] | None = None,
        labels_source: str | Path | None = None,
    ) -> list[Detection]:
        source = self.config.detect.source
        if source == "stereo":
            from vehrecon_jax.detect.stereo_detector import detect_vehicles

            return detect_vehicles(layout, rig, self.config.detect)
        if source == "labels":
            if labels is None:
                raise InputError(None, "detector 'labels' needs the frame's label_2 file")
            from vehrecon_jax.detect.from_labels import detections_from_labels

            return detections_from_labels(
                labels, layout.cloud, rig, self.config.detect, source=str(labels_source or "labels")
            )
        from vehrecon_jax.detect.detections_file import read_detections

        return read_detections(detections_path or source, image_shape)

    def vehicle_points(
        self, layout: SceneLayout, detections: Sequence[Detection], image_shape
    ) -> tuple[list[int], list[VehicleObservation], list[tuple[int, str]]]:
        kept, observations, skipped = [], [], []
        for index, detection in enumerate(detections):
            try:
                observation = extract_vehicle_points(
                    layout.cloud,
                    layout.ground,
                    layout.frame,
                    detection.mask_or_box(image_shape),
                    detection.box,
                    self.config.scene,
                    source=f"detection {index}",
                )
            except NoVehiclePoints as exc:
                skipped.append((index, str(exc)))
                continue
            kept.append(index)
            observations.append(observation)
        return kept, observations, skipped

    def free_space_for_prior(
        self, layout: SceneLayout, detections: Sequence[Detection], image_shape
    ) -> SceneLayout:
        """The layout with the ground points seen under the detected vehicles left out of the
        free-space grid (:mod:`vehrecon_jax.detect.under_vehicle`): the grid the position prior
        reads, and the one :class:`FrameResult` keeps."""
        removed = ground_under_vehicles(
            layout.cloud,
            layout.ground.labels,
            detections,
            image_shape,
            tolerance_px=self.config.stereo.sigma_disparity_px,
            tolerance_m=self.config.scene.cell_size_m,
        )
        if removed.size == 0:
            return layout
        grid = grid_without(
            layout.free_space,
            layout.cloud.points,
            layout.ground.labels,
            layout.frame,
            removed,
            self.config.scene,
        )
        return layout._replace(free_space=grid)

    def observation(
        self, layout: SceneLayout, rig: StereoRig, stereo: VehicleObservation, cnn_prediction=None
    ) -> tuple[Observation, VehicleState]:
        """The energy's Observation and the initial particle s_0^1 of one vehicle."""
        model, cfg = self.model, self.config
        n_types = len(model.type_names) or int(model.type_modes.shape[0])
        cnn_fields = {}
        if cnn_prediction is not None:
            keypoint_heatmaps, wireframe_heatmaps, heatmap_boxes = pad_heatmaps(
                cnn_prediction.keypoint_heatmaps,
                cnn_prediction.wireframe_heatmaps,
                cnn_prediction.heatmap_boxes,
                cfg.energy.heatmap_margin,
            )
            cnn_fields = dict(
                keypoint_heatmaps=keypoint_heatmaps,
                wireframe_heatmaps=wireframe_heatmaps,
                heatmap_boxes=heatmap_boxes,
                viewpoint_probs=cnn_prediction.viewpoint_probs,
                viewpoint_mode=cnn_prediction.viewpoint_mode,
                type_probs=cnn_prediction.type_probs,
            )
        viewpoint_probs = cnn_fields.get("viewpoint_probs", np.ones(360) / 360)
        type_probs = cnn_fields.get("type_probs", np.ones(n_types) / n_types)
        initial = initial_particle(
            stereo.points, viewpoint_probs, type_probs, model.type_modes, ground=layout.frame
        )
        grid = layout.free_space
        rho, unknown, window_origin = freespace_window(
            grid.rho,
            ~np.asarray(grid.known),
            grid.origin,
            float(grid.cell_size),
            np.asarray(initial.translation),
            FREESPACE_WINDOW_CELLS,
        )
        observation = make_observation(
            points=stereo.points,
            point_sigma=stereo.sigma,
            ground=layout.frame,
            camera_height=float(layout.ground.plane.offset),
            rig=rig,
            box_left=stereo.left_box,
            box_right=stereo.right_box,
            max_points=len(stereo.points),
            n_keypoints=int(model.appearance.shape[0]),
            heatmap_size=cfg.energy.heatmap_size,
            freespace_rho=rho,
            freespace_unknown=unknown,
            freespace_origin=window_origin,
            freespace_cell_size=float(grid.cell_size),
            n_types=n_types,
            **cnn_fields,
        )
        return observation, initial

    # -- the frame ------------------------------------------------------------------------------

    def reconstruct_frame(
        self,
        left: np.ndarray,
        right: np.ndarray,
        calib: Calibration | StereoRig,
        *,
        key: jax.Array | None = None,
        labels: Sequence[Label] | None = None,
        detections: Sequence[Detection] | None = None,
        detections_path: str | Path | None = None,
        disparity: np.ndarray | None = None,
        labels_source: str | Path | None = None,
    ) -> FrameResult:
        """Reconstructs every vehicle of one frame.

        Args:
          left, right: the rectified pair (H, W, 3) RGB uint8.
          calib: the frame's calibration (or its stereo rig).
          key: PRNG key of the frame (default ``PRNGKey(config.seed)``); same key, same result.
          labels: the frame's labels (needed by the ``labels`` detector only).
          detections: detections to use instead of running the configured detector.
          detections_path: the frame's detections file (for a file detector over a dataset).
          disparity: a precomputed disparity map instead of running the matcher.
          labels_source: the labels' file, named in errors about its rows.
        """
        if left.shape != right.shape:
            raise InputError(
                None, f"left {left.shape} and right {right.shape} images differ in size"
            )
        rig = calib if isinstance(calib, StereoRig) else calib.rig
        key = jax.random.PRNGKey(self.config.seed) if key is None else key
        image_shape = left.shape[:2]
        timings: dict[str, float] = {}

        started = time.perf_counter()
        layout = self.layout(left, right, rig, disparity)
        timings["scene_layout_s"] = time.perf_counter() - started

        started = time.perf_counter()
        if detections is None:
            detections = self.detect(
                layout, rig, labels, detections_path, image_shape, labels_source
            )
        detections = list(detections)
        kept, stereo_obs, skipped = self.vehicle_points(layout, detections, image_shape)
        if self.config.scene.clear_under_vehicles and kept:
            layout = self.free_space_for_prior(layout, [detections[i] for i in kept], image_shape)
        timings["detection_s"] = time.perf_counter() - started

        started = time.perf_counter()
        predictions = [None] * len(kept)
        if self.cnn is not None and kept:
            predictions = self.cnn.predict(
                left,
                right,
                np.stack([o.left_box for o in stereo_obs]),
                np.stack([o.right_box for o in stereo_obs]),
                heatmap_size=self.config.energy.heatmap_size,
                disparity=layout.disparity,
                focal_baseline=rig.fx * rig.baseline,
            )
        timings["cnn_s"] = time.perf_counter() - started

        observations, initials = [], []
        for stereo, prediction in zip(stereo_obs, predictions, strict=True):
            observation, initial = self.observation(layout, rig, stereo, prediction)
            observations.append(observation)
            initials.append(initial)

        estimates: list[VehicleEstimate] = []
        started = time.perf_counter()
        if observations:
            result = infer_vehicles(
                key,
                initials,
                observations,
                self.energy_fn,
                self.config.smc,
                variable_axes=OBSERVATION_VARIABLE_AXES,
                pad_values=OBSERVATION_PAD_VALUES,
            )
            result = jax.device_get(result)
            terms = self._per_vehicle_terms(result.estimate, observations)
            turned = [False] * len(observations)
            if self.config.smc.front_back_check:
                result, terms, turned = self._turn_if_lower(result, terms, observations)
            estimates = self._estimates(
                result, terms, [detections[i] for i in kept], observations, layout, rig, image_shape
            )
            for estimate, was_turned in zip(estimates, turned, strict=True):
                estimate.turned = was_turned
        timings["inference_s"] = time.perf_counter() - started
        return FrameResult(
            layout, rig, detections, observations, estimates, skipped, timings, self.cnn is not None
        )

    def _total(self, terms: dict[str, float]) -> float:
        return float(sum(weight(self.energy_config, name) * v for name, v in terms.items()))

    def _turn_if_lower(self, result, terms, observations):
        """Each estimate against itself turned by 180 degrees (same t and gamma): the lower
        energy wins. The 3D term of a car is nearly symmetric front to back, and the sampler's
        seeds gather in one of the two modes within a few iterations, not always the lower one
        (KITTI 000046 before the free-space fix: 1.053 turned against 1.062,
        ``docs/pipeline/README.md``).
        One extra energy evaluation per vehicle, on the already compiled terms function."""
        estimate = result.estimate
        heading = np.asarray(estimate.heading, dtype=np.float32)
        turned_heading = np.mod(heading.astype(np.float64) + 2 * np.pi, 2 * np.pi) - np.pi
        turned_states = estimate._replace(heading=turned_heading.astype(np.float32))
        turned_terms = self._per_vehicle_terms(turned_states, observations)
        lower = np.array(
            [self._total(b) < self._total(a) for a, b in zip(terms, turned_terms, strict=True)]
        )
        if not lower.any():
            return result, terms, [False] * len(terms)
        new_heading = np.where(lower, turned_states.heading, heading).astype(np.float32)
        energy = np.asarray(result.energy).copy()
        for i in np.flatnonzero(lower):
            energy[i] = self._total(turned_terms[i])
        result = result._replace(estimate=estimate._replace(heading=new_heading), energy=energy)
        terms = [b if flag else a for a, b, flag in zip(terms, turned_terms, lower, strict=True)]
        return result, terms, [bool(flag) for flag in lower]

    def _per_vehicle_terms(self, states: VehicleState, observations) -> list[dict[str, float]]:
        """Unweighted energy terms of each vehicle's estimate, in one call padded to the
        sampler's buckets (as :func:`infer_vehicles` pads), so that it compiles once per
        bucket rather than once per vehicle point count."""
        batch, n_vehicles, n_padded = stack_observations(observations, self.config.smc)
        padded_states = jax.tree_util.tree_map(
            lambda x: np.concatenate([np.asarray(x)] + [np.asarray(x)[:1]] * (n_padded - len(x))),
            states,
        )
        values = jax.device_get(self._terms_fn(padded_states, batch))
        return [{name: float(v[i]) for name, v in values.items()} for i in range(n_vehicles)]

    def _estimates(self, result, terms, detections, observations, layout, rig, image_shape):
        model = self.model
        type_names = tuple(model.type_names)
        estimates = []
        for i, detection in enumerate(detections):
            state = VehicleState(*(np.asarray(x[i]) for x in result.estimate))
            type_probs = np.asarray(observations[i].type_probs)
            kitti_class = detection.label if detection.source == "labels" else "Car"
            if self.cnn is not None and type_names:
                kitti_class = KITTI_CLASS_OF_TYPE.get(type_names[int(np.argmax(type_probs))], "Car")
            label, keypoints_c, keypoints_v = estimate_label(
                state, model, layout.frame, rig, image_shape, kitti_class, detection.score
            )
            estimates.append(
                VehicleEstimate(
                    detection=detection,
                    state=state,
                    energy=float(result.energy[i]),
                    terms=terms[i],
                    sampled_energy=float(result.sampled_energy[i]),
                    best_energy=float(result.best_energy[i]),
                    type_probs=type_probs,
                    type_names=type_names,
                    keypoints=keypoints_c,
                    keypoints_v=keypoints_v,
                    label=label,
                )
            )
        return estimates


_DEFAULT_RECONSTRUCTORS: dict[Config, Reconstructor] = {}


def reconstruct(
    left: np.ndarray,
    right: np.ndarray,
    calib: Calibration | StereoRig,
    config: Config = DEFAULT_CONFIG,
    **kwargs,
) -> FrameResult:
    """Notebook entry point: reconstruct the vehicles of one stereo frame.

    Example::

        import vehrecon_jax
        from vehrecon_jax.data.kitti import read_calib, read_stereo_pair

        left, right = read_stereo_pair("image_2/000046_10.png", "image_3/000046_10.png")
        result = vehrecon_jax.reconstruct(left, right, read_calib("calib/000046.txt"))
        for vehicle in result.estimates:
            print(vehicle.label.location, vehicle.label.rotation_y, vehicle.terms)

    The shape model, CNN and compiled energy are cached per config, so a second call is fast.
    Keyword arguments go to :meth:`Reconstructor.reconstruct_frame`.
    """
    return reconstructor_for(config).reconstruct_frame(left, right, calib, **kwargs)


def reconstructor_for(config: Config) -> Reconstructor:
    """One :class:`Reconstructor` per config and process (shape model, CNN and compiled energy
    are loaded once; repeated runs in one process reuse the compilation)."""
    if config not in _DEFAULT_RECONSTRUCTORS:
        _DEFAULT_RECONSTRUCTORS[config] = Reconstructor(config, cnn=load_cnn(config))
    return _DEFAULT_RECONSTRUCTORS[config]


def reconstructor_count() -> int:
    """How many Reconstructors :func:`reconstructor_for` holds in this process (one per config:
    a distributed run reports it per worker to show that each compiled once)."""
    return len(_DEFAULT_RECONSTRUCTORS)


def load_cnn(config: Config):
    """The CNN predictor named by ``config.cnn.weights`` ("shipped": the package's; "" or
    "none": no CNN)."""
    if not config.cnn.enabled:
        return None
    from vehrecon_jax.cnn.infer import CNNPredictor

    path = Path(config.cnn.weights_path)
    if not path.exists():
        raise InputError(path, "CNN weights not found ([cnn].weights)")
    return CNNPredictor.from_weights(path)
