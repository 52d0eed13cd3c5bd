"""CAD vehicle meshes: ApolloCar3D JSON and Gazebo OBJ/DAE models, canonicalised to the vehicle
frame V (x forward, y left, z up, origin at the bottom centre of the bounding box), in metres,
with a type label of the ASM's type set.

Sources (see ``data_cards/``):

- **ApolloCar3D** ``*.json``: ``{"car_type", "vertices", "faces"}``; metres, bounding-box
  centred, x right, y down, z forward; faces 1-based. V = (z, -x, -y) of the source.
- **Gazebo** model folders (``model.sdf`` + ``meshes/*.obj|*.dae``): loaded with trimesh; the
  unit is the ``<scale>`` of the model's mesh in ``model.sdf`` or, if absent, the COLLADA
  ``<unit meter=...>``. All five models are z up with the length along y; which end of y is the
  front is recorded per model in ``GAZEBO_FRONT`` (read off each mesh: the hood end is lower
  than the roof and, for the pickup and the SUV, agrees with their sdf yaw of -90 deg).

Type mapping (``TYPE_MAPPING``; the type set is data: a model learned from other CAD sets may
have other types): ApolloCar3D ``2x`` -> compact, ``3x`` -> sedan, ``SUV`` -> SUV, refined by
name hints (``-liangxiang`` estate, ``MPV`` van, ``paoche`` sports); Gazebo hatchback ->
compact, prius_hybrid -> sedan, suv -> SUV, pickup -> truck, ambulance -> van.

- **Plain OBJ files** (any ``*.obj`` outside a Gazebo model folder): read with trimesh, assumed
  to be in metres and already in V's axes (x forward, y left, z up) unless a sidecar
  ``<name>.json`` says otherwise: ``{"type": "sedan", "scale": 0.01, "up": "y", "forward": "-z"}``
  (axes as signed letters). The type defaults to the first type name found in the file name
  (e.g. ``my_suv_03.obj`` -> SUV), else sedan. Only the origin is canonicalised.

API: :func:`list_cad_models` (cheap listing: id, type, source, path) and :func:`load_cad_mesh`
(``trimesh.Trimesh`` in V), or :func:`load_cad_models` for both.
"""

from __future__ import annotations

import dataclasses
import json
import re
import warnings
from pathlib import Path

import numpy as np
import trimesh

from vehrecon_jax.errors import InputError

APOLLO_TYPES = {"2x": "compact", "3x": "sedan", "SUV": "SUV"}
#: Name hints that refine the ApolloCar3D label (substring, case-insensitive -> type).
APOLLO_NAME_HINTS = (("liangxiang", "estate"), ("mpv", "van"), ("paoche", "sports"))
GAZEBO_TYPES = {
    "hatchback": "compact",
    "prius_hybrid": "sedan",
    "suv": "SUV",
    "pickup": "truck",
    "ambulance": "van",
}
#: Sign of the mesh y axis that points to the vehicle's front, per Gazebo model.
GAZEBO_FRONT = {"hatchback": -1, "prius_hybrid": -1, "suv": 1, "pickup": 1, "ambulance": -1}
TYPE_MAPPING = {
    "apollocar3d": APOLLO_TYPES,
    "apollocar3d_hints": dict(APOLLO_NAME_HINTS),
    "gazebo": GAZEBO_TYPES,
}

#: ApolloCar3D (x right, y down, z forward) -> V (x forward, y left, z up).
APOLLO_TO_V = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])


@dataclasses.dataclass(frozen=True)
class CadEntry:
    """One CAD model found on disk (not yet loaded)."""

    model_id: str  # "<source>/<name>"
    source: str  # "apollocar3d" | "gazebo" | "obj"
    source_label: str  # the label the source gives (car_type, or the Gazebo model name)
    type_name: str  # our type
    path: Path  # the JSON file, or the Gazebo model folder


@dataclasses.dataclass(frozen=True)
class CadModel:
    entry: CadEntry
    mesh: trimesh.Trimesh  # in V, metres

    @property
    def model_id(self) -> str:
        return self.entry.model_id

    @property
    def type_name(self) -> str:
        return self.entry.type_name


def apollo_type(car_type: str, name: str) -> str:
    """Our type for an ApolloCar3D label and model name (name hints first)."""
    lowered = name.lower()
    for hint, type_name in APOLLO_NAME_HINTS:
        if hint in lowered:
            return type_name
    if car_type not in APOLLO_TYPES:
        raise KeyError(car_type)
    return APOLLO_TYPES[car_type]


def _apollo_entry(path: Path) -> CadEntry:
    try:
        with open(path) as f:
            head = f.read(4096)
        match = re.search(r'"car_type"\s*:\s*"([^"]*)"', head)
        car_type = match.group(1) if match else json.loads(path.read_text())["car_type"]
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(path, f"not an ApolloCar3D model JSON ({exc})") from exc
    try:
        type_name = apollo_type(car_type, path.stem)
    except KeyError:
        raise InputError(path, f"unknown car_type {car_type!r}") from None
    return CadEntry(f"apollocar3d/{path.stem}", "apollocar3d", car_type, type_name, path)


def _gazebo_entry(folder: Path) -> CadEntry:
    name = folder.name
    if name not in GAZEBO_TYPES:
        raise InputError(folder, f"Gazebo model {name!r} has no type mapping / front direction")
    return CadEntry(f"gazebo/{name}", "gazebo", name, GAZEBO_TYPES[name], folder)


#: Types recognised in the names of plain OBJ files (lower case -> type).
OBJ_NAME_TYPES = {
    name.lower(): name for name in ("compact", "sedan", "SUV", "estate", "sports", "truck", "van")
}
_AXES = {"x": 0, "y": 1, "z": 2}


def _signed_axis(text: str, where: Path) -> np.ndarray:
    text = text.strip().lower()
    sign = -1.0 if text.startswith("-") else 1.0
    letter = text.lstrip("+-")
    if letter not in _AXES:
        raise InputError(where, f"axis must be one of x, y, z with an optional sign, got {text!r}")
    axis = np.zeros(3)
    axis[_AXES[letter]] = sign
    return axis


def _obj_sidecar(path: Path) -> dict:
    sidecar = path.with_suffix(".json")
    if not sidecar.is_file():
        return {}
    try:
        meta = json.loads(sidecar.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(sidecar, f"not a readable JSON sidecar ({exc})") from exc
    if not isinstance(meta, dict) or "car_type" in meta:
        return {}  # an ApolloCar3D model of the same name, not a sidecar
    return meta


def _obj_entry(path: Path) -> CadEntry:
    meta = _obj_sidecar(path)
    type_name = meta.get("type")
    if type_name is None:
        words = re.split(r"[^a-z]+", path.stem.lower())
        type_name = next((OBJ_NAME_TYPES[w] for w in words if w in OBJ_NAME_TYPES), "sedan")
    return CadEntry(f"obj/{path.stem}", "obj", path.name, str(type_name), path)


def load_obj(path: Path) -> trimesh.Trimesh:
    """A plain OBJ file in V (see the module docstring for the sidecar)."""
    meta = _obj_sidecar(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # material notes of the loader
        try:
            loaded = trimesh.load(path, force="mesh", process=False, skip_materials=True)
        except (ImportError, ValueError, OSError, IndexError) as exc:
            raise InputError(path, f"cannot load mesh ({exc})") from exc
    if len(getattr(loaded, "faces", ())) == 0:
        raise InputError(path, "mesh has no faces")
    v = np.asarray(loaded.vertices, dtype=np.float64) * float(meta.get("scale", 1.0))
    up = _signed_axis(meta.get("up", "z"), path)
    forward = _signed_axis(meta.get("forward", "x"), path)
    if abs(up @ forward) > 0:
        raise InputError(path, "sidecar 'up' and 'forward' must be different axes")
    left = np.cross(up, forward)
    v_v = v @ np.stack([forward, left, up], axis=1)
    return trimesh.Trimesh(canonicalise(v_v), np.asarray(loaded.faces), process=False)


def list_cad_models(folders) -> list[CadEntry]:
    """All CAD models under the folders (searched recursively), sorted by id.

    ApolloCar3D: ``*.json`` files; Gazebo: folders with a ``model.sdf``; plain ``*.obj`` files
    elsewhere (with optional ``<name>.json`` sidecars, which are not ApolloCar3D models).
    """
    if isinstance(folders, str | Path):
        folders = [folders]
    entries: dict[str, CadEntry] = {}
    for folder in map(Path, folders):
        if not folder.is_dir():
            raise InputError(folder, "CAD folder not found")
        gazebo_folders = [sdf.parent for sdf in sorted(folder.rglob("model.sdf"))]
        for path in sorted(folder.rglob("*.json")):
            if path.with_suffix(".obj").is_file():
                continue  # a sidecar of an OBJ file
            entry = _apollo_entry(path)
            entries[entry.model_id] = entry
        for model_folder in gazebo_folders:
            entry = _gazebo_entry(model_folder)
            entries[entry.model_id] = entry
        for path in sorted(folder.rglob("*.obj")):
            if any(g in path.parents for g in gazebo_folders):
                continue  # a Gazebo model's own mesh
            entry = _obj_entry(path)
            entries[entry.model_id] = entry
    if not entries:
        raise InputError(folders[0] if folders else None, "no CAD models found")
    return [entries[k] for k in sorted(entries)]


def canonicalise(vertices: np.ndarray) -> np.ndarray:
    """Translate vertices (already axis-aligned in V's axes) to the bottom centre of their box."""
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    origin = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return v - origin


def load_apollo(path: Path) -> trimesh.Trimesh:
    try:
        data = json.loads(Path(path).read_text())
        vertices = np.asarray(data["vertices"], dtype=np.float64)
        faces = np.asarray(data["faces"], dtype=np.int64) - 1
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(path, f"not an ApolloCar3D model JSON ({exc})") from exc
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(path, "vertices and faces must be N x 3")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(path, "face index out of range (faces must be 1-based)")
    return trimesh.Trimesh(canonicalise(vertices @ APOLLO_TO_V.T), faces, process=False)


def _gazebo_mesh_and_scale(folder: Path) -> tuple[Path, float | None]:
    sdf = (folder / "model.sdf").read_text()
    uri = re.search(r"<uri>\s*model://[^/]+/([^<\s]+)\s*</uri>", sdf)
    if not uri:
        raise InputError(folder / "model.sdf", "no mesh <uri> found")
    scale = re.search(r"<scale>\s*([0-9.eE+-]+)", sdf)
    return folder / uri.group(1), (float(scale.group(1)) if scale else None)


def load_gazebo(folder: Path) -> trimesh.Trimesh:
    folder = Path(folder)
    mesh_path, scale = _gazebo_mesh_and_scale(folder)
    if not mesh_path.is_file():
        raise InputError(mesh_path, "mesh file named in model.sdf not found")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # texture/material notes of the loaders
        try:
            loaded = trimesh.load(mesh_path, force="mesh", process=False, skip_materials=True)
        except (ImportError, ValueError, OSError) as exc:
            raise InputError(mesh_path, f"cannot load mesh ({exc})") from exc
    if scale is None:
        unit = re.search(r'<unit[^>]*meter="([0-9.eE+-]+)"', mesh_path.read_text(errors="ignore"))
        scale = float(unit.group(1)) if unit else 1.0
    v = np.asarray(loaded.vertices, dtype=np.float64) * scale
    front = GAZEBO_FRONT[folder.name]
    # Mesh: z up, length along y with the front at sign `front`. V: x = front*y, y = -front*x.
    v_v = np.stack([front * v[:, 1], -front * v[:, 0], v[:, 2]], axis=1)
    return trimesh.Trimesh(canonicalise(v_v), np.asarray(loaded.faces), process=False)


def load_cad_mesh(entry: CadEntry) -> trimesh.Trimesh:
    """The entry's mesh as a ``trimesh.Trimesh`` in V (metres, bottom-centre origin)."""
    if entry.source == "apollocar3d":
        return load_apollo(entry.path)
    if entry.source == "obj":
        return load_obj(entry.path)
    return load_gazebo(entry.path)


def load_cad_models(folders) -> list[CadModel]:
    """:func:`list_cad_models` and :func:`load_cad_mesh` for each."""
    return [CadModel(e, load_cad_mesh(e)) for e in list_cad_models(folders)]
