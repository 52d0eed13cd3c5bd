"""The whole benchmark of issue 11 as one function returning a JSON-ready dict.

Stable keys (``docs/benchmarks.md`` is generated from them):

- ``terms.<name>.particles_per_s``: one term alone, ``jit(vmap(term))`` over the workload's
  particles (200), median over repeats after compile and warm-up;
- ``variants.<name>.particles_per_s`` / ``.compile_s`` (the vmapped total energy, compiled ahead
  of time) / ``.seconds_per_vehicle`` (the whole sampler at the paper's settings, n_p = 200,
  n_it = 10, n_b = 10, through ``inference.batching.infer_vehicles`` for one vehicle, as the
  pipeline calls it; ``full_refine`` adds ``SMCConfig.refine``);
- ``baselines.<name>.particles_per_s`` for ``numpy_<term>`` (the float64 references),
  ``trimesh_3d``, ``numpy_vectorised_3d`` and ``jax_broadcast_3d``; ``speedups.*`` the ratios;
- ``limits.*``: analytic FLOPs per particle of the 3D and wireframe terms, the achieved GFLOP/s
  and their fraction of the measured FP32 ``jnp.dot`` rate of the same run;
- ``scaling.points`` / ``scaling.faces`` (3D term) and ``scaling.vehicles`` (seconds per frame);
- ``profile.*``: sub-part timings that say what limits a term or a variant;
- ``frame.*``: scene layout and detection per frame on rendered KITTI-size frames
  (:mod:`~vehrecon_jax.benchmark.frame_stages`);
- ``memory.*``, ``machine``, ``command``, ``targets`` (the issue's must-show figures, measured).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.benchmark import baselines, limits
from vehrecon_jax.benchmark.timing import (
    current_rss_bytes,
    load_average,
    machine_info,
    peak_rss_bytes,
    time_calls,
    time_host_per_item,
    time_jitted,
)
from vehrecon_jax.benchmark.workload import build_workload, particles, with_faces
from vehrecon_jax.config import LONG_SCHEDULE, Config, EnergyConfig, SMCConfig, smc_for_variant
from vehrecon_jax.energy import total
from vehrecon_jax.energy.point_to_mesh import point_to_mesh_huber
from vehrecon_jax.geometry.ground import camera_to_vehicle
from vehrecon_jax.geometry.triangle import nearest_faces, triangle_frames
from vehrecon_jax.shape.model import synthesize
from vehrecon_jax.variants import VARIANT_TERMS, VARIANTS

#: Schema version of the JSON; bump when a key changes meaning.
SCHEMA = 1

#: The issue's must-show figures: (key, description, threshold, "min" or "max").
TARGETS = (
    ("3d_particles_per_s", "3D term at P = 2000, particles/s", 3500.0, "min"),
    ("3d_vs_trimesh", "3D term vs trimesh closest_point + Huber", 100.0, "min"),
    ("3d_vs_numpy_reference", "3D term vs the NumPy float64 reference", 50.0, "min"),
    ("full_particles_per_s", "Full energy, particles/s", 1500.0, "min"),
    ("smc_full_seconds_per_vehicle", "SMC Full, seconds per vehicle", 1.5, "max"),
    (
        "smc_full_long_schedule_seconds_per_vehicle",
        "SMC Full, long schedule (n_p = 100, n_it = 20), seconds per vehicle",
        1.0,
        "max",
    ),
    (
        "detection_seconds_per_frame",
        "Stereo detector with its verifier, seconds per frame (slowest frame; issue 17)",
        1.0,
        "max",
    ),
    (
        "appearance_detection_seconds_per_frame",
        "Stereo detector with the appearance verifier (one-crop CNN pass), seconds per frame "
        "(slowest frame; issue 17)",
        1.0,
        "max",
    ),
)


@dataclasses.dataclass(frozen=True)
class BenchSettings:
    """Sizes and repeats; the defaults are the standard workload of issue 11."""

    n_points: int = 2000
    n_particles: int = 200
    heatmap_size: int = 56
    window: int = 48
    repeats: int = 5
    terms: tuple[str, ...] = tuple(total.TERMS)
    variants: tuple[str, ...] = VARIANTS
    smc: SMCConfig = SMCConfig()
    smc_repeats: int = 3
    smc_budget_s: float = 30.0  # per variant: fewer timed sampler runs when they are slow
    # The same budget spent on a longer schedule (config.LONG_SCHEDULE), for these variants.
    long_schedule: SMCConfig = dataclasses.replace(SMCConfig(), **LONG_SCHEDULE)
    long_schedule_variants: tuple[str, ...] = ("base", "full")
    points_sweep: tuple[int, ...] = (250, 500, 1000, 2000, 4000, 8000)
    faces_sweep: tuple[int, ...] = (59, 118, 236, 472, 944)
    position_window_sweep: tuple[int, ...] = (12, 24, 48)
    vehicles_sweep: tuple[int, ...] = (1, 2, 4, 8)
    # The frame sweep runs the sampler 2 x (1 + 2 + 4 + 8) times; with the Full energy that
    # would not fit the 10 minutes of `make bench` (see docs/benchmarks.md), so it uses base_s.
    vehicles_variant: str = "base_s"
    vehicles_repeats: int = 1
    broadcast_particles: int = 20
    reference_budget_s: float = 20.0
    reference_max_particles: int = 5
    trimesh_particles: int = 20
    matmul_n: int = 2048
    # scene layout and detection timed on rendered frames (benchmark/frame_stages.py)
    frame_stage_frames: int = 3
    frame_stage_repeats: int = 3
    frame_stage_whole_frame: bool = True  # also the whole frame under the package default
    seed: int = 0

    @classmethod
    def quick(cls) -> BenchSettings:
        """The standard workload with fewer repeats and shorter sweeps (development runs)."""
        return cls(
            repeats=2,
            smc_repeats=1,
            points_sweep=(250, 2000, 8000),
            faces_sweep=(59, 236, 944),
            vehicles_sweep=(1, 2),
            reference_budget_s=3.0,
            reference_max_particles=2,
            trimesh_particles=5,
        )

    @classmethod
    def tiny(cls) -> BenchSettings:
        """A seconds-long run for the harness's own tests (not the standard workload)."""
        smc = SMCConfig(
            n_particles=8, n_iterations=1, n_seeds=2, point_buckets=(64,), vehicle_buckets=(1, 2)
        )
        return cls(
            n_points=24,
            n_particles=8,
            heatmap_size=4,
            window=6,
            repeats=1,
            variants=("base", "full"),
            vehicles_variant="base",
            smc=smc,
            smc_repeats=1,
            long_schedule=dataclasses.replace(smc, n_particles=4, n_iterations=2),
            long_schedule_variants=("base",),
            points_sweep=(16, 24),
            faces_sweep=(59, 236),
            position_window_sweep=(4,),
            vehicles_sweep=(1, 2),
            broadcast_particles=4,
            frame_stage_frames=1,
            frame_stage_repeats=1,
            frame_stage_whole_frame=False,
            reference_budget_s=0.0,
            reference_max_particles=1,
            trimesh_particles=2,
            matmul_n=64,
        )

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["smc"] = dataclasses.asdict(self.smc)
        out["long_schedule"] = dataclasses.asdict(self.long_schedule)
        return out


def _log(message: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def vmapped(term: Callable, model, cfg) -> Callable:
    """``(states, obs) -> (n,)``: a term with model and config bound, vmapped over particles."""

    def one(state, obs):
        return term(state, obs, model, cfg)

    return jax.vmap(one, in_axes=(0, None))


def _throughput(timing, n_particles: int) -> dict:
    out = timing.as_dict()
    out["particles_per_s"] = n_particles / timing.seconds
    out["particles_per_cpu_s"] = n_particles / timing.cpu_seconds if timing.cpu_seconds else None
    out["n_particles"] = n_particles
    return out


def _finite(values) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values))))


def bench_terms(workload, settings: BenchSettings, cfg: EnergyConfig) -> tuple[dict, dict]:
    """Every term alone: throughput, compile time, XLA scratch memory; and the JAX values."""
    out, values = {}, {}
    for name in settings.terms:
        fn = vmapped(total.TERMS[name], workload.model, cfg)
        timing = time_jitted(fn, workload.particles, workload.obs, repeats=settings.repeats)
        values[name] = np.asarray(timing.output, np.float64)
        out[name] = _throughput(timing, settings.n_particles)
        out[name]["finite"] = _finite(values[name])
        _log(f"term {name:12s} {out[name]['particles_per_s']:12.0f} particles/s")
    return out, values


def bench_variant_energies(workload, settings: BenchSettings) -> dict:
    """Each variant's total energy (as the sampler calls it), vmapped over the particles."""
    out = {}
    for name in settings.variants:
        energy_fn = total.make_energy_fn(workload.model, EnergyConfig(variant=name))
        fn = jax.vmap(energy_fn, in_axes=(0, None))
        timing = time_jitted(fn, workload.particles, workload.obs, repeats=settings.repeats)
        values = timing.output
        out[name] = _throughput(timing, settings.n_particles)
        out[name]["terms"] = list(VARIANT_TERMS[name])
        out[name]["finite"] = _finite(values)
        _log(
            f"variant {name:12s} {out[name]['particles_per_s']:10.0f} particles/s, "
            f"compile {timing.compile_seconds:.1f} s"
        )
    return out


class EnergyFns:
    """One ``make_energy_fn`` object per variant for the whole run.

    The sampler's jit is keyed on the energy function object (a static argument), so reusing
    it lets the frame sweep share the executables the per-variant runs compiled.
    """

    def __init__(self, model):
        self.model = model
        self._fns = {}

    def __call__(self, variant: str):
        if variant not in self._fns:
            self._fns[variant] = total.make_energy_fn(self.model, EnergyConfig(variant=variant))
        return self._fns[variant]


def _infer(workloads, energy_fn, config: SMCConfig, key):
    from vehrecon_jax.inference.batching import (
        OBSERVATION_PAD_VALUES,
        OBSERVATION_VARIABLE_AXES,
        infer_vehicles,
    )

    initial = [w.particles_initial for w in workloads]
    return infer_vehicles(
        key,
        initial,
        [w.workload.obs for w in workloads],
        energy_fn,
        config,
        variable_axes=OBSERVATION_VARIABLE_AXES,
        pad_values=OBSERVATION_PAD_VALUES,
    )


@dataclasses.dataclass
class _Vehicle:
    workload: object
    particles_initial: object


def _vehicle(workload, seed: int) -> _Vehicle:
    """A vehicle whose initial particle s_0^1 is one uniform draw around the truth."""
    first = particles(workload.truth, 1, jax.random.PRNGKey(1000 + seed))
    return _Vehicle(workload, jax.tree_util.tree_map(lambda x: np.asarray(x[0]), first))


def _time_smc(vehicle, energy_fn, config: SMCConfig, key, settings: BenchSettings) -> dict:
    from vehrecon_jax.inference.smc import energy_evaluations

    timing = time_calls(
        lambda: _infer([vehicle], energy_fn, config, key),
        repeats=settings.smc_repeats,
        warmup=1,
        budget_s=settings.smc_budget_s,
    )
    evaluations = energy_evaluations(config)
    return {
        "seconds_per_vehicle": timing.seconds,
        "cpu_seconds_per_vehicle": timing.cpu_seconds,
        "smc_compile_s": timing.compile_seconds,
        "smc_repeats": timing.repeats,
        "smc_all_seconds": list(timing.all_seconds),
        "energy_evaluations": evaluations,
        "smc_particles_per_s": evaluations / timing.seconds,
        "refine": config.refine,
        "final_energy": float(timing.output.energy[0]),
    }


def bench_smc(workload, settings: BenchSettings, energy_fns: EnergyFns) -> dict:
    """Seconds per vehicle of the whole sampler (paper settings) for each variant; for the
    variants of ``settings.long_schedule_variants`` also under ``settings.long_schedule``
    (key ``long_schedule``, with its ``n_particles`` and ``n_iterations``)."""
    vehicle = _vehicle(workload, settings.seed)
    key = jax.random.PRNGKey(settings.seed + 7)
    out = {}
    for name in settings.variants:
        energy_fn = energy_fns(name)
        smc = smc_for_variant(settings.smc, name)
        out[name] = _time_smc(vehicle, energy_fn, smc, key, settings)
        _log(
            f"smc {name:12s} {out[name]['seconds_per_vehicle']:8.2f} s per vehicle "
            f"(+{out[name]['smc_compile_s']:.1f} s first call)"
        )
        if name in settings.long_schedule_variants:
            long = smc_for_variant(settings.long_schedule, name)
            entry = _time_smc(vehicle, energy_fn, long, key, settings)
            entry.update(n_particles=long.n_particles, n_iterations=long.n_iterations)
            out[name]["long_schedule"] = entry
            _log(
                f"smc {name:12s} {entry['seconds_per_vehicle']:8.2f} s per vehicle, long "
                f"schedule {long.n_particles} x {long.n_iterations} "
                f"(+{entry['smc_compile_s']:.1f} s first call)"
            )
    return out


def bench_baselines(workload, settings: BenchSettings, cfg: EnergyConfig, values: dict) -> dict:
    """The peers, on the same observation and the same particles."""
    out = {}
    model, obs, states = workload.model, workload.obs, workload.particles
    n_available = settings.n_particles
    # The host baselines get NumPy leaves: float() of a jax scalar costs microseconds, which
    # would slow the references' loops several-fold for no reason of their own.
    obs_np = jax.tree_util.tree_map(np.asarray, obs)
    model_np = jax.tree_util.tree_map(np.asarray, model)

    reference = baselines.load_numpy_reference()
    if reference is not None:
        for name in settings.terms:
            computed = []

            def call(index, name=name, computed=computed):
                state = baselines.particle(states, index)
                computed.append(baselines.numpy_reference_term(name, state, obs_np, model_np, cfg))

            timing, peak = time_host_per_item(
                call,
                min(n_available, settings.reference_max_particles),
                settings.reference_budget_s,
            )
            out[f"numpy_{name}"] = _host_entry(timing, peak, computed, values.get(name))
            _log(
                f"numpy reference {name:12s} {out[f'numpy_{name}']['particles_per_s']:10.2f} "
                f"particles/s ({timing.repeats} particles)"
            )

    computed = []

    def trimesh_call(index):
        computed.append(baselines.trimesh_3d(baselines.particle(states, index), obs_np, model_np))

    baselines.trimesh_3d(baselines.particle(states, 0), obs_np, model_np)  # warm-up: imports

    timing, peak = time_host_per_item(
        trimesh_call, min(n_available, settings.trimesh_particles), math.inf, trace_memory=True
    )
    del computed[0]  # the value of the untimed call under tracemalloc
    out["trimesh_3d"] = _host_entry(timing, peak, computed, values.get("3d"))
    _log(f"trimesh 3d {out['trimesh_3d']['particles_per_s']:10.1f} particles/s")

    computed = []

    def vectorised_call(index):
        state = baselines.particle(states, index)
        computed.append(baselines.numpy_vectorised_3d(state, obs_np, model_np))

    timing, peak = time_host_per_item(
        vectorised_call, min(n_available, settings.trimesh_particles), math.inf, trace_memory=True
    )
    del computed[0]  # the value of the untimed call under tracemalloc
    out["numpy_vectorised_3d"] = _host_entry(timing, peak, computed, values.get("3d"))
    _log(f"numpy vectorised 3d {out['numpy_vectorised_3d']['particles_per_s']:10.1f} particles/s")

    batch = min(settings.broadcast_particles, n_available)
    subset = jax.tree_util.tree_map(lambda x: x[:batch], states)
    fn = vmapped(baselines.jax_broadcast_3d, model, cfg)
    timing = time_jitted(fn, subset, obs, repeats=settings.repeats)
    broadcast_values = np.asarray(timing.output, np.float64)
    entry = _throughput(timing, batch)
    entry.update(_agreement(broadcast_values, values.get("3d")))
    out["jax_broadcast_3d"] = entry
    _log(f"jax broadcast 3d {entry['particles_per_s']:10.1f} particles/s (batch {batch})")
    return out


def _agreement(baseline_values, jax_values) -> dict:
    """Largest relative difference between a baseline's values and the JAX term's (float32)."""
    baseline_values = np.asarray(baseline_values, np.float64)
    if jax_values is None or baseline_values.size == 0:
        return {"max_relative_difference": None}
    mine = np.asarray(jax_values, np.float64)[: baseline_values.size]
    scale = np.maximum(np.abs(baseline_values), 1e-6)
    return {"max_relative_difference": float(np.max(np.abs(mine - baseline_values) / scale))}


def _host_entry(timing, peak_bytes: int | None, computed, jax_values) -> dict:
    entry = {
        "particles_per_s": 1.0 / timing.seconds,
        "particles_per_cpu_s": 1.0 / timing.cpu_seconds if timing.cpu_seconds else None,
        "seconds_per_particle": timing.seconds,
        "cpu_seconds_per_particle": timing.cpu_seconds,
        "n_particles": timing.repeats,
        "all_seconds": list(timing.all_seconds),
        "tracemalloc_peak_bytes": peak_bytes,
    }
    entry.update(_agreement(computed, jax_values))
    return entry


def bench_limits(workload, terms: dict, settings: BenchSettings) -> dict:
    """Analytic FLOPs, achieved GFLOP/s and the fraction of the measured matmul rate."""
    matmul = limits.matmul_gflops(settings.matmul_n, repeats=max(3, settings.repeats))
    _log(f"matmul {matmul['gflops']:.1f} GFLOP/s (n = {matmul['n']})")
    model, obs = workload.model, workload.obs
    counts = {
        "3d": limits.flops_3d(int(obs.points.shape[0]), int(model.faces.shape[0])),
        "wireframe": limits.flops_wireframe(
            int(np.prod(obs.wireframe_heatmaps.shape[-2:])), int(model.edges.shape[0])
        ),
    }
    out = {"matmul": matmul}
    for name, count in counts.items():
        if name not in terms:
            continue
        rate = terms[name]["particles_per_s"]
        achieved = count["flops"] * rate / 1e9
        out[name] = {
            "flops_per_particle": count["flops"],
            "other_ops_per_particle": count["other_ops"],
            "pairs_per_particle": count["pairs"],
            "flops_per_pair": count["flops_per_pair"],
            "achieved_gflops": achieved,
            "fraction_of_matmul": achieved / matmul["gflops"],
            "pairs_per_s": count["pairs"] * rate,
        }
    return out


def _pair_loop_3d(state, obs, model):
    """The 3D term's point-face loop alone (rigid motion, triangle frames, nearest faces)."""
    frames = triangle_frames(synthesize(model, state.shape)[model.faces])
    points = camera_to_vehicle(obs.ground, state.translation, state.heading, obs.points)
    return nearest_faces(points, frames)


def _overlaps_position(state, obs, model):
    """The position prior's cell overlaps alone (the model's ground box against every cell)."""
    from vehrecon_jax.energy.freespace import ground_box
    from vehrecon_jax.geometry.polygon import grid_overlaps

    box, _ = ground_box(state, model)
    shape = obs.freespace_rho.shape
    return grid_overlaps(box, obs.freespace_origin, obs.freespace_cell_size, shape)


def bench_profile(
    workload, settings: BenchSettings, cfg: EnergyConfig, terms: dict, variants: dict
) -> dict:
    """Sub-part timings: which part of a term, and which term of a variant, costs the time."""
    model, obs, states = workload.model, workload.obs, workload.particles
    out = {}
    if "3d" in terms:
        fn = jax.vmap(functools.partial(_pair_loop_3d, model=model), in_axes=(0, None))
        timing = time_jitted(fn, states, obs, repeats=settings.repeats)
        out["3d"] = {
            "pair_loop_seconds": timing.seconds,
            "term_seconds": terms["3d"]["seconds"],
            "pair_loop_share": timing.seconds / terms["3d"]["seconds"],
        }
    if "wireframe" in terms:
        from vehrecon_jax.energy import wireframe

        images = getattr(wireframe, "wireframe_images", None)
        if images is not None:
            fn = vmapped(images, model, cfg)
            timing = time_jitted(fn, states, obs, repeats=settings.repeats)
            out["wireframe"] = {
                "images_seconds": timing.seconds,
                "images_xla_temp_bytes": timing.temp_bytes,
                "term_seconds": terms["wireframe"]["seconds"],
                "images_share": timing.seconds / terms["wireframe"]["seconds"],
                "term_xla_temp_bytes": terms["wireframe"]["xla_temp_bytes"],
            }
    if "position" in terms:
        fn = jax.vmap(functools.partial(_overlaps_position, model=model), in_axes=(0, None))
        timing = time_jitted(fn, states, obs, repeats=settings.repeats)
        gx, gy = obs.freespace_rho.shape
        out["position"] = {
            "grid_overlaps_seconds": timing.seconds,
            "term_seconds": terms["position"]["seconds"],
            "grid_overlaps_share": timing.seconds / terms["position"]["seconds"],
            "quadrant_clips_per_particle": (gx + 1) * (gy + 1),
            "quadrant_clips_per_s": (gx + 1) * (gy + 1) * settings.n_particles / timing.seconds,
            "term_xla_temp_bytes": terms["position"]["xla_temp_bytes"],
            "window_sweep": [],
        }
        term = vmapped(total.TERMS["position"], model, cfg)
        for window in settings.position_window_sweep:
            w = build_workload(
                model,
                n_points=16,
                n_particles=settings.n_particles,
                heatmap_size=settings.heatmap_size,
                window=window,
                seed=settings.seed,
            )
            sweep = time_jitted(term, w.particles, w.obs, repeats=settings.repeats)
            out["position"]["window_sweep"].append(
                {"window": window, **_throughput(sweep, settings.n_particles)}
            )
    for name, entry in variants.items():
        parts = {t: terms[t]["seconds"] for t in entry["terms"] if t in terms}
        if len(parts) != len(entry["terms"]):
            continue
        summed = sum(parts.values())
        out[f"variant_{name}"] = {
            "variant_seconds": entry["seconds"],
            "sum_of_terms_seconds": summed,
            "term_shares": {t: s / summed for t, s in parts.items()},
        }
    return out


def bench_scaling(model, settings: BenchSettings, cfg: EnergyConfig, energy_fns: EnergyFns) -> dict:
    """3D-term throughput vs P and vs the number of faces; seconds per frame vs vehicles."""
    out = {"points": [], "faces": [], "vehicles": []}
    fn = vmapped(point_to_mesh_huber, model, cfg)
    for n_points in settings.points_sweep:
        w = _standard(model, settings, n_points=n_points)
        timing = time_jitted(fn, w.particles, w.obs, repeats=settings.repeats)
        out["points"].append(
            {
                "n_points": n_points,
                "n_faces": int(model.faces.shape[0]),
                **_throughput(timing, settings.n_particles),
            }
        )
        _log(f"scaling P={n_points:5d} {settings.n_particles / timing.seconds:10.0f} particles/s")
    for n_faces in settings.faces_sweep:
        faced = with_faces(model, n_faces)
        w = _standard(faced, settings)
        timing = time_jitted(
            vmapped(point_to_mesh_huber, faced, cfg), w.particles, w.obs, repeats=settings.repeats
        )
        out["faces"].append(
            {
                "n_faces": n_faces,
                "n_points": settings.n_points,
                **_throughput(timing, settings.n_particles),
            }
        )
        _log(f"scaling F={n_faces:5d} {settings.n_particles / timing.seconds:10.0f} particles/s")
    variant = settings.vehicles_variant
    config = smc_for_variant(settings.smc, variant)
    energy_fn = energy_fns(variant)
    key = jax.random.PRNGKey(settings.seed + 11)
    for n_vehicles in settings.vehicles_sweep:
        vehicles = [
            _vehicle(_standard(model, settings, seed=settings.seed + 100 + i), i)
            for i in range(n_vehicles)
        ]
        timing = time_calls(
            lambda vehicles=vehicles: _infer(vehicles, energy_fn, config, key),
            repeats=settings.vehicles_repeats,
            warmup=1,
            budget_s=settings.smc_budget_s,
        )
        out["vehicles"].append(
            {
                "n_vehicles": n_vehicles,
                "variant": variant,
                "seconds_per_frame": timing.seconds,
                "cpu_seconds_per_frame": timing.cpu_seconds,
                "seconds_per_vehicle": timing.seconds / n_vehicles,
                "first_call_extra_s": timing.compile_seconds,
                "repeats": timing.repeats,
            }
        )
        _log(f"scaling vehicles={n_vehicles} {timing.seconds:8.2f} s per frame ({variant})")
    return out


def _standard(model, settings: BenchSettings, n_points: int | None = None, seed: int | None = None):
    return build_workload(
        model,
        n_points=settings.n_points if n_points is None else n_points,
        n_particles=settings.n_particles,
        heatmap_size=settings.heatmap_size,
        window=settings.window,
        seed=settings.seed if seed is None else seed,
    )


def _targets(results: dict) -> dict:
    terms, variants, speedups = results["terms"], results["variants"], results["speedups"]
    measured = {
        "3d_particles_per_s": terms.get("3d", {}).get("particles_per_s"),
        "3d_vs_trimesh": speedups.get("3d_vs_trimesh_3d"),
        "3d_vs_numpy_reference": speedups.get("3d_vs_numpy_3d"),
        "full_particles_per_s": variants.get("full", {}).get("particles_per_s"),
        "smc_full_seconds_per_vehicle": variants.get("full", {}).get("seconds_per_vehicle"),
        "smc_full_long_schedule_seconds_per_vehicle": variants.get("full", {})
        .get("long_schedule", {})
        .get("seconds_per_vehicle"),
        "detection_seconds_per_frame": results.get("frame", {})
        .get("detection_s", {})
        .get("stereo_verified", {})
        .get("max"),
        "appearance_detection_seconds_per_frame": results.get("frame", {})
        .get("detection_s", {})
        .get("stereo_appearance", {})
        .get("max"),
    }
    out = {}
    for key, description, threshold, kind in TARGETS:
        value = measured[key]
        met = (
            None if value is None else (value >= threshold if kind == "min" else value <= threshold)
        )
        out[key] = {
            "description": description,
            "measured": value,
            "required": threshold,
            "kind": kind,
            "met": met,
        }
    return out


def _speedups(terms: dict, baseline_results: dict) -> dict:
    out = {}
    for name, entry in baseline_results.items():
        term = "3d" if name.endswith("_3d") else name.removeprefix("numpy_")
        if term in terms:
            out[f"{term}_vs_{name}"] = terms[term]["particles_per_s"] / entry["particles_per_s"]
    return out


def run_benchmark(
    settings: BenchSettings | None = None,
    model=None,
    command: str = "",
    smc: bool = True,
    scaling: bool = True,
    frame_stages: bool = True,
) -> dict:
    """Runs everything; returns the JSON-ready result (see the module docstring for the keys)."""
    settings = settings or BenchSettings()
    begin = time.perf_counter()
    if model is None:
        from vehrecon_jax.shape import load_shape_model

        model = load_shape_model()
    cfg = EnergyConfig(heatmap_size=settings.heatmap_size)
    results = {
        "schema": SCHEMA,
        "command": command,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": machine_info(),
        "settings": settings.as_dict(),
    }
    _log(f"load average {results['machine']['load_average_start']}")
    workload = _standard(model, settings)
    energy_fns = EnergyFns(model)
    results["workload"] = workload.description
    terms, values = bench_terms(workload, settings, cfg)
    results["terms"] = terms
    variants = bench_variant_energies(workload, settings)
    if smc:
        for name, entry in bench_smc(workload, settings, energy_fns).items():
            variants[name].update(entry)
    results["variants"] = variants
    results["baselines"] = bench_baselines(workload, settings, cfg, values)
    results["speedups"] = _speedups(terms, results["baselines"])
    results["limits"] = bench_limits(workload, terms, settings)
    results["profile"] = bench_profile(workload, settings, cfg, terms, variants)
    if scaling:
        results["scaling"] = bench_scaling(model, settings, cfg, energy_fns)
    if frame_stages:
        from vehrecon_jax.benchmark.frame_stages import bench_frame_stages

        _log("frame stages: scene layout and detection on rendered frames")
        # the whole frame under the package default, at this benchmark's sampler settings
        whole_frame = dataclasses.replace(Config(), smc=settings.smc)
        results["frame"] = bench_frame_stages(
            settings.frame_stage_frames,
            settings.frame_stage_repeats,
            reconstruct=whole_frame if settings.frame_stage_whole_frame else None,
        )
    results["memory"] = {
        "peak_rss_bytes": peak_rss_bytes(),
        "rss_end_bytes": current_rss_bytes(),
        "xla_temp_bytes": {
            **{f"term_{k}": v["xla_temp_bytes"] for k, v in terms.items()},
            **{f"variant_{k}": v["xla_temp_bytes"] for k, v in variants.items()},
        },
        "baseline_tracemalloc_peak_bytes": {
            k: v.get("tracemalloc_peak_bytes")
            for k, v in results["baselines"].items()
            if v.get("tracemalloc_peak_bytes") is not None
        },
    }
    results["targets"] = _targets(results)
    results["machine"]["load_average_end"] = load_average()
    results["total_seconds"] = time.perf_counter() - begin
    results["finished_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    _log(f"done in {results['total_seconds']:.0f} s")
    return results


def as_json_ready(tree):
    """Replaces NumPy scalars/arrays by Python values and non-finite floats by None."""
    if isinstance(tree, dict):
        return {str(k): as_json_ready(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return [as_json_ready(v) for v in tree]
    if isinstance(tree, np.ndarray | jnp.ndarray):
        return as_json_ready(np.asarray(tree).tolist())
    if isinstance(tree, np.bool_ | bool):
        return bool(tree)
    if isinstance(tree, np.integer):
        return int(tree)
    if isinstance(tree, float | np.floating):
        value = float(tree)
        return value if math.isfinite(value) else None
    return tree
