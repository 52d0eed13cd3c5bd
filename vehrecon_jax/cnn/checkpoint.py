"""Weights on disk: flax msgpack serialization with the configuration stored beside them.

A weights folder holds

- ``weights.msgpack``: ``{"params", "batch_stats"}`` (what inference needs);
- ``cnn.json``: the :class:`~vehrecon_jax.cnn.model.Architecture`, the crop size, the type and
  keypoint names the channels refer to, the training configuration and provenance;
- during training also ``train_state.msgpack`` (optimizer state, epoch, plateau counters, PRNG
  key) and ``history.json``, so a run can resume where it stopped.

All files are written atomically (:mod:`vehrecon_jax.data.atomic`).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
from flax import serialization

from vehrecon_jax.cnn.model import Architecture, init_variables
from vehrecon_jax.data.atomic import atomic_write_bytes, atomic_write_text
from vehrecon_jax.errors import InputError

WEIGHTS_FILE = "weights.msgpack"
META_FILE = "cnn.json"
STATE_FILE = "train_state.msgpack"


def save_weights(folder, variables, arch: Architecture, input_size: int, meta: dict) -> None:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    payload = {"params": variables["params"], "batch_stats": variables["batch_stats"]}
    atomic_write_bytes(folder / WEIGHTS_FILE, serialization.to_bytes(payload))
    record = dict(meta)
    record["architecture"] = dataclasses.asdict(arch)
    record["input_size"] = int(input_size)
    atomic_write_text(folder / META_FILE, json.dumps(record, indent=2, sort_keys=True) + "\n")


def read_meta(folder) -> dict:
    path = Path(folder) / META_FILE
    if not path.is_file():
        raise InputError(path, "no CNN configuration beside the weights")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(path, f"not valid JSON: {exc}") from None


def architecture_of(meta: dict, source) -> Architecture:
    try:
        arch = dict(meta["architecture"])
        for key in ("widths", "block_convs", "viewpoint_levels"):
            arch[key] = tuple(arch[key])
        return Architecture(**arch)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(source, f"bad architecture record: {exc}") from None


def load_weights(path) -> tuple[Architecture, dict, dict]:
    """(architecture, variables, meta) from a weights folder (or its ``weights.msgpack``)."""
    path = Path(path)
    folder = path.parent if path.is_file() else path
    weights = folder / WEIGHTS_FILE
    if not weights.is_file():
        raise InputError(weights, "CNN weights file does not exist")
    meta = read_meta(folder)
    arch = architecture_of(meta, folder / META_FILE)
    template = init_variables(arch, jax.random.key(0), int(meta.get("input_size", 224)))
    template = {"params": template["params"], "batch_stats": template["batch_stats"]}
    try:
        variables = serialization.from_bytes(template, weights.read_bytes())
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(weights, f"weights do not match the stored architecture: {exc}") from None
    return arch, variables, meta
