"""The batch run's own checks, before any frame runs (whole runs, kills and --resume:
tests/commands/test_reconstruct.py and test_reconstruct_faults.py)."""

from __future__ import annotations

import dataclasses

import pytest

from vehrecon_jax.config import Config
from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.batch import reconstruct_dataset, record_settings


def test_settings_change_only_with_resume(tmp_path):
    with pytest.raises(InputError, match="only applies with --resume"):
        reconstruct_dataset(tmp_path, tmp_path / "out", Config(), allow_settings_change=True)


def test_workers_must_be_positive(tmp_path):
    with pytest.raises(InputError, match="at least 1"):
        reconstruct_dataset(tmp_path, tmp_path / "out", Config(), workers=0)


def test_a_root_without_frames_is_refused(tmp_path):
    (tmp_path / "image_2").mkdir()
    with pytest.raises(InputError, match="no frames"):
        reconstruct_dataset(tmp_path, tmp_path / "out", Config())
    assert not (tmp_path / "out").exists()


def test_resume_refuses_other_settings_unless_allowed(tmp_path):
    first = record_settings(tmp_path, Config())
    assert (
        (tmp_path / "config.toml")
        .read_text()
        .startswith(f"# vehrecon run settings; fingerprint {first}")
    )
    other = dataclasses.replace(Config(), seed=7)
    with pytest.raises(InputError, match="other settings"):
        record_settings(tmp_path, other, resume=True)
    changed = record_settings(tmp_path, other, resume=True, allow_settings_change=True)
    assert changed != first
    assert record_settings(tmp_path, other, resume=True) == changed


def test_a_frame_id_unfit_for_file_names_is_that_frames_failure(tmp_path, monkeypatch):
    """A stray image whose name cannot name output files is recorded in failures.json like any
    failed frame, and the other frames run (it used to stop the run with a traceback)."""
    import json

    from vehrecon_jax.runs import batch

    (tmp_path / "image_2").mkdir()
    for name in ("000000 (copy).png", "000001.png"):
        (tmp_path / "image_2" / name).write_bytes(b"")
    ran = []

    def fake_frames(root, todo, config, out, pictures, workers, scheduler):
        for frame_id in todo:
            ran.append(frame_id)
            yield {"frame": frame_id, "ok": True, "vehicles": 1, "seconds": 0.1}

    monkeypatch.setattr(batch, "frame_results", fake_frames)
    summary = reconstruct_dataset(tmp_path, tmp_path / "out", Config())
    assert ran == ["000001"] and summary.done == 1
    assert list(summary.failures) == ["000000 (copy)"]
    assert "000000 (copy).png" in summary.failures["000000 (copy)"]
    recorded = json.loads((tmp_path / "out" / "failures.json").read_text())
    assert list(recorded) == ["000000 (copy)"]


def test_resume_from_another_root_is_refused_unless_allowed(tmp_path, monkeypatch):
    """Frames already done are kept on --resume only when the run reads the same root."""
    from pathlib import Path

    from vehrecon_jax.runs import batch
    from vehrecon_jax.runs.frames import frame_fingerprint
    from vehrecon_jax.runs.manifest import write_manifest

    roots = []
    for name in ("a", "b"):
        (tmp_path / name / "image_2").mkdir(parents=True)
        (tmp_path / name / "image_2" / "000000.png").write_bytes(b"")
        roots.append(tmp_path / name)
    ran = []
    out = tmp_path / "out"

    def fake_frames(root, todo, config, out_, pictures, workers, scheduler):
        for frame_id in todo:
            ran.append((Path(root).name, frame_id))
            write_manifest(out_, frame_id, [], fingerprint)
            yield {"frame": frame_id, "ok": True, "vehicles": 0, "seconds": 0.0}

    fingerprint = frame_fingerprint(Config())
    monkeypatch.setattr(batch, "frame_results", fake_frames)
    reconstruct_dataset(roots[0], out, Config())
    assert reconstruct_dataset(roots[0], out, Config(), resume=True).skipped == 1
    with pytest.raises(InputError, match=r"made from another --root .*a, now .*b"):
        reconstruct_dataset(roots[1], out, Config(), resume=True)
    summary = reconstruct_dataset(roots[1], out, Config(), resume=True, allow_settings_change=True)
    assert summary.done == 1 and summary.skipped == 0
    assert ran == [("a", "000000"), ("b", "000000")]


def test_frames_left_with_other_settings_are_named(tmp_path, monkeypatch, caplog):
    """Redoing some frames with new settings leaves the others as they were: the run says so."""
    import logging

    from vehrecon_jax.runs import batch
    from vehrecon_jax.runs.frames import frame_fingerprint
    from vehrecon_jax.runs.manifest import write_manifest

    (tmp_path / "image_2").mkdir()
    for frame_id in ("000000", "000001"):
        (tmp_path / "image_2" / f"{frame_id}.png").write_bytes(b"")

    def fake_frames(root, todo, config, out, pictures, workers, scheduler):
        for frame_id in todo:
            write_manifest(out, frame_id, [], frame_fingerprint(config))
            yield {"frame": frame_id, "ok": True, "vehicles": 0, "seconds": 0.0}

    monkeypatch.setattr(batch, "frame_results", fake_frames)
    out = tmp_path / "out"
    reconstruct_dataset(tmp_path, out, Config())
    other = dataclasses.replace(Config(), seed=3)
    with caplog.at_level(logging.WARNING, logger="vehrecon_jax.runs.batch"):
        reconstruct_dataset(tmp_path, out, other, frame_ids=["000001"])
    (record,) = [r for r in caplog.records if "outside this run" in r.getMessage()]
    assert "1 frame(s)" in record.getMessage() and "(000000)" in record.getMessage()
