"""The benchmark harness on a tiny workload: every stable key is present and finite.

Correctness of the harness only; no test here asserts a speed.
"""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from vehrecon_jax.benchmark.report import BEGIN, END, PLOTS, _num, render_section, write_plots
from vehrecon_jax.benchmark.suite import TARGETS, BenchSettings, as_json_ready, run_benchmark
from vehrecon_jax.energy import total

VARIANTS = ("base", "base_s")


@pytest.fixture(scope="module")
def results():
    settings = BenchSettings.tiny()
    settings = dataclasses.replace(settings, variants=VARIANTS, vehicles_variant="base")
    return as_json_ready(run_benchmark(settings, command="pytest"))


def _positive_finite(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value) and value > 0


def test_json_round_trip(results):
    assert json.loads(json.dumps(results, allow_nan=False)) == results


def test_every_term_has_a_finite_throughput(results):
    assert set(results["terms"]) == set(total.TERMS)
    for entry in results["terms"].values():
        assert _positive_finite(entry["particles_per_s"])
        assert _positive_finite(entry["compile_s"])
        assert entry["finite"] is True


def test_variants_have_throughput_compile_time_and_seconds_per_vehicle(results):
    assert set(results["variants"]) == set(VARIANTS)
    for name, entry in results["variants"].items():
        for key in ("particles_per_s", "compile_s", "seconds_per_vehicle"):
            assert _positive_finite(entry[key]), (name, key)
        assert entry["terms"] == list(total.VARIANT_TERMS[name])
        assert entry["energy_evaluations"] == 8 * 2  # n_p (n_it + 1) of the tiny sampler
        assert math.isfinite(entry["final_energy"])


def test_long_schedule_is_timed_for_its_variants_only(results):
    settings = results["settings"]["long_schedule"]
    for name, entry in results["variants"].items():
        if name != "base":  # the tiny settings' long_schedule_variants
            assert "long_schedule" not in entry, name
            continue
        long = entry["long_schedule"]
        assert (long["n_particles"], long["n_iterations"]) == (4, 2)
        assert (settings["n_particles"], settings["n_iterations"]) == (4, 2)
        assert long["energy_evaluations"] == 4 * 3
        assert _positive_finite(long["seconds_per_vehicle"])
        assert long["smc_particles_per_s"] == pytest.approx(12 / long["seconds_per_vehicle"])
        assert math.isfinite(long["final_energy"])


def test_baselines_are_present_finite_and_agree_with_the_terms(results):
    baselines = results["baselines"]
    names = {f"numpy_{t}" for t in total.TERMS} | {"trimesh_3d", "jax_broadcast_3d"}
    assert names <= set(baselines)
    for name, entry in baselines.items():
        assert _positive_finite(entry["particles_per_s"]), name
        # each baseline computes the term it is named after (float32 vs float64 tolerance)
        assert entry["max_relative_difference"] < 1e-3, name
    for name in names:
        term = "3d" if name.endswith("_3d") else name.removeprefix("numpy_")
        ratio = results["speedups"][f"{term}_vs_{name}"]
        expected = results["terms"][term]["particles_per_s"] / baselines[name]["particles_per_s"]
        assert ratio == pytest.approx(expected)


def test_limits_count_flops_and_compare_with_a_measured_matmul(results):
    limits = results["limits"]
    assert _positive_finite(limits["matmul"]["gflops"])
    workload = results["workload"]
    for name, pairs in (
        ("3d", workload["n_points"] * workload["n_faces"]),
        ("wireframe", 2 * workload["heatmap_size"] ** 2 * workload["n_edges"]),
    ):
        entry = limits[name]
        assert entry["pairs_per_particle"] == pairs
        assert entry["flops_per_particle"] >= pairs * entry["flops_per_pair"]
        assert _positive_finite(entry["achieved_gflops"])
        assert entry["fraction_of_matmul"] == pytest.approx(
            entry["achieved_gflops"] / limits["matmul"]["gflops"]
        )


def test_scaling_covers_the_sweeps(results):
    settings = results["settings"]
    scaling = results["scaling"]
    assert [r["n_points"] for r in scaling["points"]] == list(settings["points_sweep"])
    assert [r["n_faces"] for r in scaling["faces"]] == list(settings["faces_sweep"])
    assert [r["n_vehicles"] for r in scaling["vehicles"]] == list(settings["vehicles_sweep"])
    for row in scaling["points"] + scaling["faces"]:
        assert _positive_finite(row["particles_per_s"])
    for row in scaling["vehicles"]:
        assert _positive_finite(row["seconds_per_frame"])


def test_memory_machine_and_targets(results):
    memory = results["memory"]
    assert _positive_finite(memory["peak_rss_bytes"])
    assert set(memory["xla_temp_bytes"]) >= {f"term_{t}" for t in total.TERMS}
    machine = results["machine"]
    assert machine["jax"] and machine["logical_cpus"] >= 1
    assert len(machine["load_average_start"]) == 3
    assert results["command"] == "pytest"
    assert set(results["targets"]) == {key for key, *_ in TARGETS}
    assert results["targets"]["3d_particles_per_s"]["measured"] == pytest.approx(
        results["terms"]["3d"]["particles_per_s"]
    )


def test_markdown_and_plots_are_generated_from_the_results(results, tmp_path):
    section = render_section(results, "bench")
    assert section.startswith(BEGIN) and section.rstrip().endswith(END)
    assert results["command"] in section
    for name in results["terms"]:
        assert f"| {name} |" in section
    long = results["variants"]["base"]["long_schedule"]
    assert "long schedule" in section and "n_p = 4, n_it = 2" in section
    assert f"| base | {_num(long['seconds_per_vehicle'], 2)} |" in section
    written = write_plots(results, tmp_path)
    assert sorted(p.name for p in written) == sorted(PLOTS.values())
    assert all(p.stat().st_size > 1000 for p in written)


def test_frame_stages_time_layout_and_both_detectors(results):
    frame = results["frame"]
    assert frame["frames"] == 1 and frame["image_shape"] == [375, 1242]
    for stage in (frame["scene_layout_s"], *frame["detection_s"].values()):
        assert _positive_finite(stage["median"]) and stage["max"] >= stage["median"]
        assert len(stage["per_frame"]) == 1
    assert set(frame["detection_s"]) == {"stereo", "stereo_verified", "stereo_appearance"}
    # the rendered frame holds 2-4 vehicles: every detector finds some (the verified ones run
    # other rules, so they may find more or fewer)
    assert all(frame["detections"][name] > 0 for name in frame["detection_s"])
    target = results["targets"]["detection_seconds_per_frame"]
    assert target["measured"] == frame["detection_s"]["stereo_verified"]["max"]
    target = results["targets"]["appearance_detection_seconds_per_frame"]
    assert target["measured"] == frame["detection_s"]["stereo_appearance"]["max"]


def test_appearance_detect_config_is_its_config_file():
    from pathlib import Path

    from vehrecon_jax.benchmark.frame_stages import appearance_detect_config
    from vehrecon_jax.config import load_config

    path = Path(__file__).resolve().parents[2] / "experiments/configs/detector/appearance.toml"
    assert appearance_detect_config() == load_config(path).detect


def test_verified_detect_config_is_the_shipped_rules():
    from pathlib import Path

    from vehrecon_jax.benchmark.frame_stages import verified_detect_config
    from vehrecon_jax.config import load_config

    path = Path(__file__).resolve().parents[2] / "experiments/configs/detector/verified.toml"
    assert verified_detect_config() == load_config(path).detect
