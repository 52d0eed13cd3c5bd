"""Quick throughput check of the energy terms (particles/s), not a test and not the benchmark.

Workload of issue 5: P = 2000 points, a mesh of about 250 faces (the learned ASM when
``vehrecon_jax.shape.load_shape_model`` is available, else a convex-hull ellipsoid with 250 faces),
200 particles vmapped, float32, CPU. Run:

    .venv/bin/python experiments/energy_timing.py [--particles 200] [--repeats 5] [--terms 3d,...]
        [--grad] [--wide-vectors]

Prints particles per wall-clock second (best of the repeats) and per CPU-second of this process
(which discounts time-slicing with other processes on a shared machine, not cache or memory
contention), plus the load average, so that figures from a busy machine can be read correctly.
``--wide-vectors`` sets ``XLA_FLAGS=--xla_cpu_prefer_vector_width=512`` before JAX starts.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time

if "--wide-vectors" in sys.argv:  # must precede the first import of jax
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_cpu_prefer_vector_width=512"
    ).strip()

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.config import EnergyConfig
from vehrecon_jax.energy import total
from vehrecon_jax.energy.observation import make_observation
from vehrecon_jax.geometry.camera import StereoRig, depth_sigma
from vehrecon_jax.geometry.ground import GroundFrame, vehicle_to_camera
from vehrecon_jax.state import VehicleState


def workload_model():
    try:
        from vehrecon_jax.shape import load_shape_model

        return load_shape_model(), "learned ASM"
    except (ImportError, AttributeError, FileNotFoundError, OSError):
        from vehrecon_jax.testing.models import ellipsoid_model

        return ellipsoid_model(n_vertices=127), "convex-hull ellipsoid (fallback)"


def workload(model, n_points=2000, seed=0, heatmap_size=56):
    rng = np.random.default_rng(seed)
    rig = StereoRig(721.5, 721.5, 609.6, 172.9, 0.54, np.zeros(3))
    frame = GroundFrame.level(1.65)
    t, theta = np.array([12.0, 1.0]), 0.7
    mesh = np.asarray(model.mean)[np.asarray(model.faces)]
    face = rng.integers(0, len(mesh), n_points)
    w = rng.dirichlet(np.ones(3), n_points)
    pts_v = np.einsum("pk,pkd->pd", w, mesh[face]) + rng.normal(0, 0.05, (n_points, 3))
    pts_c = np.asarray(vehicle_to_camera(frame, jnp.asarray(t), theta, jnp.asarray(pts_v)))
    sigma = np.asarray(depth_sigma(rig, pts_c[:, 2]))
    n_kp = int(model.appearance.shape[0])
    hm = rng.uniform(0, 1, (2, n_kp, heatmap_size, heatmap_size))
    wf = rng.uniform(0, 1, (2, 4, heatmap_size, heatmap_size))
    obs = make_observation(
        points=pts_c,
        point_sigma=sigma,
        ground=frame,
        camera_height=1.65,
        rig=rig,
        box_left=[450, 120, 700, 260],
        box_right=[420, 120, 670, 260],
        max_points=n_points,
        keypoint_heatmaps=hm,
        wireframe_heatmaps=wf,
        freespace_rho=rng.uniform(0, 1, (48, 48)),
        freespace_unknown=rng.uniform(0, 1, (48, 48)) < 0.2,
        freespace_origin=(6.0, -5.0),
        viewpoint_probs=rng.uniform(0, 1, 360),
        type_probs=rng.dirichlet(np.ones(model.type_modes.shape[0])),
        n_keypoints=n_kp,
    )
    return obs, t, theta


def particles(n, t, theta, n_s, seed=1):
    key = jax.random.PRNGKey(seed)
    k1, k2, k3 = jax.random.split(key, 3)
    return VehicleState(
        jnp.asarray(t, jnp.float32) + jax.random.uniform(k1, (n, 2), minval=-1.5, maxval=1.5),
        theta + jax.random.uniform(k2, (n,), minval=-np.pi, maxval=np.pi),
        jax.random.uniform(k3, (n, n_s), minval=-3, maxval=3),
    )


def time_fn(fn, *args, repeats):
    """Best wall-clock and best CPU seconds of one call, after a compiling call."""
    jax.block_until_ready(fn(*args))
    best_wall = best_cpu = np.inf
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn(*args))
        best_wall = min(best_wall, time.perf_counter() - wall)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return best_wall, best_cpu


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--terms", default=",".join(total.TERMS))
    parser.add_argument("--grad", action="store_true", help="also time jax.grad of each term")
    parser.add_argument("--wide-vectors", action="store_true", help="prefer 512-bit vectors")
    parser.add_argument("--heatmap-size", type=int, default=56, help="heatmap side in pixels")
    args = parser.parse_args()
    model, name = workload_model()
    obs, t, theta = workload(model, heatmap_size=args.heatmap_size)
    states = particles(args.particles, t, theta, model.n_components)
    cfg = EnergyConfig()
    print(
        f"model: {name}, F={model.faces.shape[0]} faces, K={model.mean.shape[0]} keypoints, "
        f"E={model.edges.shape[0]} edges; P={obs.points.shape[0]}; {args.particles} particles; "
        f"heatmaps {args.heatmap_size}^2, free-space window {obs.freespace_rho.shape}; "
        f"devices {jax.devices()}"
    )
    print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}; load average before: {os.getloadavg()}")
    n = args.particles
    for term_name in args.terms.split(","):
        term = functools.partial(total.TERMS[term_name], cfg=cfg)
        fn = jax.jit(jax.vmap(term, in_axes=(0, None, None)))
        wall, cpu = time_fn(fn, states, obs, model, repeats=args.repeats)
        line = f"{term_name:12s} {n / wall:8.0f} particles/s wall, {n / cpu:8.0f} per CPU-s"
        if args.grad:
            grad = jax.jit(jax.vmap(jax.grad(term), in_axes=(0, None, None)))
            wall, cpu = time_fn(grad, states, obs, model, repeats=args.repeats)
            line += f" | grad {n / wall:8.0f} wall, {n / cpu:8.0f} per CPU-s"
        print(line, flush=True)
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
