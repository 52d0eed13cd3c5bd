"""benchmark/frame_stages.py: the whole-frame timings, cold then warm, on one rendered frame
(a cheap config: Base energy, no CNN, a tiny sampler). Correctness of the harness only."""

from __future__ import annotations

import dataclasses
import math

from vehrecon_jax.benchmark.frame_stages import bench_frame_stages
from vehrecon_jax.config import Config, EnergyConfig, SMCConfig


def test_whole_frame_is_timed_cold_and_warm_by_stage():
    config = dataclasses.replace(
        Config(),
        energy=EnergyConfig(variant="base"),
        smc=SMCConfig(n_particles=8, n_iterations=1, n_seeds=2),
    )
    config = dataclasses.replace(config, cnn=dataclasses.replace(config.cnn, weights=""))
    frame = bench_frame_stages(frames=1, repeats=1, reconstruct=config)
    whole = frame["reconstruct"]
    assert whole["variant"] == "base" and whole["cnn"] == "none" and not whole["refine"]
    stages = {"scene_layout_s", "detection_s", "cnn_s", "inference_s", "total_s"}
    assert set(whole["cold"]) == set(whole["warm"]) == set(whole["warm_median"]) == stages
    for runs in (whole["cold"], whole["warm"]):
        assert all(len(v) == 1 and math.isfinite(v[0]) and v[0] >= 0 for v in runs.values())
        # the stages are parts of the whole call
        parts = sum(runs[s][0] for s in stages - {"total_s"})
        assert parts <= runs["total_s"][0] + 1e-6
    assert whole["vehicles"][0] >= 1
    assert whole["warm_median"]["total_s"] == whole["warm"]["total_s"][0]
