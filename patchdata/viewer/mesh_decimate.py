"""Coarser triangle meshes for the viewer: vertex clustering and smooth vertex normals.

robosuite's Panda visual meshes hold about 170 000 triangles, far more than a viewer needs
to show how the arm meets the board, and every recording carries its own copy. Vertex
clustering (Rossignac and Borrel, 1993) snaps the vertices to a grid of ``cell`` metres,
merges those that fall in one cell into their mean, and drops the triangles that collapse;
features smaller than a cell vanish, anything larger keeps its shape. Pure numpy, no mesh
library.

Usage::

    vertices, faces = cluster_vertices(vertices, faces, cell=0.004)
    normals = vertex_normals(vertices, faces)
"""

from __future__ import annotations

import numpy as np


def cluster_vertices(vertices: np.ndarray, faces: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge the vertices in each ``cell``-sized grid cell; returns (vertices, faces).

    Triangles whose corners fall into fewer than three cells are dropped, and so are
    duplicates (the same three cells, either winding); the winding of the rest is kept.
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if cell <= 0 or len(faces) == 0:
        return vertices.copy(), faces.copy()
    cells = np.floor(vertices / cell).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, cluster, counts = np.unique(keys, return_inverse=True, return_counts=True)
    cluster = cluster.reshape(-1)
    merged = np.stack([np.bincount(cluster, weights=vertices[:, k], minlength=len(counts)) for k in range(3)], axis=1)
    merged /= counts[:, None]
    tri = cluster[faces]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    tri = tri[keep]
    ordered = np.sort(tri, axis=1)
    n = np.int64(len(counts))
    _, first = np.unique((ordered[:, 0] * n + ordered[:, 1]) * n + ordered[:, 2], return_index=True)
    tri = tri[np.sort(first)]
    used, compact = np.unique(tri, return_inverse=True)
    return merged[used], compact.reshape(-1, 3)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normal per vertex: the area-weighted mean of its triangles' normals."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    normals = np.zeros_like(v)
    for k in range(3):
        np.add.at(normals, f[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def box_mesh(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A box of half sizes ``half`` about the origin: 4 vertices per face (flat shading), CCW outward."""
    hx, hy, hz = (float(h) for h in half)
    vertices, faces = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, w = [a for a in range(3) if a != axis]
            corners = []
            for su, sw in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis] = sign
                p[u], p[w] = su, sw
                corners.append(p * (hx, hy, hz))
            base = len(vertices)
            vertices += corners
            quad = [[base, base + 1, base + 2], [base, base + 2, base + 3]]
            normal = np.zeros(3)
            normal[axis] = sign
            if np.dot(np.cross(corners[1] - corners[0], corners[2] - corners[0]), normal) < 0:
                quad = [[a, c, b] for a, b, c in quad]
            faces += quad
    return np.array(vertices), np.array(faces, dtype=np.int64)
