"""The notebook entry point and the process-wide cache behind it: one
:class:`~vehrecon_jax.pipeline.frame.Reconstructor` per config and process, so the shape model
and CNN are loaded, and the energy compiled, once (by a notebook, a batch run, each Dask
worker)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vehrecon_jax.config import Config
from vehrecon_jax.data.kitti import Calibration
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.pipeline.frame import DEFAULT_CONFIG, FrameResult, Reconstructor

_RECONSTRUCTORS: dict[Config, Reconstructor] = {}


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
    if config not in _RECONSTRUCTORS:
        _RECONSTRUCTORS[config] = Reconstructor(config, cnn=load_cnn(config))
    return _RECONSTRUCTORS[config]


def reconstructor_count() -> int:
    """How many Reconstructors :func:`reconstructor_for` holds in this process (one per config:
    a distributed run reports it per worker to show that each compiled once)."""
    return len(_RECONSTRUCTORS)


def load_cnn(config: Config):
    """The CNN predictor named by ``config.cnn.weights`` ("shipped": the package's; "" or
    "none": no CNN)."""
    if not config.cnn.enabled:
        return None
    from vehrecon_jax.cnn.infer import CNNPredictor
    from vehrecon_jax.cnn.test_time import TestTimeAugmentation

    path = Path(config.cnn.weights_path)
    if not path.exists():
        raise InputError(path, "CNN weights not found ([cnn].weights)")
    augmentation = TestTimeAugmentation.of_config(config.cnn)
    return CNNPredictor.from_weights(path).with_test_time(augmentation)
