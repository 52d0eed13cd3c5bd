"""KITTI file formats (object benchmark and stereo 2015), read and write, and a lazy dataset reader.

Formats (Geiger et al., KITTI devkit readme):

- calib: ``KEY: v1 v2 ...`` lines. Object calibs hold P0-P3 (3x4), R0_rect (3x3),
  Tr_velo_to_cam and Tr_imu_to_velo (3x4); stereo-2015 calibs as shipped here hold only P2, P3
  (the raw ``calib_cam_to_cam`` names ``P_rect_02``/``P_rect_03`` are accepted as aliases).
- label_2: one object per line, 15 fields, a 16th (score) in result files:
  ``type truncated occluded alpha x1 y1 x2 y2 h w l x y z rotation_y [score]``; the 3D location
  is the bottom centre of the box in the rectified camera-0 frame.
- velodyne: float32 (N, 4) x, y, z, reflectance, row-major, no header.
- disparity (stereo 2015): 16-bit PNG, ``disparity = value / 256``, 0 = invalid.

Every reader raises :class:`~vehrecon_jax.errors.InputError` naming the file and the problem.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from vehrecon_jax.data.atomic import atomic_open, atomic_write_bytes, atomic_write_text
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig

_CALIB_SHAPES = {
    "P0": (3, 4),
    "P1": (3, 4),
    "P2": (3, 4),
    "P3": (3, 4),
    "R0_rect": (3, 3),
    "Tr_velo_to_cam": (3, 4),
    "Tr_imu_to_velo": (3, 4),
}
_CALIB_ALIASES = {"P_rect_02": "P2", "P_rect_03": "P3", "R_rect_00": "R0_rect", "R0": "R0_rect"}


# ----------------------------------------------------------------------------------------------
# Calibration


@dataclasses.dataclass(frozen=True)
class Calibration:
    """A KITTI calibration. P2/P3 always present; the rest optional (stereo-2015 form)."""

    P2: np.ndarray
    P3: np.ndarray
    P0: np.ndarray | None = None
    P1: np.ndarray | None = None
    R0_rect: np.ndarray | None = None
    Tr_velo_to_cam: np.ndarray | None = None
    Tr_imu_to_velo: np.ndarray | None = None
    source: str | None = None

    @property
    def rig(self) -> StereoRig:
        return StereoRig.from_projections(self.P2, self.P3)

    def velodyne_to_cam0(self, points: np.ndarray) -> np.ndarray:
        """LiDAR points (N, >=3) -> rectified camera-0 frame: ``R0_rect Tr_velo_to_cam [x; 1]``."""
        if self.Tr_velo_to_cam is None:
            raise InputError(self.source, "calibration has no Tr_velo_to_cam (stereo-2015 form?)")
        r0 = np.eye(3) if self.R0_rect is None else self.R0_rect
        xyz = np.asarray(points, dtype=np.float64)[:, :3]
        return (xyz @ self.Tr_velo_to_cam[:, :3].T + self.Tr_velo_to_cam[:, 3]) @ r0.T


def read_calib(path: str | Path) -> Calibration:
    """Reads an object or stereo-2015 calibration file."""
    path = Path(path)
    text = _read_text(path)
    values: dict[str, np.ndarray] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or ":" not in line:
            continue
        key, _, rest = line.partition(":")
        key = _CALIB_ALIASES.get(key.strip(), key.strip())
        if key not in _CALIB_SHAPES:
            continue  # other keys of calib_cam_to_cam (S_, K_, D_, ...) are not needed
        try:
            numbers = np.array([float(tok) for tok in rest.split()], dtype=np.float64)
        except ValueError as exc:
            raise InputError(
                path, f"line {number}: {key} has a non-numeric value ({exc})"
            ) from None
        shape = _CALIB_SHAPES[key]
        if numbers.size != shape[0] * shape[1]:
            raise InputError(
                path,
                f"line {number}: {key} has {numbers.size} values, expected {shape[0] * shape[1]}",
            )
        if not np.all(np.isfinite(numbers)):
            raise InputError(path, f"line {number}: {key} has non-finite values")
        values[key] = numbers.reshape(shape)
    for key in ("P2", "P3"):
        if key not in values:
            raise InputError(path, f"calibration is missing {key}")
    calib = Calibration(source=str(path), **values)
    try:
        calib.rig  # noqa: B018 -- validates focal length, shared K and baseline
    except ValueError as exc:
        raise InputError(path, f"P2/P3 do not form a rectified stereo pair: {exc}") from None
    return calib


def write_calib(path: str | Path, calib: Calibration) -> None:
    """Writes the calibration in the object format (keys that are None are left out)."""
    lines = []
    for key in ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"):
        value = getattr(calib, key)
        if value is not None:
            lines.append(f"{key}: " + " ".join(f"{v:.12e}" for v in np.ravel(value)))
    atomic_write_text(path, "\n".join(lines) + "\n")


# ----------------------------------------------------------------------------------------------
# Labels


@dataclasses.dataclass(frozen=True)
class Label:
    """One row of a KITTI ``label_2`` file.

    Attributes:
      type: 'Car', 'Van', 'Truck', 'Pedestrian', ..., 'DontCare'.
      truncated: in [0, 1] (-1 if unknown).
      occluded: 0 fully visible, 1 partly, 2 largely, 3 unknown (-1 if unknown).
      alpha: observation angle in [-pi, pi].
      bbox: (x1, y1, x2, y2) left-image pixels.
      dimensions: (h, w, l) metres.
      location: (x, y, z) bottom centre in the rectified camera-0 frame, metres.
      rotation_y: heading about y of camera 0, in [-pi, pi].
      score: detection confidence (result files only).
    """

    type: str
    truncated: float
    occluded: int
    alpha: float
    bbox: tuple[float, float, float, float]
    dimensions: tuple[float, float, float]
    location: tuple[float, float, float]
    rotation_y: float
    score: float | None = None


# KITTI writes "don't know" fields as bare integers (-1, -10, -1000), all else with 2 decimals.
_SENTINELS = (-1.0, -10.0, -1000.0)


def _format_field(value: float) -> str:
    if value in _SENTINELS:
        return str(int(value))
    return f"{value:.2f}"


def format_label(label: Label) -> str:
    """One label as a KITTI text row (no newline); the inverse of :func:`parse_label`."""
    fields = [
        label.type,
        _format_field(label.truncated),
        str(int(label.occluded)),
        _format_field(label.alpha),
        *(_format_field(v) for v in label.bbox),
        *(_format_field(v) for v in label.dimensions),
        *(_format_field(v) for v in label.location),
        _format_field(label.rotation_y),
    ]
    if label.score is not None:
        fields.append(f"{label.score:.6g}")
    return " ".join(fields)


def parse_label(line: str, source: str | Path | None = None, number: int | None = None) -> Label:
    where = source if number is None else f"{source}:{number}"
    tokens = line.split()
    if len(tokens) not in (15, 16):
        raise InputError(
            where, f"label row has {len(tokens)} fields, expected 15 (or 16 with score)"
        )
    try:
        nums = [float(tok) for tok in tokens[1:]]
    except ValueError as exc:
        raise InputError(where, f"label row has a non-numeric field ({exc})") from None
    if not all(np.isfinite(nums)):
        raise InputError(where, "label row has a non-finite field")
    return Label(
        type=tokens[0],
        truncated=nums[0],
        occluded=int(nums[1]),
        alpha=nums[2],
        bbox=tuple(nums[3:7]),
        dimensions=tuple(nums[7:10]),
        location=tuple(nums[10:13]),
        rotation_y=nums[13],
        score=nums[14] if len(nums) == 15 else None,
    )


def read_labels(path: str | Path) -> list[Label]:
    path = Path(path)
    text = _read_text(path, allow_empty=True)
    return [
        parse_label(line, path, number)
        for number, line in enumerate(text.splitlines(), start=1)
        if line.strip()
    ]


def write_labels(path: str | Path, labels: Sequence[Label]) -> None:
    """Writes a label file atomically; an empty list writes an empty file (no detections)."""
    atomic_write_text(path, "".join(format_label(label) + "\n" for label in labels))


# ----------------------------------------------------------------------------------------------
# Velodyne, disparity, images


def read_velodyne(path: str | Path) -> np.ndarray:
    """(N, 4) float32: x, y, z (LiDAR frame, metres), reflectance."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "Velodyne file does not exist")
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size % 4:
        raise InputError(path, f"Velodyne file has {raw.size} floats, not a multiple of 4")
    return raw.reshape(-1, 4)


def write_velodyne(path: str | Path, points: np.ndarray) -> None:
    points = np.ascontiguousarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 4:
        raise ValueError(f"Velodyne points must be (N, 4), got {points.shape}")
    atomic_write_bytes(path, points.tobytes())


def read_disparity_png(path: str | Path) -> np.ndarray:
    """KITTI 16-bit disparity PNG -> float32 disparity in pixels, 0 where invalid."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "disparity file does not exist")
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise InputError(path, "not a readable image")
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise InputError(
            path, f"disparity PNG must be 16-bit single channel, got {raw.dtype} {raw.shape}"
        )
    return raw.astype(np.float32) / 256.0


def write_disparity_png(path: str | Path, disparity: np.ndarray) -> None:
    """float disparity (pixels; <= 0 or non-finite = invalid) -> KITTI 16-bit PNG."""
    disparity = np.asarray(disparity, dtype=np.float64)
    valid = np.isfinite(disparity) & (disparity > 0)
    raw = np.zeros(disparity.shape, dtype=np.uint16)
    raw[valid] = np.clip(np.round(disparity[valid] * 256.0), 1, 65535).astype(np.uint16)
    ok, encoded = cv2.imencode(".png", raw)
    if not ok:
        raise RuntimeError(f"{path}: PNG encoding failed")
    atomic_write_bytes(path, encoded.tobytes())


def read_image(path: str | Path) -> np.ndarray:
    """8-bit image as (H, W, 3) RGB uint8 (grey images are expanded)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "image file does not exist")
    if path.stat().st_size == 0:
        raise InputError(path, "image file is empty")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(path, "not a readable image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_stereo_pair(left: str | Path, right: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Reads a rectified pair and checks that the two images have one size."""
    image_l, image_r = read_image(left), read_image(right)
    if image_l.shape != image_r.shape:
        raise InputError(
            right,
            f"right image is {image_r.shape[1]}x{image_r.shape[0]} but left image {left} is "
            f"{image_l.shape[1]}x{image_l.shape[0]}",
        )
    return image_l, image_r


def write_image(path: str | Path, image_rgb: np.ndarray) -> None:
    suffix = Path(path).suffix or ".png"
    ok, encoded = cv2.imencode(suffix, cv2.cvtColor(np.asarray(image_rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"{path}: image encoding failed")
    atomic_write_bytes(path, encoded.tobytes())


def _read_text(path: Path, allow_empty: bool = False) -> str:
    if not path.is_file():
        raise InputError(path, "file does not exist")
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        raise InputError(
            path, f"not a text file (not UTF-8: {exc.reason} at byte {exc.start})"
        ) from None
    if not allow_empty and not text.strip():
        raise InputError(path, "file is empty")
    return text


# ----------------------------------------------------------------------------------------------
# Dataset layout


@dataclasses.dataclass(frozen=True)
class Frame:
    """One frame of a KITTI-layout root. Paths only; the ``load_*`` methods read on demand."""

    id: str
    root: Path

    def path(self, folder: str, suffix: str) -> Path:
        return self.root / folder / f"{self.id}{suffix}"

    @property
    def left_path(self) -> Path:
        return self.path("image_2", ".png")

    @property
    def right_path(self) -> Path:
        return self.path("image_3", ".png")

    @property
    def calib_path(self) -> Path:
        exact = self.path("calib", ".txt")
        if exact.is_file() or "_" not in self.id:
            return exact
        # stereo 2015 names images 000046_10 but calibrations 000046
        return self.root / "calib" / f"{self.id.split('_')[0]}.txt"

    @property
    def has_right(self) -> bool:
        return self.right_path.is_file()

    @property
    def has_labels(self) -> bool:
        return self.path("label_2", ".txt").is_file()

    @property
    def has_velodyne(self) -> bool:
        return self.path("velodyne", ".bin").is_file()

    def load_left(self) -> np.ndarray:
        return read_image(self.left_path)

    def load_stereo(self) -> tuple[np.ndarray, np.ndarray]:
        return read_stereo_pair(self.left_path, self.right_path)

    def load_calib(self) -> Calibration:
        return read_calib(self.calib_path)

    def load_labels(self) -> list[Label]:
        return read_labels(self.path("label_2", ".txt"))

    def load_velodyne(self) -> np.ndarray:
        return read_velodyne(self.path("velodyne", ".bin"))


class KittiDataset:
    """A KITTI-layout root: ``ROOT/training/{image_2,image_3,calib,label_2,velodyne}`` or a folder
    holding ``image_2/`` etc. directly. Frame ids are the stems of ``image_2/*.png``.
    """

    def __init__(self, root: str | Path, split: str = "training"):
        root = Path(root)
        if (root / split / "image_2").is_dir():
            root = root / split
        if not (root / "image_2").is_dir():
            raise InputError(root, f"not a KITTI layout: no image_2/ (nor {split}/image_2/) folder")
        self.root = root

    def frame_ids(self) -> list[str]:
        return sorted(p.stem for p in (self.root / "image_2").glob("*.png"))

    def frame(self, frame_id: str) -> Frame:
        frame = Frame(frame_id, self.root)
        if not frame.left_path.is_file():
            raise InputError(frame.left_path, f"frame {frame_id} has no left image")
        return frame

    def frames(self, ids: Sequence[str] | None = None) -> Iterator[Frame]:
        """Yields frames lazily (nothing is read until a ``load_*`` method is called)."""
        for frame_id in self.frame_ids() if ids is None else ids:
            yield self.frame(frame_id)

    def __len__(self) -> int:
        return len(self.frame_ids())


__all__ = [
    "Calibration",
    "Frame",
    "KittiDataset",
    "Label",
    "atomic_open",
    "format_label",
    "parse_label",
    "read_calib",
    "read_disparity_png",
    "read_image",
    "read_labels",
    "read_stereo_pair",
    "read_velodyne",
    "write_calib",
    "write_disparity_png",
    "write_image",
    "write_labels",
    "write_velodyne",
]
