"""Frame manifests: done only when every listed file is there unchanged with the run's settings;
clean-up of a frame touches no other frame's files."""

from __future__ import annotations

import hashlib
import json

import pytest

from vehrecon_jax.runs.manifest import (
    check_frame_id,
    frame_done,
    manifest_path,
    remove_frame_outputs,
    write_manifest,
)


def _frame(out, frame_id, meshes=2):
    files = [out / "label_2" / f"{frame_id}.txt", out / "json" / f"{frame_id}.json"]
    files += [out / "mesh" / f"{frame_id}_{i}.ply" for i in range(meshes)]
    for f in files:
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(f"{f.name}\n")
    return files


def test_done_only_with_every_file_unchanged_and_the_same_settings(tmp_path):
    files = _frame(tmp_path, "0001")
    assert frame_done(tmp_path, "0001", "abc") == (False, "no manifest")
    write_manifest(tmp_path, "0001", files, "abc")
    assert frame_done(tmp_path, "0001", "abc") == (True, "")
    assert frame_done(tmp_path, "0001", "other") == (False, "made with other settings")
    files[1].write_text("edited\n")
    assert frame_done(tmp_path, "0001", "abc") == (False, "json/0001.json changed")
    files[1].unlink()
    assert frame_done(tmp_path, "0001", "abc") == (False, "json/0001.json missing")
    manifest_path(tmp_path, "0001").write_text("{not json")
    assert frame_done(tmp_path, "0001", "abc") == (False, "unreadable manifest")


def test_done_only_while_every_input_is_unchanged(tmp_path):
    files = _frame(tmp_path / "out", "0001")
    image = tmp_path / "in" / "0001.png"
    image.parent.mkdir()
    image.write_bytes(b"pixels")
    document = json.loads(write_manifest(tmp_path / "out", "0001", files, "f", [image]).read_text())
    assert document["inputs"] == {str(image.resolve()): hashlib.sha256(b"pixels").hexdigest()}
    assert frame_done(tmp_path / "out", "0001", "f") == (True, "")
    image.write_bytes(b"other pixels")
    assert frame_done(tmp_path / "out", "0001", "f") == (False, f"input {image.resolve()} changed")
    image.unlink()
    assert frame_done(tmp_path / "out", "0001", "f") == (False, f"input {image.resolve()} missing")
    # a manifest of before inputs were recorded is judged by its outputs
    path = manifest_path(tmp_path / "out", "0001")
    old = json.loads(path.read_text())
    del old["inputs"]
    path.write_text(json.dumps(old))
    assert frame_done(tmp_path / "out", "0001", "f") == (True, "")


def test_manifest_lists_relative_paths_and_hashes(tmp_path):
    files = _frame(tmp_path, "0001", meshes=1)
    document = json.loads(write_manifest(tmp_path, "0001", files, "f").read_text())
    assert sorted(document["files"]) == ["json/0001.json", "label_2/0001.txt", "mesh/0001_0.ply"]
    assert all(len(h) == 64 for h in document["files"].values())


def test_removal_takes_the_frame_its_temporaries_and_nothing_else(tmp_path):
    mine = _frame(tmp_path, "0001", meshes=3)
    theirs = _frame(tmp_path, "00012", meshes=2)  # a frame id with 0001 as prefix
    write_manifest(tmp_path, "0001", mine, "f")
    stray = tmp_path / "mesh" / ".0001_7.ply.k2j3h4g5.tmp"
    stray.write_text("half")
    outside = tmp_path.parent / "keep.txt"
    outside.write_text("x")
    remove_frame_outputs(tmp_path, "0001")
    assert not any(f.exists() for f in mine) and not stray.exists()
    assert not manifest_path(tmp_path, "0001").exists()
    assert all(f.exists() for f in theirs) and outside.exists()


@pytest.mark.parametrize("bad", ["../x", "a/b", ".hidden", "a\\b", "", "x..y"])
def test_unsafe_frame_ids_are_refused(bad):
    with pytest.raises(ValueError, match="frame id"):
        check_frame_id(bad)


@pytest.mark.parametrize("good", ["000046_10", "frame-1", "a.b"])
def test_kitti_like_ids_pass(good):
    assert check_frame_id(good) == good


def test_a_run_asking_for_pictures_redoes_frames_done_without_them(tmp_path):
    files = _frame(tmp_path, "0001")
    write_manifest(tmp_path, "0001", files, "abc")
    assert frame_done(tmp_path, "0001", "abc", pictures=True) == (False, "no pictures")
    shots = [tmp_path / "pictures" / f"0001_{kind}.png" for kind in ("wireframes", "bev", "3d")]
    for shot in shots:
        shot.parent.mkdir(exist_ok=True)
        shot.write_bytes(b"png")
    write_manifest(tmp_path, "0001", files + shots, "abc")
    assert frame_done(tmp_path, "0001", "abc", pictures=True) == (True, "")
    assert frame_done(tmp_path, "0001", "abc") == (True, "")
