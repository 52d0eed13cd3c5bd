"""A tiny architecture and synthetic batches shared by the CNN tests (fast to compile on CPU)."""

from __future__ import annotations

import numpy as np

from vehrecon_jax.cnn.model import Architecture

SIZE = 32
TINY = Architecture(widths=(4, 4, 8, 8, 8), fc_width=8, n_keypoints=36, n_types=7)


def random_batch(n: int, seed: int = 0, size: int = SIZE, n_keypoints: int = 36) -> dict:
    """A batch in the layout of vehrecon_jax.cnn.augment, uint8 images and wireframe maps."""
    rng = np.random.default_rng(seed)
    return {
        "images": rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8),
        "wireframe": rng.integers(0, 256, (n, size, size, 4), dtype=np.uint8),
        "keypoints": rng.uniform(0, 1, (n, n_keypoints, 2)).astype(np.float32),
        "keypoint_visible": rng.uniform(size=(n, n_keypoints)) < 0.6,
        "viewpoint": rng.uniform(0, 2 * np.pi, n).astype(np.float32),
        "type": rng.integers(0, 7, n).astype(np.int32),
        "box_wh": rng.uniform(20, 200, (n, 2)).astype(np.float32),
    }


def tiny_predictor(folder, seed: int = 0, type_names=tuple("abcdefg")):
    """A CNNPredictor of :data:`TINY` with random weights (key ``seed``) saved to ``folder``,
    types ``type_names`` (seven; default ``a`` .. ``g``)."""
    import jax

    from vehrecon_jax.cnn.checkpoint import save_weights
    from vehrecon_jax.cnn.infer import CNNPredictor
    from vehrecon_jax.cnn.model import init_variables

    variables = init_variables(TINY, jax.random.key(seed), SIZE)
    save_weights(folder, variables, TINY, SIZE, {"type_names": list(type_names)})
    return CNNPredictor.from_weights(folder)
