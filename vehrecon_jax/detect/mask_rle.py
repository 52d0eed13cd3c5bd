"""COCO run-length encoding of binary masks (the form ``pycocotools.mask`` and Detectron /
MMDetection Mask R-CNN outputs use), without depending on pycocotools.

A mask of shape (H, W) is read in **column-major** order (down the first column, then the next);
``counts`` are the lengths of alternating runs of 0s and 1s, starting with 0s (a mask whose first
pixel is set starts with a run of 0 zeros). The compact string form of ``counts``
(``rleToString`` in pycocotools' ``maskApi.c``) stores each count, from the fourth on as the
difference to the count two places before, in a LEB128-like code of 5-bit groups with a
continuation bit (0x20) and sign bit (0x10) per character, offset by 48 into printable ASCII.
"""

from __future__ import annotations

import numpy as np

from vehrecon_jax.errors import InputError


def encode_counts(mask: np.ndarray) -> list[int]:
    """(H, W) bool -> uncompressed COCO counts (column-major runs, starting with zeros)."""
    flat = np.asarray(mask, dtype=bool).ravel(order="F")
    if flat.size == 0:
        return [0]
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    bounds = np.concatenate([[0], change, [flat.size]])
    runs = np.diff(bounds).tolist()
    return [0, *runs] if flat[0] else runs


def decode_counts(counts, size, source: str = "mask") -> np.ndarray:
    """Uncompressed COCO counts and ``size = [H, W]`` -> (H, W) bool mask."""
    height, width = (int(v) for v in size)
    counts = np.asarray(counts, dtype=np.int64)
    if counts.ndim != 1 or np.any(counts < 0):
        raise InputError(source, "RLE counts must be a list of non-negative integers")
    if counts.sum() != height * width:
        raise InputError(
            source,
            f"RLE counts sum to {int(counts.sum())}, "
            f"but size {height}x{width} has {height * width} pixels",
        )
    values = np.arange(counts.size) % 2 == 1
    flat = np.repeat(values, counts)
    return flat.reshape((width, height)).T.copy()


def counts_to_string(counts) -> str:
    """Uncompressed counts -> COCO's compact string (pycocotools ``rleToString``)."""
    out = []
    counts = [int(c) for c in counts]
    for i, count in enumerate(counts):
        x = count - counts[i - 2] if i > 2 else count
        more = True
        while more:
            c = x & 0x1F
            x >>= 5  # arithmetic shift, as on the C long
            more = (x != -1) if (c & 0x10) else (x != 0)
            if more:
                c |= 0x20
            out.append(chr(c + 48))
    return "".join(out)


def string_to_counts(text: str, source: str = "mask") -> list[int]:
    """COCO's compact string -> uncompressed counts (pycocotools ``rleFrString``)."""
    counts: list[int] = []
    p = 0
    while p < len(text):
        x, k, more = 0, 0, True
        while more:
            if p >= len(text):
                raise InputError(source, "RLE string ends inside a number")
            c = ord(text[p]) - 48
            if not 0 <= c < 64:
                raise InputError(source, f"RLE string has an invalid character {text[p]!r}")
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(counts) > 2:
            x += counts[-2]
        counts.append(x)
    return counts


def encode_mask(mask: np.ndarray) -> dict:
    """(H, W) bool -> ``{"size": [H, W], "counts": "<compact string>"}`` (COCO RLE)."""
    mask = np.asarray(mask, dtype=bool)
    return {
        "size": [int(mask.shape[0]), int(mask.shape[1])],
        "counts": counts_to_string(encode_counts(mask)),
    }


def decode_mask(rle: dict, source: str = "mask") -> np.ndarray:
    """COCO RLE dict (``counts`` a compact string or a list of ints) -> (H, W) bool."""
    if not isinstance(rle, dict) or "size" not in rle or "counts" not in rle:
        raise InputError(source, "RLE must be an object with 'size' [H, W] and 'counts'")
    size = rle["size"]
    if not (
        isinstance(size, list | tuple)
        and len(size) == 2
        and all(isinstance(v, int) and v > 0 for v in size)
    ):
        raise InputError(source, f"RLE size must be [H, W] of positive integers, got {size!r}")
    counts = rle["counts"]
    if isinstance(counts, str):
        counts = string_to_counts(counts, source)
    elif not (isinstance(counts, list) and all(isinstance(v, int) for v in counts)):
        raise InputError(source, "RLE counts must be a string or a list of integers")
    return decode_counts(counts, size, source)
