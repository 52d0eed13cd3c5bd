"""vehrecon reconstruct on a local Dask cluster of 2 worker processes gives the serial outputs."""

from __future__ import annotations

import json
import logging
import os
import re

import pytest

from vehrecon_jax import cli
from vehrecon_jax.demo import make_demo_dataset

#: Tiny sampler; one point bucket and one vehicle bucket so that each process compiles the
#: energy exactly once (a bucket change would compile again, in serial and distributed alike).
SMALL = (
    "[smc]\nn_particles = 30\nn_iterations = 3\nn_seeds = 3\n"
    "point_buckets = [4096]\nvehicle_buckets = [2]\n"
)
FRAMES = ("000000", "000001", "000002", "000003")
ENERGY_KEYS = ("energy", "sampled_energy", "best_energy_seen")


def _without_energies(vehicle: dict) -> dict:
    return {k: v for k, v in vehicle.items() if k not in (*ENERGY_KEYS, "energy_terms")}


@pytest.fixture(scope="module")
def four_frames(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dask_scenes")
    root = make_demo_dataset(folder, frames=4, seed=7, min_vehicles=1, max_vehicles=2)
    config = folder / "small.toml"
    config.write_text(SMALL)
    return root, config


def _reconstruct(root, config, out, *extra):
    argv = ["reconstruct", "--root", str(root), "--out", str(out), "--config", str(config)]
    return cli.main([*argv, "--variant", "base_s_p_o", "--detector", "labels", *extra])


def test_two_dask_workers_give_the_serial_outputs(four_frames, tmp_path, capsys, caplog):
    root, config = four_frames
    serial, spread = tmp_path / "serial", tmp_path / "dask"
    assert _reconstruct(root, config, serial) == 0
    capsys.readouterr()
    caplog.set_level(logging.INFO, logger="vehrecon_jax.runs.batch")
    assert _reconstruct(root, config, spread, "--workers", "2") == 0
    assert "4 frames reconstructed" in capsys.readouterr().out
    n_vehicles = 0
    for frame_id in FRAMES:
        label_file = f"label_2/{frame_id}.txt"
        assert (spread / label_file).read_bytes() == (serial / label_file).read_bytes()
        a = json.loads((serial / "json" / f"{frame_id}.json").read_text())
        b = json.loads((spread / "json" / f"{frame_id}.json").read_text())
        assert a["energy_terms"] == b["energy_terms"]
        assert len(a["vehicles"]) == len(b["vehicles"])
        for va, vb in zip(a["vehicles"], b["vehicles"], strict=True):
            # the states, types, boxes and labels are identical; the energies of the (identical)
            # estimate are compared to float32 rounding: XLA's multi-threaded CPU reductions
            # are not bitwise reproducible between processes under CPU contention (two serial
            # runs of the same frame differ there in the last bits too)
            assert _without_energies(va) == _without_energies(vb)
            for key in ENERGY_KEYS:
                assert vb[key] == pytest.approx(va[key], rel=1e-5, abs=1e-6)
            assert vb["energy_terms"] == pytest.approx(va["energy_terms"], rel=1e-5, abs=1e-6)
        n_vehicles += len(a["vehicles"])
        vehicles_file = f"vehicles/{frame_id}.json"
        assert (spread / vehicles_file).read_bytes() == (serial / vehicles_file).read_bytes()
    assert n_vehicles >= len(FRAMES)
    assert json.loads((spread / "failures.json").read_text()) == {}
    assert not list(spread.rglob("*.tmp"))
    # every frame ran in a worker process (not here), each of which built one Reconstructor
    workers = [
        re.match(r"worker process (\d+): (\d+) frames \(([\d,]+)\), (\d+) Reconstructor", m)
        for m in caplog.messages
        if m.startswith("worker process")
    ]
    assert workers and all(workers)
    assert 1 <= len(workers) <= 2
    assert sorted(f for w in workers for f in w.group(3).split(",")) == list(FRAMES)
    assert all(w.group(4) == "1" for w in workers)
    assert str(os.getpid()) not in {w.group(1) for w in workers}


def test_workers_and_scheduler_exclude_each_other(four_frames, tmp_path, capsys):
    root, config = four_frames
    with pytest.raises(SystemExit):
        _reconstruct(root, config, tmp_path / "o", "--workers", "2", "--scheduler", "tcp://x:1")
    assert "not allowed with" in capsys.readouterr().err


def test_zero_workers_is_bad_input(four_frames, tmp_path, capsys):
    root, config = four_frames
    assert _reconstruct(root, config, tmp_path / "o", "--workers", "0") == 2
    assert "--workers: must be at least 1" in capsys.readouterr().err


def test_local_workers_get_their_share_of_the_cores(monkeypatch):
    """A local cluster that leaves one core per worker turns XLA's multi-threaded Eigen off in
    each worker (XLA's default, a thread per core in every process, oversubscribes them); the
    user's other XLA flags are kept, and their own choice of the flag wins."""
    from vehrecon_jax.distributed import SINGLE_THREAD_FLAG, worker_cores, worker_environment

    assert [worker_cores(n, 2) for n in (1, 2, 3)] == [2, 1, 1]
    assert worker_cores(2, 8) == 4
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_prefer_vector_width=512")
    assert worker_environment(1, 2) == {"XLA_FLAGS": "--xla_cpu_prefer_vector_width=512"}
    assert worker_environment(2, 8) == {"XLA_FLAGS": "--xla_cpu_prefer_vector_width=512"}
    assert worker_environment(2, 2) == {
        "XLA_FLAGS": f"--xla_cpu_prefer_vector_width=512 {SINGLE_THREAD_FLAG}"
    }
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=true")
    assert worker_environment(2, 2) == {"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=true"}
    monkeypatch.delenv("XLA_FLAGS")
    assert worker_environment(2, 2) == {"XLA_FLAGS": SINGLE_THREAD_FLAG}


def test_the_workers_run_with_that_environment(monkeypatch):
    """dask_client hands worker_environment to the local cluster's worker processes."""
    pytest.importorskip("dask.distributed")
    import dask.distributed

    from vehrecon_jax import distributed

    seen = {}

    class Stop(Exception):
        pass

    def fake_cluster(**kwargs):
        seen.update(kwargs)
        raise Stop

    monkeypatch.setattr(dask.distributed, "LocalCluster", fake_cluster)
    monkeypatch.setenv("XLA_FLAGS", "")
    with pytest.raises(Stop), distributed.dask_client(workers=2):
        pass
    assert seen["env"] == distributed.worker_environment(2)
    assert seen["n_workers"] == 2 and seen["threads_per_worker"] == 1
