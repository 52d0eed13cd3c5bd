"""One stereo frame in, vehicle estimates out: :class:`Reconstructor` chains the stages.

``stereo pair + calib -> disparity -> points -> ground plane -> free-space grid -> detections ->
CNN observations -> per-vehicle Observation -> SMC (all vehicles of the frame batched) ->
front/back check -> estimates`` (the README's data flow; frames and signs:
``docs/conventions.md``). The stages are plain functions (:mod:`~vehrecon_jax.pipeline.stages`,
:mod:`~vehrecon_jax.pipeline.observations`, :mod:`~vehrecon_jax.pipeline.kitti_output`,
:mod:`vehrecon_jax.inference`); this module only orders them and keeps every intermediate in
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
import numpy as np

from vehrecon_jax.config import Config, EnergyConfig, appearance_verifier_path
from vehrecon_jax.data.kitti import Calibration, Label
from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.energy.total import active_terms, energy_terms, make_energy_fn, weighted_sum
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.inference.batching import (
    OBSERVATION_PAD_VALUES,
    OBSERVATION_VARIABLE_AXES,
    infer_vehicles,
    vehicle_terms,
)
from vehrecon_jax.inference.front_back import turn_if_lower
from vehrecon_jax.pipeline import stages
from vehrecon_jax.pipeline.kitti_output import VehicleEstimate, vehicle_estimates
from vehrecon_jax.pipeline.observations import initial_particle_of, vehicle_observation
from vehrecon_jax.shape.model import ShapeModel
from vehrecon_jax.state import VehicleState
from vehrecon_jax.stereo.scene_layout import SceneLayout
from vehrecon_jax.stereo.vehicle_points import VehicleObservation, right_box_from_disparity
from vehrecon_jax.variants import CNN_TERMS

log = logging.getLogger(__name__)

DEFAULT_CONFIG = Config()  # frozen, so one shared default is safe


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


def cnn_in_model_types(cnn, model: ShapeModel, weights_source: str):
    """The CNN with its type distribution re-expressed over the shape model's types by name
    (``type_probs`` are read by index; types the CNN does not know get probability 0).

    Raises:
      InputError: the CNN's types differ and it cannot be re-ordered.
    """
    cnn_types = tuple(getattr(cnn, "type_names", ()) or ())
    if not cnn_types or not model.type_names or cnn_types == tuple(model.type_names):
        return cnn
    if not hasattr(cnn, "with_type_order"):
        raise InputError(
            weights_source,
            f"CNN types {cnn_types} differ from the shape model's "
            f"{tuple(model.type_names)} ([shape].asm_path)",
        )
    unknown = sorted(set(model.type_names) - set(cnn_types))
    if unknown:
        log.info("CNN knows no %s: those types get type probability 0", unknown)
    return cnn.with_type_order(model.type_names)


#: The start of the reason a detection the appearance verifier rejects is skipped for (a
#: frame's JSON marks those ``"rejected": true``: not detector output, unlike the detections
#: skipped for want of points).
REJECTED_BY_VERIFIER = "appearance verifier: "


def _appearance_verifier(config: Config, cnn):
    """The ``[detect] appearance_verifier`` of ``config`` (None when off); it reads the CNN's
    heatmaps, so it needs one."""
    path = appearance_verifier_path(config.detect)
    if path is None:
        return None
    if cnn is None:
        raise InputError(
            "[detect] appearance_verifier",
            f"{path} reads the CNN's heatmaps, but the CNN is off ([cnn] weights); turn the CNN "
            'on or set appearance_verifier = ""',
        )
    from vehrecon_jax.detect.verifier import verifier_for

    verifier = verifier_for(path, config.detect)
    learned = verifier.provenance.get("cnn") or {}
    now = {
        "weights_name": Path(config.cnn.weights_path).name,
        "heatmap_size": config.energy.heatmap_size,
    }
    changed = [
        f"{k}: {learned[k]} -> {v}" for k, v in now.items() if k in learned and learned[k] != v
    ]
    if changed:
        # the heatmap peaks it reads are another network's, or pooled to another size
        log.warning(
            "%s was learned on the heatmaps of another CNN setting (%s): its probabilities may "
            "not mean what they did there",
            path,
            ", ".join(changed),
        )
    return verifier


class Reconstructor:
    """The method with its expensive parts loaded once; call :meth:`reconstruct_frame`.

    Args:
      config: the whole config (stages read their own sections).
      model: the shape model (default: :func:`vehrecon_jax.shape.load_shape_model_from_config`).
      cnn: a CNN predictor with ``predict(left, right, boxes_l, boxes_r, heatmap_size)``, or None
        for no CNN: then the CNN's observations are uninformative (zero heatmaps, uniform
        viewpoint and type distributions), which makes the CNN terms constant.

    Two steps beyond the paper are config switches, so ``config.toml`` records them:
    ``[scene] clear_under_vehicles`` (:func:`~vehrecon_jax.pipeline.stages.free_space_for_prior`)
    and ``[smc] front_back_check`` (:func:`~vehrecon_jax.inference.front_back.turn_if_lower`).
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
        if cnn is not None:
            cnn = cnn_in_model_types(cnn, model, config.cnn.weights_path or "CNN weights")
        self.cnn = cnn
        self.appearance_verifier = _appearance_verifier(config, cnn)
        # the verifier reads the own box's heatmaps only: with test-time crops, the frame asks
        # this one-crop network first and the full one only for the detections it keeps
        self._screening_cnn = None
        if self.appearance_verifier is not None and getattr(cnn, "test_time", None) is not None:
            if cnn.test_time.active:
                from vehrecon_jax.cnn.test_time import TestTimeAugmentation

                self._screening_cnn = cnn.with_test_time(TestTimeAugmentation())
        self.energy_config = energy_config_for(config.energy, has_cnn=cnn is not None)
        self.energy_fn = make_energy_fn(model, self.energy_config)
        energy_config = self.energy_config
        self._terms_fn = jax.jit(jax.vmap(lambda s, o: energy_terms(s, o, model, energy_config)))

    # -- stages (the functions of pipeline.stages with this reconstructor's config) -------------

    def layout(self, left, right, rig: StereoRig, disparity=None) -> SceneLayout:
        return stages.frame_layout(left, right, rig, self.config, disparity)

    def detect(
        self,
        layout: SceneLayout,
        rig: StereoRig,
        labels: Sequence[Label] | None = None,
        detections_path: str | Path | None = None,
        image_shape: tuple[int, int] | None = None,
        labels_source: str | Path | None = None,
    ) -> list[Detection]:
        return stages.detect(
            layout, rig, self.config.detect, labels, detections_path, image_shape, labels_source
        )

    def vehicle_points(
        self, layout: SceneLayout, detections: Sequence[Detection], image_shape
    ) -> tuple[list[int], list[VehicleObservation], list[tuple[int, str]]]:
        return stages.vehicle_points(layout, detections, image_shape, self.config.scene)

    def vehicle_terms(self, states: VehicleState, observations) -> list[dict[str, float]]:
        """Unweighted energy terms of each vehicle's state (leading vehicle axis), in one call
        padded to the sampler's buckets."""
        return vehicle_terms(self._terms_fn, states, observations, self.config.sampler)

    def total_energy(self, terms: dict[str, float]) -> float:
        """The weighted total of one vehicle's unweighted terms (this energy's weights)."""
        return weighted_sum(self.energy_config, terms)

    def predict_cnn(
        self, left, right, rig: StereoRig, layout: SceneLayout, stereo_obs, screening=False
    ) -> list:
        """The CNN's prediction for each vehicle's crops (None each without a CNN).
        ``screening``: the network on the own boxes only, without test-time crops, when the
        appearance verifier is on (its heatmaps are those of the full prediction; its viewpoint
        and type distributions are the own box's)."""
        if self.cnn is None or not stereo_obs:
            return [None] * len(stereo_obs)
        cnn = self._screening_cnn if screening and self._screening_cnn is not None else self.cnn
        return cnn.predict(
            left,
            right,
            np.stack([o.left_box for o in stereo_obs]),
            np.stack([o.right_box for o in stereo_obs]),
            heatmap_size=self.config.energy.heatmap_size,
            disparity=layout.disparity,
            focal_baseline=rig.fx * rig.baseline,
        )

    def correct_boxes(self, layout: SceneLayout, detections, kept, stereo_obs, skipped=()):
        """``[detect] box_correction`` on the detections ``kept`` (indices into ``detections``)
        and on their points' boxes (the right box re-derived from the corrected left one), and
        on the boxes of the ``skipped`` ones (index, reason) that the appearance verifier did
        not reject (skipped for want of points, they still count as the detector's output, as
        in :meth:`detector_output`): returns (detections, stereo_obs, whether any kept box
        moved)."""
        unfitted = [i for i, reason in skipped if not reason.startswith(REJECTED_BY_VERIFIER)]
        detections = list(detections)
        moved = stages.correct_boxes(
            [detections[i] for i in [*kept, *unfitted]],
            layout.cloud.image_shape,
            self.config.detect,
        )
        for index, detection in zip(unfitted, moved[len(kept) :], strict=True):
            detections[index] = detection
        observations, changed = list(stereo_obs), False
        for j, (index, detection) in enumerate(zip(kept, moved[: len(kept)], strict=True)):
            if detection.box == detections[index].box:
                continue
            changed = True
            detections[index] = detection
            obs = observations[j]
            left_box = np.asarray(detection.box, np.float32)
            disparity = layout.disparity[obs.pixels[:, 1], obs.pixels[:, 0]]
            observations[j] = obs._replace(
                left_box=left_box,
                right_box=right_box_from_disparity(left_box, obs.pixels, disparity),
            )
        return detections, observations, changed

    def verify_appearance(self, detections, kept, stereo_obs, predictions, skipped):
        """``[detect] appearance_verifier`` on the detections ``kept`` (indices into
        ``detections``, with their points ``stereo_obs`` and CNN ``predictions``): returns
        (detections, kept, stereo_obs, predictions) with those it keeps, each rescored by its
        probability; the others join ``skipped`` (in place) with the reason. Without an
        appearance verifier everything passes."""
        verifier = self.appearance_verifier
        if verifier is None or not kept:
            return list(detections), list(kept), list(stereo_obs), list(predictions)
        probabilities = stages.verify_appearance(
            [detections[i] for i in kept], predictions, verifier
        )
        detections = list(detections)
        keep = []
        for j, (index, p) in enumerate(zip(kept, probabilities, strict=True)):
            if p is None:
                keep.append(j)
                continue
            detections[index] = dataclasses.replace(detections[index], score=p)
            if p >= verifier.threshold:
                keep.append(j)
            else:
                skipped.append(
                    (index, f"{REJECTED_BY_VERIFIER}p(vehicle) {p:.3f} < {verifier.threshold:.3f}")
                )
        skipped.sort()
        return (
            detections,
            [kept[j] for j in keep],
            [stereo_obs[j] for j in keep],
            [predictions[j] for j in keep],
        )

    def detector_output(self, left, right, rig: StereoRig, layout: SceneLayout, detections):
        """The detections of a frame's detector stage as it ends: ``detections`` less those the
        appearance verifier rejects (it reads a one-crop CNN pass), rescored by it; all of them
        without the verifier; boxes corrected by ``[detect] box_correction`` last. Detections
        without stereo points stay (the frame skips them for want of points, and they count as
        the detector's output, as in ``vehrecon evaluate``)."""
        detections = list(detections)
        if self.appearance_verifier is None:
            return stages.correct_boxes(detections, left.shape[:2], self.config.detect)
        kept, points, skipped = self.vehicle_points(layout, detections, left.shape[:2])
        predictions = self.predict_cnn(left, right, rig, layout, points, screening=True)
        rescored, _, _, _ = self.verify_appearance(detections, kept, points, predictions, skipped)
        rejected = {i for i, reason in skipped if reason.startswith(REJECTED_BY_VERIFIER)}
        kept_detections = [d for i, d in enumerate(rescored) if i not in rejected]
        return stages.correct_boxes(kept_detections, left.shape[:2], self.config.detect)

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
        config = self.config
        rig = calib if isinstance(calib, StereoRig) else calib.rig
        key = jax.random.PRNGKey(config.seed) if key is None else key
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
        if self.appearance_verifier is None:
            detections, stereo_obs, _ = self.correct_boxes(
                layout, detections, kept, stereo_obs, skipped
            )
        timings["detection_s"] = time.perf_counter() - started

        # the CNN, and the appearance verifier on its heatmaps (counted as detection); with
        # test-time crops the verifier reads a one-crop pass and only the kept detections get
        # the full prediction
        started = time.perf_counter()
        screening = self._screening_cnn is not None
        predictions = self.predict_cnn(left, right, rig, layout, stereo_obs, screening)
        timings["cnn_s"] = time.perf_counter() - started
        started = time.perf_counter()
        detections, kept, stereo_obs, predictions = self.verify_appearance(
            detections, kept, stereo_obs, predictions, skipped
        )
        corrected_late = False
        if self.appearance_verifier is not None:  # the verifier read the uncorrected crops
            detections, stereo_obs, corrected_late = self.correct_boxes(
                layout, detections, kept, stereo_obs, skipped
            )
        kept_detections = [detections[i] for i in kept]
        if config.scene.clear_under_vehicles and kept:
            layout = stages.free_space_for_prior(layout, kept_detections, image_shape, config)
        timings["detection_s"] += time.perf_counter() - started
        if (screening or corrected_late) and kept:
            started = time.perf_counter()
            predictions = self.predict_cnn(left, right, rig, layout, stereo_obs)
            timings["cnn_s"] += time.perf_counter() - started

        observations = [
            vehicle_observation(layout, rig, stereo, self.model, config, prediction)
            for stereo, prediction in zip(stereo_obs, predictions, strict=True)
        ]
        initials = [
            initial_particle_of(layout, stereo, self.model, prediction)
            for stereo, prediction in zip(stereo_obs, predictions, strict=True)
        ]

        estimates: list[VehicleEstimate] = []
        started = time.perf_counter()
        if observations:
            result = infer_vehicles(
                key,
                initials,
                observations,
                self.energy_fn,
                config.sampler,
                variable_axes=OBSERVATION_VARIABLE_AXES,
                pad_values=OBSERVATION_PAD_VALUES,
            )
            result = jax.device_get(result)
            terms = self.vehicle_terms(result.estimate, observations)
            turned = [False] * len(observations)
            if config.sampler.front_back_check:
                result, terms, turned = turn_if_lower(
                    result,
                    terms,
                    lambda states: self.vehicle_terms(states, observations),
                    self.total_energy,
                )
            estimates = vehicle_estimates(
                result,
                terms,
                turned,
                kept_detections,
                observations,
                self.model,
                layout.frame,
                rig,
                image_shape,
                typed_by_cnn=self.cnn is not None,
            )
        timings["inference_s"] = time.perf_counter() - started
        return FrameResult(
            layout, rig, detections, observations, estimates, skipped, timings, self.cnn is not None
        )
