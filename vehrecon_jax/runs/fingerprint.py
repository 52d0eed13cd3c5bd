"""The fingerprint of a run's settings: config (seed included), shape model, CNN weights, the
detector's files and code version, hashed, so that ``--resume`` never mixes frames made with
other settings.

``run_fingerprint(config)`` returns the components (each a SHA-256 of the bytes it stands for, or
a version string) and ``fingerprint_id`` one short hex id of them all. The shape model and CNN
weights are hashed by content, so the same files under another path give the same components
apart from the config text, which records the paths.
"""

from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from pathlib import Path

from vehrecon_jax import __version__


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _sha256_folder(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(path.relative_to(folder).as_posix().encode() + b"\0")
        digest.update(sha256_file(path).encode())
    return digest.hexdigest()


def _code_commit() -> str | None:
    """The git commit of the source tree the package runs from, if it is a git checkout."""
    package = Path(__file__).resolve().parents[1]
    if not (package.parent / ".git").exists():
        return None
    try:
        result = subprocess.run(
            ["git", "-C", str(package.parent), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.strip() or None


def _content_sha256(path: Path) -> str | None:
    """SHA-256 of a file, or of a folder's files and names; None when neither exists (the run
    itself then reports the missing path)."""
    if path.is_file():
        return sha256_file(path)
    if path.is_dir():
        return _sha256_folder(path)
    return None


def detector_files_sha256(detect) -> dict:
    """Content hashes of the files ``[detect]`` reads: the verifiers, the box correction and a
    detections file or folder (``source`` other than ``stereo`` / ``labels``). The config text
    records only their paths, so a file rewritten in place must change the fingerprint here."""
    from vehrecon_jax.config import appearance_verifier_path, box_correction_path, verifier_path

    files = {
        "verifier": verifier_path(detect),
        "appearance_verifier": appearance_verifier_path(detect),
        "box_correction": box_correction_path(detect),
        "detections": None if detect.source in ("stereo", "labels") else Path(detect.source),
    }
    return {name: _content_sha256(path) for name, path in files.items() if path is not None}


@functools.cache
def run_fingerprint(config) -> dict:
    """Components of the settings fingerprint of ``config`` (cached per process: workers of a
    distributed run compute it once)."""
    from vehrecon_jax.config import dumps_toml
    from vehrecon_jax.shape.asset import TEMPLATE_ASSET, packaged_asset

    shape_path = (
        Path(config.shape.asm_path) if config.shape.asm_path else packaged_asset(TEMPLATE_ASSET)
    )
    cnn_path = config.cnn.weights_path
    return {
        "config_sha256": _sha256_bytes(dumps_toml(config).encode()),
        "seed": int(config.seed),
        "shape_model_sha256": sha256_file(shape_path) if shape_path.is_file() else None,
        "cnn_weights_sha256": _sha256_folder(Path(cnn_path)) if cnn_path else None,
        "detector_files_sha256": detector_files_sha256(config.detect),
        "code_version": __version__,
        "code_commit": _code_commit(),
    }


def fingerprint_id(components: dict) -> str:
    """16 hex digits standing for all ``components``."""
    return _sha256_bytes(json.dumps(components, sort_keys=True).encode())[:16]


def differences(old: dict, new: dict) -> list[str]:
    """Readable lines for the components that differ between two fingerprints."""
    lines = []
    for key in sorted(set(old) | set(new)):
        if old.get(key) != new.get(key):
            before, after = old.get(key), new.get(key)
            if isinstance(before, str) and len(before) > 16:
                before, after = before[:12] + "...", (after or "")[:12] + "..."
            lines.append(f"{key}: {before} -> {after}")
    return lines
