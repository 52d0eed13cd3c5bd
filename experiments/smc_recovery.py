"""Pose recovery of the sampler on observations generated from the shape model itself.

The scenes of ``vehrecon_jax/testing/synthetic_scene.py`` (seeds 0..N-1), initial particles from
``initial_particle`` with every second heading turned by 180 degrees, all vehicles in one
``infer_vehicles`` call at the paper's settings. Prints, per variant, the position and heading
errors, the estimate's energy and the energy at the true state.

    .venv/bin/python experiments/smc_recovery.py --variants full,base
    .venv/bin/python experiments/smc_recovery.py --variants full --wireframes --refine
    .venv/bin/python experiments/smc_recovery.py --variants full --per-term \
        --terms 3d,keypoint,position,orientation,shape
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np

from vehrecon_jax.config import EnergyConfig, SMCConfig  # noqa: E402
from vehrecon_jax.energy.total import energy_terms, make_energy_fn  # noqa: E402
from vehrecon_jax.inference.smc import wrap_heading  # noqa: E402
from vehrecon_jax.shape.asset import load_shape_model  # noqa: E402
from vehrecon_jax.testing import synthetic_scene  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", default="full,base")
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--wireframes", action="store_true", help="exact-model wireframe maps")
    parser.add_argument("--refine", action="store_true", help="optax refinement of the seeds")
    parser.add_argument("--seed-separation", type=float, default=0.0)
    parser.add_argument("--key", type=int, default=0)
    parser.add_argument("--terms", default="", help="comma-separated term subset (overrides)")
    parser.add_argument(
        "--per-term", action="store_true", help="also each term's value at the estimate and at s*"
    )
    parser.add_argument(
        "--smc",
        default="",
        help="SMCConfig overrides, e.g. n_particles=100,n_iterations=20,shrink=0.8",
    )
    args = parser.parse_args()
    overrides = {}
    for item in filter(None, args.smc.split(",")):
        name, _, value = item.partition("=")
        field = SMCConfig.__dataclass_fields__.get(name)
        if field is None:
            parser.error(f"--smc: SMCConfig has no field {name!r}")
        default = field.default
        overrides[name] = type(default)(value) if not isinstance(default, bool) else value == "true"

    model = load_shape_model()
    scenes = [
        synthetic_scene.make_scene(model, s, wireframes=args.wireframes) for s in range(args.scenes)
    ]
    initials = synthetic_scene.alternating_initial_particles(model, scenes)
    truth_t = np.stack([np.asarray(s.truth.translation) for s in scenes])
    truth_h = np.array([float(s.truth.heading) for s in scenes])
    smc = SMCConfig(
        vehicle_buckets=(args.scenes,),
        vehicle_batch_size=5,
        refine=args.refine,
        seed_separation=args.seed_separation,
        **overrides,
    )
    for variant in args.variants.split(","):
        terms = tuple(t for t in args.terms.split(",") if t)
        energy_fn = make_energy_fn(model, EnergyConfig(variant=variant, terms=terms))
        started = time.perf_counter()
        result = synthetic_scene.infer_scenes(
            jax.random.key(args.key), initials, scenes, energy_fn, smc
        )
        jax.block_until_ready(result)
        seconds = time.perf_counter() - started
        energy = jax.jit(energy_fn)
        t_error = np.linalg.norm(np.asarray(result.estimate.translation) - truth_t, axis=1)
        h_error = np.degrees(np.abs(np.asarray(wrap_heading(result.estimate.heading - truth_h))))
        row = {
            "variant": variant,
            "terms": list(terms),
            "wireframes": args.wireframes,
            "refine": args.refine,
            "smc": overrides,
            "seconds_incl_compile": round(seconds, 1),
            "t_error_m": np.round(t_error.astype(float), 3).tolist(),
            "heading_error_deg": np.round(h_error.astype(float), 1).tolist(),
            "within_0.25m": int(np.sum(t_error < 0.25)),
            "within_0.5m": int(np.sum(t_error < 0.5)),
            "within_5deg": int(np.sum(h_error < 5)),
            "energy": np.round(np.asarray(result.energy, float), 2).tolist(),
            "energy_at_truth": [round(float(energy(s.truth, s.observation)), 2) for s in scenes],
        }
        if args.per_term:  # which terms favour the estimate over s*, and by how much
            cfg = EnergyConfig(variant=variant, terms=terms)
            term_values = jax.jit(lambda s, o, cfg=cfg: energy_terms(s, o, model, cfg))
            estimates = [
                jax.tree.map(lambda x, i=i: x[i], result.estimate) for i in range(len(scenes))
            ]
            truths = [s.truth for s in scenes]
            for key, states in (("terms_at_estimate", estimates), ("terms_at_truth", truths)):
                values = [
                    term_values(st, sc.observation) for st, sc in zip(states, scenes, strict=True)
                ]
                row[key] = {n: [round(float(v[n]), 3) for v in values] for n in values[0]}
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
