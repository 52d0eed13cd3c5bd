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
