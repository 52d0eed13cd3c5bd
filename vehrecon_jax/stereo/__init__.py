"""Scene layout from a rectified stereo pair (paper, "Overview" and "Scene layout").

One concept per module, in data-flow order:

- :mod:`~vehrecon_jax.stereo.disparity`: dense matching (OpenCV SGBM default, ELAS optional).
- :mod:`~vehrecon_jax.stereo.disparity_metrics`: the KITTI D1 metric and density.
- :mod:`~vehrecon_jax.stereo.pointcloud`: triangulation of every valid pixel, with depth sigma.
- :mod:`~vehrecon_jax.stereo.ground_plane`: RANSAC ground plane, ground vs object points.
- :mod:`~vehrecon_jax.stereo.freespace`: the free-space grid map Phi (rho_g per cell).
- :mod:`~vehrecon_jax.stereo.vehicle_points`: per-detection points X_v and left/right boxes.
"""
