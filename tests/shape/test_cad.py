"""CAD import: frames, units and type mapping on the shared CAD meshes (skipped without them)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehrecon_jax.errors import InputError
from vehrecon_jax.shape import cad


@pytest.fixture(scope="module")
def cad_dir(shared_data):
    path = shared_data / "cad"
    if not path.is_dir():
        pytest.skip(f"needs {path}")
    return path


def test_listing_counts_and_types(cad_dir):
    entries = cad.list_cad_models([cad_dir])
    sources = [e.source for e in entries]
    assert sources.count("apollocar3d") == 63 and sources.count("gazebo") == 5
    by_id = {e.model_id: e for e in entries}
    assert by_id["gazebo/pickup"].type_name == "truck"
    assert by_id["gazebo/ambulance"].type_name == "van"
    assert by_id["apollocar3d/fengtian-liangxiang"].type_name == "estate"
    assert {e.type_name for e in entries} <= {"compact", "sedan", "SUV", "estate", "truck", "van"}


@pytest.mark.parametrize(
    "model_id", ["apollocar3d/aodi-a6", "gazebo/prius_hybrid", "gazebo/pickup", "gazebo/hatchback"]
)
def test_meshes_are_in_vehicle_frame(cad_dir, model_id):
    entry = {e.model_id: e for e in cad.list_cad_models([cad_dir])}[model_id]
    mesh = cad.load_cad_mesh(entry)
    lo, hi = mesh.bounds
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], 0, atol=1e-9)
    length, width, height = hi - lo
    assert 3.5 < length < 6.0 and 1.6 < width < 2.6 and 1.3 < height < 2.0  # metres, x longest
    # the front (x > 0) is lower than the rear for these cars, trucks and hatchbacks alike:
    # the hood ends below the roof line, so the top of the front 15% is below the body height
    v = np.asarray(mesh.vertices)
    front = v[v[:, 0] > hi[0] - 0.15 * length]
    assert front[:, 2].max() < 0.8 * height


def test_apollo_axes_and_one_based_faces(tmp_path):
    # x right, y down, z forward; 1-based faces
    data = {
        "car_type": "3x",
        "vertices": [[0.0, 0.0, 2.0], [1.0, 0.0, 0.0], [0.0, -1.5, 0.0], [0, 0, -2.0]],
        "faces": [[1, 2, 3], [2, 3, 4]],
    }
    path = tmp_path / "demo.json"
    path.write_text(json.dumps(data))
    mesh = cad.load_apollo(path)
    v = np.asarray(mesh.vertices)
    # forward (source z = +2) -> x = +2; right (source x = +1) -> y = -1 (then centred);
    # up (source y = -1.5) -> z = +1.5
    assert v[0, 0] == pytest.approx(2.0) and v[3, 0] == pytest.approx(-2.0)
    assert v[1, 1] < v[0, 1] and v[2, 2] == pytest.approx(1.5)
    assert mesh.faces.min() == 0
    assert cad.list_cad_models([tmp_path])[0].type_name == "sedan"


def test_bad_input_names_the_file(tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text('{"car_type": "9z", "vertices": []}')
    with pytest.raises(InputError, match="broken.json"):
        cad.list_cad_models([tmp_path])
    with pytest.raises(InputError):
        cad.list_cad_models([tmp_path / "missing"])


def _box_obj(path, extents, up="z"):
    import trimesh

    mesh = trimesh.creation.box(extents=extents)
    mesh.export(path)
    return mesh


def test_plain_obj_folder(tmp_path):
    from vehrecon_jax.shape.cad import list_cad_models, load_cad_mesh

    _box_obj(tmp_path / "my_suv_01.obj", (4.5, 1.9, 1.7))
    # y-up, forward along -z, centimetres: declared in a sidecar
    _box_obj(tmp_path / "van_cm.obj", (200.0, 190.0, 500.0))
    (tmp_path / "van_cm.json").write_text('{"scale": 0.01, "up": "y", "forward": "-z"}')
    entries = list_cad_models(tmp_path)
    assert [(e.model_id, e.type_name) for e in entries] == [
        ("obj/my_suv_01", "SUV"),
        ("obj/van_cm", "van"),
    ]
    suv, van = (load_cad_mesh(e) for e in entries)
    np.testing.assert_allclose(suv.extents, (4.5, 1.9, 1.7))
    np.testing.assert_allclose(suv.bounds[0], (-2.25, -0.95, 0.0))  # bottom-centre origin
    np.testing.assert_allclose(van.extents, (5.0, 2.0, 1.9))  # length from -z, height from y


def test_plain_obj_bad_sidecar_names_file(tmp_path):
    from vehrecon_jax.shape.cad import list_cad_models, load_cad_mesh

    _box_obj(tmp_path / "car.obj", (4, 2, 1.5))
    (tmp_path / "car.json").write_text('{"up": "z", "forward": "z"}')
    (entry,) = list_cad_models(tmp_path)
    with pytest.raises(InputError, match=r"car\.obj: sidecar 'up' and 'forward'"):
        load_cad_mesh(entry)
