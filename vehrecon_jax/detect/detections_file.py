"""The external detections file: boxes and instance masks for one image, as JSON.

This is how detections made elsewhere (e.g. a Mask R-CNN run on another machine) enter the
pipeline, and what ``vehrecon detect`` writes. The format is specified, with an example, in
``docs/detections_format.md``; in short::

    {"format": "vehrecon-detections", "version": 1,
     "image": "image_2/000046_10.png", "height": 375, "width": 1242,
     "detections": [
       {"box": [x1, y1, x2, y2], "score": 0.97, "label": "Car",
        "mask": {"size": [375, 1242], "counts": "<COCO RLE string or list of ints>"}},
       {"box": [...], "score": 0.5, "label": "Car", "mask_png": "000046_10_masks/1.png"},
       {"box": [...]}]}

A detection has at most one of ``mask`` (COCO RLE, :mod:`~vehrecon_jax.detect.mask_rle`) and
``mask_png`` (an 8-bit or 16-bit single-channel PNG, relative to the JSON file's folder, nonzero
pixels = mask); with neither, the box's pixels stand in for the mask.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from vehrecon_jax.data.atomic import atomic_write_bytes, atomic_write_text
from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.detect.mask_rle import decode_mask, encode_mask
from vehrecon_jax.errors import InputError

FORMAT_NAME = "vehrecon-detections"
FORMAT_VERSION = 1


def write_detections(
    path: str | Path,
    detections: Sequence[Detection],
    image_shape: tuple[int, int],
    image: str = "",
    mask_format: str = "rle",
) -> None:
    """Writes detections atomically.

    Args:
      image_shape: (H, W) of the left image.
      image: the image's path, stored for people (not used when reading).
      mask_format: ``"rle"`` (masks inline) or ``"png"`` (one PNG per mask in
        ``<stem>_masks/<index>.png`` beside the file, 255 = mask).
    """
    if mask_format not in ("rle", "png"):
        raise ValueError(f"mask_format must be 'rle' or 'png', got {mask_format!r}")
    path = Path(path)
    height, width = (int(v) for v in image_shape)
    rows = []
    for index, detection in enumerate(detections):
        row = {
            "box": [round(float(v), 2) for v in detection.box],
            "score": round(float(detection.score), 6),
            "label": detection.label,
        }
        if detection.mask is not None:
            if detection.mask.shape != (height, width):
                raise ValueError(
                    f"detection {index}: mask {detection.mask.shape} != image {(height, width)}"
                )
            if mask_format == "rle":
                row["mask"] = encode_mask(detection.mask)
            else:
                relative = Path(f"{path.stem}_masks") / f"{index}.png"
                ok, encoded = cv2.imencode(".png", detection.mask.astype(np.uint8) * 255)
                if not ok:
                    raise RuntimeError(f"{path}: PNG encoding of mask {index} failed")
                atomic_write_bytes(path.parent / relative, encoded.tobytes())
                row["mask_png"] = relative.as_posix()
        rows.append(row)
    header = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "image": str(image),
        "height": height,
        "width": width,
    }
    # one detection per line: readable, and diffs stay small
    lines = [f"  {json.dumps(key)}: {json.dumps(value)}," for key, value in header.items()]
    body = ",\n".join(f"    {json.dumps(row)}" for row in rows)
    text = "{\n" + "\n".join(lines) + '\n  "detections": [' + (f"\n{body}\n  " if rows else "")
    atomic_write_text(path, text + "]\n}\n")


def _number_list(value, length: int, where: str, path: Path) -> list[float]:
    if not (isinstance(value, list) and len(value) == length):
        raise InputError(path, f"{where}: expected a list of {length} numbers, got {value!r}")
    if not all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
    ):
        raise InputError(path, f"{where}: expected finite numbers, got {value!r}")
    return [float(v) for v in value]


def read_detections(
    path: str | Path, image_shape: tuple[int, int] | None = None
) -> list[Detection]:
    """Reads a detections file; every problem raises InputError naming the file and the entry.

    Args:
      image_shape: (H, W) the masks must have (the left image's size); None: take the file's
        ``height``/``width``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "detections file does not exist")
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, f"not valid JSON: {exc}") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT_NAME:
        raise InputError(path, f'not a detections file (need "format": "{FORMAT_NAME}")')
    if document.get("version") != FORMAT_VERSION:
        raise InputError(
            path, f"unsupported version {document.get('version')!r} (this reader: {FORMAT_VERSION})"
        )
    height, width = document.get("height"), document.get("width")
    if not (isinstance(height, int) and isinstance(width, int) and height > 0 and width > 0):
        raise InputError(
            path, f"height and width must be positive integers, got {height!r}, {width!r}"
        )
    if image_shape is not None and tuple(image_shape) != (height, width):
        raise InputError(
            path,
            f"made for a {width}x{height} image, "
            f"but the image is {image_shape[1]}x{image_shape[0]}",
        )
    rows = document.get("detections")
    if not isinstance(rows, list):
        raise InputError(path, "'detections' must be a list")
    detections = []
    for index, row in enumerate(rows):
        where = f"detections[{index}]"
        if not isinstance(row, dict):
            raise InputError(path, f"{where}: expected an object")
        unknown = set(row) - {"box", "score", "label", "mask", "mask_png"}
        if unknown:
            raise InputError(path, f"{where}: unknown keys {sorted(unknown)}")
        box = _number_list(row.get("box"), 4, f"{where}.box", path)
        score = row.get("score", 1.0)
        if not (
            isinstance(score, int | float) and not isinstance(score, bool) and 0.0 <= score <= 1.0
        ):
            raise InputError(path, f"{where}.score: expected a number in [0, 1], got {score!r}")
        label = row.get("label", "Car")
        if not isinstance(label, str) or not label:
            raise InputError(path, f"{where}.label: expected a non-empty string, got {label!r}")
        if "mask" in row and "mask_png" in row:
            raise InputError(path, f"{where}: give 'mask' or 'mask_png', not both")
        mask = None
        if "mask" in row:
            mask = decode_mask(row["mask"], source=f"{path}: {where}.mask")
        elif "mask_png" in row:
            mask = _read_mask_png(path, row["mask_png"], where)
        if mask is not None and mask.shape != (height, width):
            raise InputError(
                path, f"{where}: mask is {mask.shape[1]}x{mask.shape[0]}, image {width}x{height}"
            )
        detections.append(
            Detection(
                box=box, mask=mask, score=float(score), label=label, source=f"{path}: {where}"
            )
        )
    return detections


def _read_mask_png(path: Path, relative, where: str) -> np.ndarray:
    if not isinstance(relative, str) or not relative:
        raise InputError(path, f"{where}.mask_png: expected a relative path")
    mask_path = path.parent / relative
    if not mask_path.is_file():
        raise InputError(mask_path, f"mask PNG of {where} in {path} does not exist")
    raw = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.ndim != 2:
        raise InputError(mask_path, "mask PNG must be a readable single-channel image")
    return raw > 0
