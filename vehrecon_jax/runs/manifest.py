"""A frame is done when its manifest says so: ``OUT/manifest/<id>.json``, written last and
atomically, lists every file the frame wrote with its SHA-256, the run's fingerprint, and the
SHA-256 of every input file the frame read (``inputs``: images, calibration, the labels or
detections file its detector read).

``--resume`` skips a frame only when its manifest exists, carries the run's fingerprint, every
listed file is there with the listed hash and every input still has the hash it had (an image or
calibration edited in place since is read again; a manifest written before inputs were recorded
is judged by its outputs alone). Before a frame is (re)done, :func:`remove_frame_outputs`
deletes whatever an earlier attempt left: the manifest first (so that a kill during the clean-up
leaves the frame "not done"), then the files it lists, then any file of the frame's naming
pattern (a mesh of a vehicle that the new attempt no longer has, outputs of a run killed before
its manifest). A frame that fails therefore leaves nothing stale behind.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from pathlib import Path

from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.fingerprint import sha256_file

MANIFEST_FOLDER = "manifest"

#: The pictures of a frame, ``OUT/pictures/<id>_<kind>.png`` (``reconstruct --pictures``).
PICTURE_KINDS = ("wireframes", "bev", "3d")
_PICTURES = "|".join(PICTURE_KINDS)

#: A frame id names files: letters, digits, '_', '-' and '.', not starting with '.'.
FRAME_ID = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]*$")


def check_frame_id(frame_id: str) -> str:
    """``frame_id`` if it is safe to join into output paths, else ValueError."""
    if not FRAME_ID.match(frame_id) or ".." in frame_id:
        raise ValueError(
            f"frame id {frame_id!r}: only letters, digits, '_', '-' and '.' (no path separators, "
            "no leading '.')"
        )
    return frame_id


def frame_ids_option(text: str | None, option: str = "--frames") -> list[str] | None:
    """The ids of a comma-separated ``--frames`` value (None when not given), each checked by
    :func:`check_frame_id`; a bad one is an InputError naming the option."""
    if not text:
        return None
    ids = [i.strip() for i in text.split(",") if i.strip()]
    for frame_id in ids:
        try:
            check_frame_id(frame_id)
        except ValueError as exc:
            raise InputError(option, str(exc)) from None
    return ids


def manifest_path(out: Path, frame_id: str) -> Path:
    return Path(out) / MANIFEST_FOLDER / f"{check_frame_id(frame_id)}.json"


def frames_of_other_settings(out: Path, fingerprint: str) -> list[str]:
    """Ids of the frames whose manifest in ``out`` records a fingerprint other than
    ``fingerprint`` (unreadable manifests included), sorted."""
    folder = Path(out) / MANIFEST_FOLDER
    other = []
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            recorded = json.loads(path.read_text()).get("fingerprint")
        except (OSError, ValueError, AttributeError):
            recorded = None
        if recorded != fingerprint:
            other.append(path.stem)
    return other


def frame_files(out: Path, frame_id: str) -> list[Path]:
    """Every existing output file of a frame, by the outputs' naming pattern."""
    out = Path(out)
    fixed = [
        out / "label_2" / f"{frame_id}.txt",
        out / "json" / f"{frame_id}.json",
        out / "vehicles" / f"{frame_id}.json",
    ]
    found = [p for p in fixed if p.is_file()]
    mesh = re.compile(rf"^{re.escape(frame_id)}_\d+\.ply$")
    if (out / "mesh").is_dir():
        found += sorted(p for p in (out / "mesh").iterdir() if mesh.match(p.name))
    pictures = re.compile(rf"^{re.escape(frame_id)}_({_PICTURES})\.png$")
    if (out / "pictures").is_dir():
        found += sorted(p for p in (out / "pictures").iterdir() if pictures.match(p.name))
    return found


def write_manifest(
    out: Path, frame_id: str, files: Iterable[Path], fingerprint: str, inputs: Iterable[Path] = ()
) -> Path:
    """Write the frame's manifest (atomic), listing ``files`` (relative to ``out``) and the
    ``inputs`` the frame read (absolute paths), each with its SHA-256."""
    out = Path(out)
    listed = {
        Path(f).resolve().relative_to(out.resolve()).as_posix(): sha256_file(f)
        for f in sorted(set(map(Path, files)))
    }
    read = {str(Path(f).resolve()): sha256_file(f) for f in sorted(set(map(Path, inputs)))}
    document = {"frame": frame_id, "fingerprint": fingerprint, "files": listed, "inputs": read}
    path = manifest_path(out, frame_id)
    atomic_write_text(path, json.dumps(document, indent=1, sort_keys=True) + "\n")
    return path


def frame_done(
    out: Path, frame_id: str, fingerprint: str, pictures: bool = False
) -> tuple[bool, str]:
    """Whether the frame is done for a run of ``fingerprint`` (and, with ``pictures``, has its
    pictures ``pictures/<id>_<kind>.png``), and why not."""
    path = manifest_path(out, frame_id)
    if not path.is_file():
        return False, "no manifest"
    try:
        document = json.loads(path.read_text())
        files = document["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return False, "unreadable manifest"
    if document.get("fingerprint") != fingerprint:
        return False, "made with other settings"
    if pictures:
        wanted = {f"pictures/{frame_id}_{kind}.png" for kind in PICTURE_KINDS}
        if not wanted <= set(files):
            return False, "no pictures"
    for relative, digest in files.items():
        target = Path(out) / relative
        if not target.is_file():
            return False, f"{relative} missing"
        if sha256_file(target) != digest:
            return False, f"{relative} changed"
    inputs = document.get("inputs", {})
    if not isinstance(inputs, dict):
        return False, "unreadable manifest"
    for source, digest in inputs.items():
        if not Path(source).is_file():
            return False, f"input {source} missing"
        if sha256_file(source) != digest:
            return False, f"input {source} changed"
    return True, ""


def remove_frame_outputs(out: Path, frame_id: str) -> None:
    """Delete a frame's manifest and outputs (module docstring)."""
    out = Path(out)
    path = manifest_path(out, frame_id)
    listed: list[Path] = []
    if path.is_file():
        try:
            listed = [out / r for r in json.loads(path.read_text()).get("files", {})]
        except (OSError, ValueError, AttributeError):
            listed = []
        path.unlink()
    inside = out.resolve()
    for target in listed + frame_files(out, frame_id) + _temporaries(out, frame_id):
        # a manifest names files under OUT only; anything else in it is not ours to delete
        if target.resolve().is_relative_to(inside):
            target.unlink(missing_ok=True)


def _temporaries(out: Path, frame_id: str) -> list[Path]:
    """Temporary files of the frame's atomic writes that a killed process left behind."""
    pattern = re.compile(
        rf"^\.{re.escape(frame_id)}(\.txt|\.json|_\d+\.ply|_({_PICTURES})\.png)\.\w+\.tmp$"
    )
    found = []
    for folder in ("label_2", "json", "vehicles", "mesh", "pictures", MANIFEST_FOLDER):
        if (out / folder).is_dir():
            found += [p for p in (out / folder).iterdir() if pattern.match(p.name)]
    return found
