"""One rendered frame as a picklable job: draw it from its own seed, label it, write it.

``FrameJob(library, config, training, seed, keypoints_of)(index)`` renders frame ``index`` with
the generator ``default_rng([seed, index])``, so frames do not depend on each other or on the
worker that renders them (``vehrecon synth --workers``, the demo's scenes).
"""

from __future__ import annotations

import numpy as np


class FrameJob:
    """Renders, labels and writes frame ``index``."""

    def __init__(self, library, config, training, seed, keypoints_of):
        self.library, self.config, self.training = library, config, training
        self.seed, self.keypoints_of = seed, keypoints_of

    def __call__(self, index: int) -> tuple[int, int, int]:
        from vehrecon_jax.synth.frame import make_frame
        from vehrecon_jax.synth.labels import frame_labels
        from vehrecon_jax.synth.writer import write_frame

        frame = make_frame(np.random.default_rng([self.seed, index]), self.library, self.config)
        labels, records = frame_labels(frame, self.config.intrinsics)
        write_frame(
            self.training,
            f"{index:06d}",
            frame,
            labels,
            records,
            self.config.intrinsics,
            self.keypoints_of,
        )
        return index, len(frame.vehicles), len(labels)
