"""Vehicle detections: boxes and instance masks in the left image (paper, "Detection of vehicles").

- :mod:`~vehrecon_jax.detect.detection`: the :class:`Detection` type.
- :mod:`~vehrecon_jax.detect.from_labels`: boxes from KITTI labels, masks from the 3D box.
- :mod:`~vehrecon_jax.detect.stereo_detector`: a weight-free detector (ground removal + clustering).
- :mod:`~vehrecon_jax.detect.verifier`: a learned check of its clusters (opt-in, beyond the paper).
- :mod:`~vehrecon_jax.detect.mask_rle`: COCO run-length encoding of masks.
- :mod:`~vehrecon_jax.detect.detections_file`: the external file (docs/detections_format.md).
"""
