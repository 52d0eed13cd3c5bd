"""The machine's limit: analytic FLOP counts per particle and a measured FP32 matmul rate.

FLOPs are counted from the formulas as written in the code (floating-point additions,
subtractions, multiplications and divisions, each 1; an FMA the compiler forms counts 2, as in
the matmul figure). Comparisons, minima, clamps, selects and integer ops are counted separately
as ``other_ops``: they take vector-unit slots too but are not FLOPs, which is why elementwise code
like this cannot reach a matmul's FLOP rate even when it is compute-bound.

3D term (``geometry/triangle.py: _local_distance_sq_xyz`` inside the scan over faces), per
point-face pair: the local coordinates ``u, v, h`` 3 x 6; edge AB: the excess 1, its square
plus ``v^2`` 3; edge BC: ``u - L`` 1, along- and signed-distance dots 3 + 3, excess 1, square
sum 3; edge CA: dots 3 + 3, excess 1, square sum 3; ``h^2 +`` 2: **45 FLOPs**; other ops (a
select-based minimum or maximum, ``geometry/select_minmax.py``, counts 2: compare and blend): 3
clamps (12), the inside test (two minima and a comparison, 5), the boundary minimum (4), the
inside select 1, the running minimum 2: **24**. Per point once: the rigid motion into V
(9 + 6 + 6 = 21 by the explicit formula), the Huber loss and weight (about 8) and the masked sum
(2). Per face once: the local frame (edge lengths, rotation to the longest edge, cross product,
normalisations, ``rows @ A``, C in the frame: about 90).

Wireframe term (``energy/wireframe.py``), per image (2) x heatmap pixel (h w) x edge (E): the
2D point-segment distance ``dx, dy`` 2, ``t`` 4, ``r`` 4, ``|r|^2`` 3, scaling by 1/(2 s^2) 1:
**14 FLOPs**; other ops: the clamp 2, and per side (4) a select and a minimum: **10**. Per image
x pixel x side: ``exp`` (counted as 1 FLOP, it costs ~10-20), the product and square for BC 2,
two sums 2: **5**; per image and pixel the pixel centre 2.
"""

from __future__ import annotations

import statistics
import time

import jax
import jax.numpy as jnp

PAIR_FLOPS_3D = 45
PAIR_OTHER_OPS_3D = 24
POINT_FLOPS_3D = 21 + 8 + 2
FACE_FLOPS_3D = 90

PIXEL_EDGE_FLOPS_WIREFRAME = 14
PIXEL_EDGE_OTHER_OPS_WIREFRAME = 2 + 2 * 4
PIXEL_SIDE_FLOPS_WIREFRAME = 5
PIXEL_FLOPS_WIREFRAME = 2
SIDES = 4
IMAGES = 2


def flops_3d(n_points: int, n_faces: int) -> dict:
    """Analytic FLOPs (and other vector ops) of one E_3D evaluation."""
    pairs = n_points * n_faces
    return {
        "flops": pairs * PAIR_FLOPS_3D + n_points * POINT_FLOPS_3D + n_faces * FACE_FLOPS_3D,
        "other_ops": pairs * PAIR_OTHER_OPS_3D,
        "pairs": pairs,
        "flops_per_pair": PAIR_FLOPS_3D,
    }


def flops_wireframe(n_pixels: int, n_edges: int) -> dict:
    """Analytic FLOPs of one E_W evaluation (``n_pixels`` = h w per heatmap)."""
    pairs = IMAGES * n_pixels * n_edges
    return {
        "flops": pairs * PIXEL_EDGE_FLOPS_WIREFRAME
        + IMAGES * n_pixels * (SIDES * PIXEL_SIDE_FLOPS_WIREFRAME + PIXEL_FLOPS_WIREFRAME),
        "other_ops": pairs * PIXEL_EDGE_OTHER_OPS_WIREFRAME,
        "pairs": pairs,
        "flops_per_pair": PIXEL_EDGE_FLOPS_WIREFRAME,
    }


def matmul_gflops(n: int = 2048, repeats: int = 5) -> dict:
    """Measured FP32 ``jnp.dot`` throughput of an n x n by n x n product (2 n^3 FLOPs)."""
    key_a, key_b = jax.random.split(jax.random.PRNGKey(0))
    a = jax.random.normal(key_a, (n, n), jnp.float32)
    b = jax.random.normal(key_b, (n, n), jnp.float32)
    dot = jax.jit(jnp.dot).lower(a, b).compile()
    jax.block_until_ready(dot(a, b))
    walls, cpus = [], []
    for _ in range(max(1, repeats)):
        wall, cpu = time.perf_counter(), time.process_time()
        jax.block_until_ready(dot(a, b))
        cpus.append(time.process_time() - cpu)
        walls.append(time.perf_counter() - wall)
    seconds = statistics.median(walls)
    best = min(walls)
    flops = 2.0 * n**3
    return {
        "n": n,
        "seconds": seconds,
        "cpu_seconds": statistics.median(cpus),
        "gflops": flops / seconds / 1e9,
        "gflops_best": flops / best / 1e9,
        "repeats": len(walls),
    }
