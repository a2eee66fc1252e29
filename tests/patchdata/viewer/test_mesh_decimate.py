"""Vertex clustering keeps a mesh's shape within a cell, with fewer triangles and outward normals."""

from __future__ import annotations

import numpy as np

from patchdata.viewer.mesh_decimate import box_mesh, cluster_vertices, vertex_normals


def _sphere(n: int = 60, radius: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere with counter-clockwise (outward) triangles."""
    theta, phi = np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    vertices = radius * np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    faces = []
    for i in range(n - 1):
        for j in range(2 * n):
            a, b = i * 2 * n + j, i * 2 * n + (j + 1) % (2 * n)
            c, d = a + 2 * n, b + 2 * n
            faces += [[a, c, b], [b, c, d]]
    return vertices, np.array(faces)


def test_clustering_keeps_the_surface_within_a_cell_with_far_fewer_triangles():
    vertices, faces = _sphere()
    cell = 0.008
    v, f = cluster_vertices(vertices, faces, cell)
    assert len(f) < len(faces) / 10 and len(v) < len(vertices) / 10
    assert f.min() == 0 and f.max() == len(v) - 1  # every vertex used, indices compact
    assert np.all(np.abs(np.linalg.norm(v, axis=1) - 0.05) < cell * np.sqrt(3))
    assert len({tuple(sorted(t)) for t in f.tolist()}) == len(f)  # no duplicates
    assert np.all((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    normals = vertex_normals(v, f)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    assert np.all(np.sum(normals * v, axis=1) > 0)  # outward: the winding survived


def test_a_cell_finer_than_the_mesh_keeps_every_triangle():
    xs, ys = np.meshgrid(np.arange(10) * 0.01, np.arange(10) * 0.01, indexing="ij")
    vertices = np.stack([xs.ravel(), ys.ravel(), np.zeros(100)], axis=1) + 0.0005  # off the grid lines
    faces = np.array(
        [[i * 10 + j, (i + 1) * 10 + j, i * 10 + j + 1] for i in range(9) for j in range(9)]
        + [[i * 10 + j + 1, (i + 1) * 10 + j, (i + 1) * 10 + j + 1] for i in range(9) for j in range(9)]
    )
    v, f = cluster_vertices(vertices, faces, 0.001)
    assert len(v) == 100 and len(f) == len(faces)
    corners = {tuple(map(tuple, np.round(tri, 9))) for tri in vertices[faces]}
    assert {tuple(map(tuple, np.round(tri, 9))) for tri in v[f]} == corners  # same triangles, same winding


def test_box_mesh_has_flat_outward_faces():
    vertices, faces = box_mesh(np.array([0.1, 0.2, 0.3]))
    assert vertices.shape == (24, 3) and faces.shape == (12, 3)
    np.testing.assert_allclose(np.abs(vertices), np.broadcast_to([0.1, 0.2, 0.3], (24, 3)))
    normals = vertex_normals(vertices, faces)
    assert np.all(np.sum(normals * vertices, axis=1) > 0)
    assert np.all(np.sum(np.abs(normals) > 0.999, axis=1) == 1)  # each vertex on one face: axis-aligned normals
