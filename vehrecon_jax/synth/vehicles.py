"""Vehicle meshes for rendering: CAD models in the vehicle frame V, with part labels per face.

Meshes come from the shape package's CAD import (:mod:`vehrecon_jax.shape.cad`: ApolloCar3D JSON
and Gazebo model folders with OBJ/DAE meshes, canonicalised to V: x forward, y left, z up, origin
at the bottom centre);
this module does not parse CAD files itself. :func:`box_vehicle` makes a two-box stand-in used by
the tests where no CAD folder is available.

Part labels (body, window, wheel, light) are not in the CAD files; :func:`label_parts` assigns
them from the geometry in V, for the car's appearance (dark glass, dark tyres) and the per-pixel
part image:

- wheel: the face centroid lies within ``1.1 r`` of an axle (``x = +-0.3 l``, ``z = r`` with
  ``r = 0.22 h``) in the x-z plane, in the outer 35 cm of the width, or below ``0.06 h``
  (underbody);
- window: centroid between ``0.60 h`` and ``0.95 h`` and the face not roof-like
  (``|n_z| < 0.85``), inside the body outline by 8 cm on the long sides;
- light: front or rear 15 cm of the length, between ``0.45 h`` and ``0.68 h``, in the outer 45 cm;
- body: everything else.

These rules are approximate (a pickup's bed or a van's high windows are labelled by the same
rules); the data card says so.

Template vehicles (:func:`template_vehicle_library`, the embedded default's family) are the shape
topology's surface, whose faces have a meaning by construction, so :func:`template_parts` labels
their glass and lights from the topology instead (windscreen, rear window, side windows, head and
tail lights; wheels by the geometric rule). The geometric rules above missed whole panes there:
a rear window flatter than about 32 deg from the horizontal counts as roof (``|n_z| >= 0.85``),
and the light band's height window missed the lights of most exemplars, so some template cars had
no windscreen, no rear window or no head lights (issue 17: the demo's 33.1 m car, whose rear
without glass every CNN read as a front; docs/results.md, Part 0n).
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import numpy as np

from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.render.scene import PART_BODY, PART_LIGHT, PART_WHEEL, PART_WINDOW

log = logging.getLogger(__name__)

#: Fine vehicle type -> KITTI label type.
KITTI_TYPE = {"van": "Van", "truck": "Truck"}


@dataclasses.dataclass(frozen=True)
class VehicleModel:
    """A renderable vehicle in V.

    Attributes:
      name: model name (file stem).
      fine_type: shape-model type (compact, sedan, suv, estate, sports, truck, van, ...).
      vertices: (N, 3) in V, metres.
      faces: (F, 3) int.
      part: (F,) part label per face.
      source: file the mesh came from ('' for procedural ones).
    """

    name: str
    fine_type: str
    vertices: np.ndarray
    faces: np.ndarray
    part: np.ndarray
    source: str = ""

    @property
    def kitti_type(self) -> str:
        return KITTI_TYPE.get(self.fine_type.lower(), "Car")

    @property
    def dimensions(self) -> tuple[float, float, float]:
        """(length, width, height) of the bounding box in V."""
        extent = self.vertices.max(axis=0) - self.vertices.min(axis=0)
        return float(extent[0]), float(extent[1]), float(extent[2])


def label_parts(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Part label per face from the geometry in V (rules in the module docstring)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    length, width, height = hi - lo
    centre_x, centre_y = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    tri = vertices[faces]
    c = tri.mean(axis=1)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    x, y, z = c[:, 0] - centre_x, np.abs(c[:, 1] - centre_y), c[:, 2] - lo[2]
    radius = 0.22 * height
    axle = 0.3 * length
    outer = y > width / 2 - 0.35
    near_axle = np.minimum(np.hypot(x - axle, z - radius), np.hypot(x + axle, z - radius))
    wheel = (outer & (near_axle < 1.1 * radius)) | (z < 0.06 * height)
    window = (z > 0.60 * height) & (z < 0.95 * height) & (np.abs(n[:, 2]) < 0.85)
    window &= y < width / 2 - 0.08
    light = (np.abs(x) > length / 2 - 0.15) & (z > 0.45 * height) & (z < 0.68 * height)
    light &= y > width / 2 - 0.45
    part = np.full(len(faces), PART_BODY, dtype=np.uint8)
    part[light] = PART_LIGHT
    part[window] = PART_WINDOW
    part[wheel] = PART_WHEEL
    return part


#: Topology quads (station index i: between stations i and i + 1; ring segment j: between ring
#: points j and j + 1) that are glass or lights on a template vehicle
#: (:data:`vehrecon_jax.shape.topology.STATIONS`, :data:`~vehrecon_jax.shape.topology.RING`):
#: windscreen cowl -> roof_front and rear window roof_back -> deck over the top (segments
#: top.left -> top.centre -> top.right), side windows cowl -> deck between belt and top, head
#: lights front_face -> front_bumper and tail lights rear_bumper -> rear_face between low and
#: belt on either side.
TEMPLATE_WINDOW_QUADS = tuple((i, j) for i in (4, 7) for j in (4, 5)) + tuple(
    (i, j) for i in (4, 5, 6, 7) for j in (3, 6)
)
TEMPLATE_LIGHT_QUADS = tuple((i, j) for i in (0, 10) for j in (2, 7))


def template_parts(vertices: np.ndarray) -> np.ndarray:
    """(F,) part label per face of the shape topology's surface :data:`~vehrecon_jax.shape.
    topology.FACES` over the keypoints ``vertices`` (K, 3) in V: glass and lights from the
    topology (:data:`TEMPLATE_WINDOW_QUADS`, :data:`TEMPLATE_LIGHT_QUADS`), wheels and underbody
    by :func:`label_parts`' geometric rule, body elsewhere."""
    from vehrecon_jax.shape.topology import FACES, RING_SIZE

    faces = np.asarray(FACES, dtype=np.int64)
    geometric = label_parts(vertices, faces)
    part = np.full(len(faces), PART_BODY, dtype=np.uint8)
    for quads, label in ((TEMPLATE_WINDOW_QUADS, PART_WINDOW), (TEMPLATE_LIGHT_QUADS, PART_LIGHT)):
        for i, j in quads:
            q = i * RING_SIZE + j
            part[[2 * q, 2 * q + 1]] = label  # _build_faces: two triangles per quad, in order
    part[geometric == PART_WHEEL] = PART_WHEEL
    return part


def box_vehicle(
    length: float = 4.3, width: float = 1.75, height: float = 1.45, name: str = "box"
) -> VehicleModel:
    """A two-box stand-in (body plus cabin, each a subdivided box) in V; for tests only."""
    import trimesh

    body_h = 0.55 * height
    body = trimesh.creation.box(extents=(length, width, body_h))
    body.apply_translation((0.0, 0.0, body_h / 2))
    cabin = trimesh.creation.box(extents=(0.55 * length, 0.92 * width, height - body_h))
    cabin.apply_translation((-0.05 * length, 0.0, body_h + (height - body_h) / 2))
    mesh = trimesh.util.concatenate([body, cabin]).subdivide().subdivide()
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    return VehicleModel(name, "sedan", vertices, faces, label_parts(vertices, faces))


def load_vehicle_library(folders) -> list[VehicleModel]:
    """All CAD models under ``folders`` (ApolloCar3D JSON files, Gazebo model folders), loaded by
    :mod:`vehrecon_jax.shape.cad` (canonicalised to V, bottom-centre origin).

    Raises:
      InputError: a folder does not exist or holds no loadable model.
    """
    from vehrecon_jax.shape.cad import list_cad_models, load_cad_mesh

    models: list[VehicleModel] = []
    for entry in list_cad_models([Path(f) for f in folders]):
        mesh = load_cad_mesh(entry)
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        models.append(
            VehicleModel(
                name=entry.model_id,
                fine_type=entry.type_name,
                vertices=vertices,
                faces=faces,
                part=label_parts(vertices, faces),
                source=str(entry.path),
            )
        )
    return models


def template_vehicle_library(seed: int, parts: str = "geometric") -> list[VehicleModel]:
    """Renderable template vehicles, one per exemplar of
    :func:`vehrecon_jax.shape.templates.template_exemplars` ``(seed)`` (36: the parametric
    generator's types). A template vehicle's mesh is the shape model's triangulated surface, so
    its vertices *are* its keypoints (:func:`template_keypoints`); ``source`` is ''. ``parts``
    (:data:`vehrecon_jax.synth.TEMPLATE_PARTS`): "geometric" labels the faces by
    :func:`label_parts` (the default, what the shipped CNN was trained on), "topology" by
    :func:`template_parts`."""
    from vehrecon_jax.shape.templates import template_exemplars
    from vehrecon_jax.shape.topology import FACES
    from vehrecon_jax.synth import TEMPLATE_PARTS

    if parts not in TEMPLATE_PARTS:
        raise ValueError(f"template parts must be one of {TEMPLATE_PARTS}, got {parts!r}")

    keypoints, types = template_exemplars(seed)
    faces = np.asarray(FACES, dtype=np.int64)
    library = []
    for index, (points, type_name) in enumerate(zip(keypoints, types, strict=True)):
        vertices = np.asarray(points, dtype=np.float64)
        library.append(
            VehicleModel(
                name=f"template-{type_name}-{index:02d}",
                fine_type=type_name,
                vertices=vertices,
                faces=faces,
                part=(
                    template_parts(vertices)
                    if parts == "topology"
                    else label_parts(vertices, faces)
                ),
                source="",
            )
        )
    return library


def template_keypoints(model: VehicleModel) -> np.ndarray:
    """(K, 3) keypoints of a template vehicle: its mesh vertices, exactly."""
    return model.vertices


def registered_keypoints_function(cache_dir: Path):
    """VehicleModel -> (K, 3) keypoints in V from the shape package's CAD annotation
    (:func:`vehrecon_jax.shape.annotate.annotate_mesh`, template registration), computed once per
    model and cached as JSON in ``cache_dir``; None where that annotation is not available."""
    try:
        from vehrecon_jax.shape.annotate import annotate_mesh
    except ImportError:
        log.warning("shape annotation unavailable: frames get no ground-truth keypoints")
        return None
    import trimesh

    memo: dict[str, np.ndarray] = {}

    def keypoints_of(model) -> np.ndarray:
        if model.name in memo:
            return memo[model.name]
        path = Path(cache_dir) / (model.name.replace("/", "__") + ".json")
        if path.is_file():
            keypoints = np.asarray(json.loads(path.read_text())["keypoints_v"], dtype=np.float64)
        else:
            mesh = trimesh.Trimesh(model.vertices, model.faces, process=False)
            annotation = annotate_mesh(mesh, model.fine_type, model.name)
            keypoints = np.asarray(annotation.keypoints, dtype=np.float64)
            path.parent.mkdir(parents=True, exist_ok=True)
            record = {
                "model": model.name,
                "type": model.fine_type,
                "residual_m": float(annotation.residual_m),
                "keypoints_v": keypoints.round(5).tolist(),
            }
            atomic_write_text(path, json.dumps(record))
            log.info("annotated %s (residual %.3f m)", model.name, annotation.residual_m)
        memo[model.name] = keypoints
        return keypoints

    return keypoints_of
