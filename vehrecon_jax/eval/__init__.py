"""Evaluation: the paper's pose, shape and type metrics, KITTI difficulty, and the devkit's 2D AP,
AOS and orientation score (OS = AOS / AP).

Modules, one concept each:

- :mod:`~vehrecon_jax.eval.difficulty`: KITTI easy/moderate/hard from box height, occlusion and
  truncation.
- :mod:`~vehrecon_jax.eval.detection`: the official 2D AP / AOS with 40 recall positions, as the
  devkit's ``evaluate_object_3d_offline.cpp`` computes them (vans ignored, DontCare areas).
- :mod:`~vehrecon_jax.eval.matching`: one-to-one prediction/ground-truth assignment by 2D IoU
  for the pose metrics (recall reported separately).
- :mod:`~vehrecon_jax.eval.robust`: median and median absolute deviation (k = 1.4826).
- :mod:`~vehrecon_jax.eval.pose`: position and heading errors, t25/t50/t75, theta5/10/22.5,
  lateral/longitudinal split, errors by distance bin with the stereo depth sigma.
- :mod:`~vehrecon_jax.eval.shape`: bounding-box dimension errors, Velodyne-to-surface RMSE,
  keypoint RMSE.
- :mod:`~vehrecon_jax.eval.vehicle_type`: top-k type accuracy and score statistics.
- :mod:`~vehrecon_jax.eval.detector`: the detector's own boxes: recall by level, precision,
  duplicates, 2D AP.
- :mod:`~vehrecon_jax.eval.kitti_results`: a prediction folder against a KITTI-layout root, one
  summary per difficulty; :mod:`~vehrecon_jax.eval.tables` prints it as Markdown.
"""
