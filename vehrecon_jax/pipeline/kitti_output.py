"""A fitted state as the field reads it: the KITTI label row, the model's keypoints, the
per-vehicle record of a frame's JSON (:class:`VehicleEstimate`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from vehrecon_jax.data.kitti import Label
from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.energy.observation import Observation
from vehrecon_jax.geometry.camera import StereoRig, project
from vehrecon_jax.geometry.ground import GroundFrame, vehicle_to_camera
from vehrecon_jax.geometry.label_pose import state_to_label_pose
from vehrecon_jax.inference.estimate import InferenceResult
from vehrecon_jax.shape.model import ShapeModel, synthesize
from vehrecon_jax.state import VehicleState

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
        instead (``[smc] front_back_check``, :mod:`vehrecon_jax.inference.front_back`).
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


def vehicle_estimates(
    result: InferenceResult,
    terms: Sequence[dict[str, float]],
    turned: Sequence[bool],
    detections: Sequence[Detection],
    observations: Sequence[Observation],
    model: ShapeModel,
    frame: GroundFrame,
    rig: StereoRig,
    image_shape: tuple[int, int],
    typed_by_cnn: bool,
) -> list[VehicleEstimate]:
    """One :class:`VehicleEstimate` per vehicle of a frame's inference result (host arrays,
    leading vehicle axis), in detection order.

    The KITTI class is the detection's for label boxes, else "Car"; with a CNN
    (``typed_by_cnn``) and a typed shape model, that of the most probable type
    (:data:`KITTI_CLASS_OF_TYPE`).
    """
    type_names = tuple(model.type_names)
    estimates = []
    for i, detection in enumerate(detections):
        state = VehicleState(*(np.asarray(x[i]) for x in result.estimate))
        type_probs = np.asarray(observations[i].type_probs)
        kitti_class = detection.label if detection.source == "labels" else "Car"
        if typed_by_cnn and type_names:
            kitti_class = KITTI_CLASS_OF_TYPE.get(type_names[int(np.argmax(type_probs))], "Car")
        label, keypoints_c, keypoints_v = estimate_label(
            state, model, frame, rig, image_shape, kitti_class, detection.score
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
                turned=bool(turned[i]),
            )
        )
    return estimates
