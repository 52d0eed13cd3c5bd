"""Time per vehicle of the sampler at the paper's settings (2,200 energy evaluations).

For each energy variant: compile time (first call minus a later call) and, over ``--repeats``
later calls, wall time and process CPU time per vehicle (CPU time is the honest figure on a
machine shared with other jobs; on an idle 2-core machine the wall time lies between CPU/2 and
CPU). The workload is one vehicle of ``vehrecon_jax/testing/synthetic_scene.py``: ``--points``
visible surface points, keypoint and wireframe heatmaps of ``--heatmap`` pixels, a 24 x 24
free-space window, the default shape model.

    .venv/bin/python experiments/smc_timing.py --variants base,full --points 2000 --heatmap 28
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import jax
import numpy as np

from vehrecon_jax.config import EnergyConfig, SMCConfig  # noqa: E402
from vehrecon_jax.energy.total import make_energy_fn  # noqa: E402
from vehrecon_jax.inference.estimate import infer_vehicle  # noqa: E402
from vehrecon_jax.inference.smc import energy_evaluations  # noqa: E402
from vehrecon_jax.shape.asset import load_shape_model  # noqa: E402
from vehrecon_jax.testing import synthetic_scene  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", default="base,full")
    parser.add_argument("--points", type=int, default=2000)
    parser.add_argument("--heatmap", type=int, default=28)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()

    synthetic_scene.HEATMAP_SIZE = args.heatmap
    model = load_shape_model()
    scene = synthetic_scene.make_scene(model, 0, n_points=args.points, wireframes=True)
    obs = scene.observation
    initial = synthetic_scene.scene_initial_particle(model, scene)
    config = SMCConfig()
    run = jax.jit(infer_vehicle, static_argnames=("energy_fn", "config"))
    rows = []
    for variant in args.variants.split(","):
        energy_fn = make_energy_fn(model, EnergyConfig(variant=variant))
        started = time.perf_counter()
        jax.block_until_ready(run(jax.random.key(0), initial, energy_fn, obs, config))
        first = time.perf_counter() - started
        walls, cpus = [], []
        for repeat in range(args.repeats):
            wall, cpu = time.perf_counter(), time.process_time()
            jax.block_until_ready(run(jax.random.key(1 + repeat), initial, energy_fn, obs, config))
            walls.append(time.perf_counter() - wall)
            cpus.append(time.process_time() - cpu)
        row = {
            "variant": variant,
            "evaluations": energy_evaluations(config),
            "points": int(obs.n_points),
            "heatmap": args.heatmap,
            "compile_s": round(first - min(walls), 2),
            "wall_s_per_vehicle": round(float(np.median(walls)), 3),
            "cpu_s_per_vehicle": round(float(np.median(cpus)), 3),
            "load_average_1min": round(os.getloadavg()[0], 2),
        }
        rows.append(row)
        print(json.dumps(row))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
