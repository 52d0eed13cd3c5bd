"""Faults of a batch run (issue 19): kills at every write point, stale outputs, other settings,
exit statuses, bad ids and output folders. Each case gives one clear error or the correct result,
no traceback, nothing half-written."""

from __future__ import annotations

import json
import os
import shutil
import stat

import pytest

from tests.test_demo import demo_root  # noqa: F401  (session fixture)
from vehrecon_jax import cli
from vehrecon_jax.data import atomic
from vehrecon_jax.runs import EXIT_FRAMES_FAILED, EXIT_INPUT_ERROR, EXIT_OK
from vehrecon_jax.runs.compare import run_tree
from vehrecon_jax.runs.manifest import frame_done, manifest_path

SMALL = "[smc]\nn_particles = 20\nn_iterations = 2\nn_seeds = 2\n"


@pytest.fixture()
def scene(tmp_path, demo_root):  # noqa: F811
    root = tmp_path / "kitti"
    shutil.copytree(demo_root, root / "training")
    config = tmp_path / "small.toml"
    config.write_text(SMALL)
    return root, config


def _run(root, config, out, *extra):
    return cli.main(
        [
            "reconstruct",
            "--root",
            str(root),
            "--out",
            str(out),
            "--config",
            str(config),
            "--variant",
            "base_s_p_o",
            "--cnn-weights",
            "none",
            *extra,
        ]
    )


class Killed(BaseException):
    """Stands for SIGKILL: not an Exception, so nothing in the run handles it."""


def _kill_at(monkeypatch, write_index):
    """Make the ``write_index``-th atomic rename (0-based) never happen: the process "dies"
    with the temporary file written and the target not yet in place."""
    calls = {"n": 0}
    real_replace = os.replace

    def replace(src, dst):
        if calls["n"] == write_index:
            calls["n"] += 1
            # a real kill leaves the temporary behind; keep a copy where the writer had it
            shutil.copy(src, str(src) + ".left")
            os.rename(str(src) + ".left", src)
            raise Killed()
        calls["n"] += 1
        return real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    return calls


def _count_writes(monkeypatch):
    calls = {"n": 0}
    real_replace = os.replace

    def replace(src, dst):
        calls["n"] += 1
        return real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    return calls


def test_kill_at_every_write_point_then_resume_is_the_uninterrupted_run(
    scene, tmp_path, monkeypatch
):
    root, config = scene
    whole = tmp_path / "whole"
    counter = _count_writes(monkeypatch)
    assert _run(root, config, whole, "--frames", "000001") == EXIT_OK
    n_writes = counter["n"]
    monkeypatch.undo()
    reference = run_tree(whole)
    assert any(k.startswith("mesh/") for k in reference) and "manifest/000001.json" in reference
    assert n_writes >= 7  # config, run.json, label, json, vehicles, >= 2 meshes, manifest, ...
    for index in range(n_writes):
        out = tmp_path / f"killed_{index}"
        _kill_at(monkeypatch, index)
        with pytest.raises(Killed):
            _run(root, config, out, "--frames", "000001")
        monkeypatch.undo()
        # killed before the manifest is in place, the frame is not done, whatever files it has;
        # only the last write (failures.json) comes after the manifest
        fingerprint = json.loads((whole / "run.json").read_text())["fingerprint"]
        done, _ = frame_done(out, "000001", fingerprint)
        assert done == (index == n_writes - 1), index
        assert _run(root, config, out, "--frames", "000001", "--resume") == EXIT_OK
        assert run_tree(out) == reference, f"kill at write {index}"


def test_kill_after_json_before_vehicles_redoes_the_frame(scene, tmp_path, monkeypatch):
    """Issue 19, case 1: label and JSON written, vehicles and meshes not; --resume must not
    take the frame as done."""
    root, config = scene
    out = tmp_path / "out"
    real = atomic.atomic_write_text

    def dies_on_vehicles(path, text):
        if "vehicles" in str(path):
            raise Killed()
        return real(path, text)

    monkeypatch.setattr("vehrecon_jax.runs.frames.atomic_write_text", dies_on_vehicles)
    with pytest.raises(Killed):
        _run(root, config, out, "--frames", "000000")
    monkeypatch.undo()
    assert (out / "json/000000.json").is_file() and not (out / "vehicles/000000.json").exists()
    assert not manifest_path(out, "000000").exists()
    assert _run(root, config, out, "--frames", "000000", "--resume") == EXIT_OK
    assert (out / "vehicles/000000.json").is_file() and (out / "mesh/000000_0.ply").is_file()


def test_failed_rerun_removes_the_stale_result_and_resume_reports_it(scene, tmp_path, capsys):
    """Issue 19, case 2."""
    root, config = scene
    out = tmp_path / "out"
    assert _run(root, config, out) == EXIT_OK
    image = root / "training/image_2/000001.png"
    image.write_bytes(image.read_bytes()[:100])
    assert _run(root, config, out) == EXIT_FRAMES_FAILED
    assert not (out / "label_2/000001.txt").exists()
    assert not list((out / "mesh").glob("000001_*")) and not manifest_path(out, "000001").exists()
    capsys.readouterr()
    assert _run(root, config, out, "--resume") == EXIT_FRAMES_FAILED
    printed = capsys.readouterr().out
    assert "1 skipped as done, 1 failed" in printed
    assert list(json.loads((out / "failures.json").read_text())) == ["000001"]


def test_resume_with_another_seed_refuses_unless_allowed(scene, tmp_path, capsys):
    """Issue 19, case 3: the seed is recorded per frame and in the fingerprint."""
    root, config = scene
    out = tmp_path / "out"
    assert _run(root, config, out, "--frames", "000000") == EXIT_OK
    document = json.loads((out / "json/000000.json").read_text())
    run = json.loads((out / "run.json").read_text())
    assert document["seed"] == 0 and document["fingerprint"] == run["fingerprint"]
    assert f"fingerprint {run['fingerprint']}" in (out / "config.toml").read_text()
    capsys.readouterr()
    assert _run(root, config, out, "--frames", "000000", "--resume", "--seed", "1") == 2
    err = capsys.readouterr().err
    assert "made with other settings" in err and "seed: 0 -> 1" in err and err.count("\n") == 1
    assert json.loads((out / "run.json").read_text()) == run  # nothing rewritten
    assert (
        _run(
            root,
            config,
            out,
            "--frames",
            "000000",
            "--resume",
            "--seed",
            "1",
            "--allow-settings-change",
        )
        == EXIT_OK
    )
    assert json.loads((out / "json/000000.json").read_text())["seed"] == 1
    assert "0 skipped as done" in capsys.readouterr().out


def test_resume_redoes_a_frame_whose_file_changed(scene, tmp_path, capsys):
    root, config = scene
    out = tmp_path / "out"
    assert _run(root, config, out, "--frames", "000000") == EXIT_OK
    label = out / "label_2/000000.txt"
    original = label.read_bytes()
    label.write_bytes(b"edited\n")
    capsys.readouterr()
    assert _run(root, config, out, "--frames", "000000", "--resume") == EXIT_OK
    assert "0 skipped as done" in capsys.readouterr().out and label.read_bytes() == original


@pytest.mark.parametrize(
    ("case", "expected"),
    [
        ("frame_id_with_parent", "--frames: frame id '../x'"),
        ("out_is_a_file", "--out names an existing file"),
        ("out_read_only", "Permission denied"),
    ],
)
def test_bad_output_or_ids_are_one_line_errors(scene, tmp_path, capsys, case, expected):
    root, config = scene
    out = tmp_path / "out"
    extra = []
    if case == "frame_id_with_parent":
        extra = ["--frames", "../x"]
    elif case == "out_is_a_file":
        out.write_text("not a folder")
    else:
        if os.geteuid() == 0:
            pytest.skip("root ignores folder permissions")
        parent = tmp_path / "locked"
        parent.mkdir()
        parent.chmod(stat.S_IRUSR | stat.S_IXUSR)
        out = parent / "out"
    assert _run(root, config, out, *extra) == EXIT_INPUT_ERROR
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err and err.startswith("error: ")
    assert not list(tmp_path.rglob("*.tmp"))


def test_a_folder_that_refuses_writes_is_one_line(scene, tmp_path, capsys, monkeypatch):
    """The read-only --out case also where the tests run as root (who may write anywhere): the
    atomic writer's temporary file cannot be created."""
    root, config = scene

    def refuse(*args, dir=None, **kwargs):
        raise PermissionError(13, "Permission denied", str(dir))

    monkeypatch.setattr(atomic.tempfile, "mkstemp", refuse)
    assert _run(root, config, tmp_path / "out") == EXIT_INPUT_ERROR
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Permission denied" in err and err.count("\n") == 1
    assert "Traceback" not in err
