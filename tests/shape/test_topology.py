"""Topology of the ASM: sizes, mesh validity, symmetry, wireframe and appearance sets."""

from __future__ import annotations

import numpy as np
import trimesh

from vehrecon_jax.shape import templates
from vehrecon_jax.shape import topology as topo


def _sedan():
    return templates.template_keypoints(4.5, 1.8, 1.45, "sedan")


def test_sizes_and_names():
    assert topo.N_KEYPOINTS >= 100
    assert len(set(topo.KEYPOINT_NAMES)) == topo.N_KEYPOINTS
    assert len(topo.APPEARANCE) == 36 and len(set(topo.APPEARANCE.tolist())) == 36
    wheels = [topo.keypoint_index(n) for n in topo.WHEELS]
    assert not np.isin(wheels, topo.FACES).any()  # wheel centres are outside the mesh
    assert set(range(topo.N_KEYPOINTS)) - set(wheels) == set(np.unique(topo.FACES).tolist())


def test_mesh_is_closed_and_outward_for_every_type():
    for type_name in templates.TYPE_NAMES:
        points = templates.template_keypoints(*templates.TYPE_MEAN_DIMENSIONS[type_name], type_name)
        mesh = trimesh.Trimesh(points, topo.FACES, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent, type_name
        assert mesh.volume > 0, type_name  # outward normals


def test_mirror_is_an_involution_swapping_sides():
    assert np.array_equal(topo.MIRROR[topo.MIRROR], np.arange(topo.N_KEYPOINTS))
    for i, j in enumerate(topo.MIRROR):
        a, b = topo.KEYPOINT_NAMES[i], topo.KEYPOINT_NAMES[j]
        if a.endswith(".left"):
            assert b == a[:-4] + "right"
        elif a.endswith(".right"):
            assert b == a[:-5] + "left"
        else:
            assert i == j


def test_templates_are_symmetric():
    points = _sedan()
    np.testing.assert_allclose(topo.mirror_points(points), points, atol=1e-12)


def test_faces_edges_and_appearance_map_to_themselves_under_mirror():
    faces = {frozenset(f) for f in topo.FACES.tolist()}
    assert {frozenset(topo.MIRROR[f].tolist()) for f in topo.FACES} == faces
    edges = {frozenset(e) for e in topo.EDGES.tolist()}
    assert {frozenset(topo.MIRROR[e].tolist()) for e in topo.EDGES} == edges
    assert set(topo.MIRROR[topo.APPEARANCE].tolist()) == set(topo.APPEARANCE.tolist())
    semantic = dict(zip(map(frozenset, topo.EDGES.tolist()), topo.EDGE_SEMANTIC, strict=True))
    for e, s in zip(topo.EDGES, topo.EDGE_SEMANTIC, strict=True):
        assert semantic[frozenset(topo.MIRROR[e].tolist())] == s


def test_wireframe_edges_are_mesh_edges_with_both_kinds():
    mesh_edges = set()
    for a, b, c in topo.FACES.tolist():
        mesh_edges |= {frozenset((a, b)), frozenset((b, c)), frozenset((c, a))}
    assert all(frozenset(e) in mesh_edges for e in topo.EDGES.tolist())
    assert topo.EDGE_SEMANTIC.any() and (~topo.EDGE_SEMANTIC).any()


def test_edge_sides_mirror_and_cover_every_edge():
    sides = topo.edge_sides(_sedan())
    assert sides.any(axis=1).all()
    assert sides.any(axis=0).all()
    assert (sides.sum(axis=1) == 2).any()  # corners belong to two sides
    index = {frozenset(e): k for k, e in enumerate(topo.EDGES.tolist())}
    for k, e in enumerate(topo.EDGES):
        m = index[frozenset(topo.MIRROR[e].tolist())]
        # mirror swaps left and right, keeps front and back
        np.testing.assert_array_equal(sides[m], sides[k][[0, 1, 3, 2]])
    name = "front_face.belt.left--front_face.top.left"
    assert sides[topo.EDGE_NAMES.index(name)][0]
    roof = topo.EDGE_NAMES.index("roof_front.top.left--roof_mid.top.left")
    assert sides[roof].tolist() == [False, False, True, False]
