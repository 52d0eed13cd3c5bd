"""One stereo frame in, vehicle estimates out: the whole method as a chain of plain stages.

- :mod:`~vehrecon_jax.pipeline.stages`: scene layout, detector, vehicle points, the free-space
  grid the position prior reads;
- :mod:`~vehrecon_jax.pipeline.observations`: a vehicle's Observation and initial particle;
- :mod:`~vehrecon_jax.pipeline.kitti_output`: a state as a KITTI label; ``VehicleEstimate``;
- :mod:`~vehrecon_jax.pipeline.frame`: ``Reconstructor`` (the stages in order), ``FrameResult``;
- :mod:`~vehrecon_jax.pipeline.cache`: ``reconstruct(...)``, one Reconstructor per config and
  process.

The inference itself (the sampler, batching over vehicles, the front/back check) is
:mod:`vehrecon_jax.inference`; batch runs over a dataset are :mod:`vehrecon_jax.runs`.
"""

from vehrecon_jax.pipeline.cache import (
    load_cnn,
    reconstruct,
    reconstructor_count,
    reconstructor_for,
)
from vehrecon_jax.pipeline.frame import (
    DEFAULT_CONFIG,
    FrameResult,
    Reconstructor,
    cnn_in_model_types,
    energy_config_for,
)
from vehrecon_jax.pipeline.kitti_output import (
    KITTI_CLASS_OF_TYPE,
    VehicleEstimate,
    estimate_label,
    projected_box,
    vehicle_dimensions,
)
from vehrecon_jax.pipeline.observations import FREESPACE_WINDOW_CELLS, vehicle_observation

__all__ = [
    "DEFAULT_CONFIG",
    "FREESPACE_WINDOW_CELLS",
    "KITTI_CLASS_OF_TYPE",
    "FrameResult",
    "Reconstructor",
    "VehicleEstimate",
    "cnn_in_model_types",
    "energy_config_for",
    "estimate_label",
    "load_cnn",
    "projected_box",
    "reconstruct",
    "reconstructor_count",
    "reconstructor_for",
    "vehicle_dimensions",
    "vehicle_observation",
]
