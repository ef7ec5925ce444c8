"""Uniform refinement of a quadratic mesh: every cell split in eight, every face in four.

The children's nodes are placed through the parent's own (quadratic) shape functions, so the
refined mesh has the parent's geometry, curved edges included. Nodes that children of
neighbouring cells share are merged by position (a shared face's geometry depends on its own
nodes only, for hex20, tet10 and wedge15 alike). Regions and boundary sets carry over: a child
cell is in its parent's region, a child face in its parent's set.
"""

from __future__ import annotations

import numpy as np

from solver.fem.boundary import BoundarySet, face_shape
from solver.fem.elements import element_for
from solver.fem.mesh import Mesh

REFINABLE = ("hexahedron20", "tetra10", "wedge15")


def _edge_mids(vertices: np.ndarray, edges) -> np.ndarray:
    return np.array([(vertices[a] + vertices[b]) / 2 for a, b in edges])


def _children(cell_type: str) -> list[np.ndarray]:
    """Reference coordinates (in the parent) of each child's nodes: 8 arrays (nn, 3)."""
    from solver.fem.elements import TET_EDGES

    ref = element_for(cell_type).ref_nodes
    if cell_type == "hexahedron20":
        corners = [np.array(c) * 2.0 - 1.0 for c in np.ndindex(2, 2, 2)]  # child centres x 2
        return [c / 2 + ref / 2 for c in corners]
    if cell_type == "tetra10":
        v = ref[:4]
        m = {e: (v[e[0]] + v[e[1]]) / 2 for e in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]}
        tets = [
            (v[0], m[0, 1], m[0, 2], m[0, 3]), (m[0, 1], v[1], m[1, 2], m[1, 3]),
            (m[0, 2], m[1, 2], v[2], m[2, 3]), (m[0, 3], m[1, 3], m[2, 3], v[3]),
            (m[0, 1], m[0, 2], m[0, 3], m[1, 3]), (m[0, 1], m[1, 2], m[0, 2], m[1, 3]),
            (m[0, 2], m[0, 3], m[1, 3], m[2, 3]), (m[0, 2], m[1, 3], m[1, 2], m[2, 3]),
        ]  # fmt: skip
        out = []
        for t in tets:
            t = np.array(t)
            if np.linalg.det(t[1:] - t[0]) < 0:  # keep every child positively oriented
                t = t[[0, 2, 1, 3]]
            out.append(np.vstack([t, _edge_mids(t, TET_EDGES)]))
        return out
    # wedge15: four triangles times two halves of the axis
    p = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (0.0, 1.0)}
    p.update({"01": (0.5, 0.0), "12": (0.5, 0.5), "20": (0.0, 0.5)})
    tris = [(0, "01", "20"), ("01", 1, "12"), ("20", "12", 2), ("12", "20", "01")]
    out = []
    for a, b, c in tris:
        A, B, C = (np.array(p[k]) for k in (a, b, c))
        for z0, z1 in ((-1.0, 0.0), (0.0, 1.0)):
            xy = A + ref[:, :1] * (B - A) + ref[:, 1:2] * (C - A)
            z = z0 + (ref[:, 2:] + 1) / 2 * (z1 - z0)
            out.append(np.hstack([xy, z]))
    return out


def _face_children(face_type: str) -> list[np.ndarray]:
    """Reference coordinates (in the parent face) of each of its four children's nodes."""
    if face_type == "quad8":
        ref = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [0, -1], [1, 0], [0, 1], [-1, 0]],
                       float)  # fmt: skip
        return [ref / 2 + np.array([cx, cy]) / 2 for cx in (-1, 1) for cy in (-1, 1)]
    if face_type == "triangle6":
        v = np.array([[0, 0], [1, 0], [0, 1]], float)
        m01, m12, m20 = (v[0] + v[1]) / 2, (v[1] + v[2]) / 2, (v[2] + v[0]) / 2
        out = []
        for t in ((v[0], m01, m20), (m01, v[1], m12), (m20, m12, v[2]), (m12, m20, m01)):
            t = np.array(t)
            out.append(np.vstack([t, (t[0] + t[1]) / 2, (t[1] + t[2]) / 2, (t[2] + t[0]) / 2]))
        return out
    raise ValueError(f"cannot refine {face_type} faces (second-order faces only)")


class _Merger:
    """Assigns one index per distinct position (rounded to a tolerance of the mesh size)."""

    def __init__(self, size: float):
        self.tol = 1e-9 * max(size, 1e-300)
        self.index: dict[tuple, int] = {}
        self.points: list[np.ndarray] = []

    def ids(self, xyz: np.ndarray) -> np.ndarray:
        keys = np.round(xyz / self.tol).astype(np.int64)
        out = np.empty(len(xyz), np.int64)
        for i, k in enumerate(map(tuple, keys)):
            j = self.index.get(k)
            if j is None:
                j = self.index[k] = len(self.points)
                self.points.append(xyz[i])
            out[i] = j
        return out


def refine_uniform(mesh: Mesh, sets: dict[str, BoundarySet] | None = None):
    """(refined Mesh, refined boundary sets): 8 children per cell, 4 per face."""
    if mesh.cell_type not in REFINABLE:
        raise ValueError(
            f"uniform refinement needs second-order cells {REFINABLE}, not {mesh.cell_type}"
        )
    elem = element_for(mesh.cell_type)
    X = mesh.points[mesh.cells]  # (ne, nn, 3)
    merger = _Merger(float(np.ptp(mesh.points, axis=0).max()))
    kids = _children(mesh.cell_type)
    cells = np.empty((mesh.n_elements, len(kids), elem.n_nodes), np.int64)
    for k, xi in enumerate(kids):
        N, _ = elem.shape(xi)
        xyz = np.einsum("qa,eai->eqi", N, X).reshape(-1, 3)
        cells[:, k] = merger.ids(xyz).reshape(mesh.n_elements, -1)
    regions = {
        name: (els[:, None] * len(kids) + np.arange(len(kids))).ravel()
        for name, els in mesh.regions.items()
    }
    new_sets: dict[str, BoundarySet] = {}
    for name, bs in (sets or {}).items():
        faces = []
        for face_type, conn in bs.faces:
            Xf = mesh.points[conn]
            parts = []
            for xi in _face_children(face_type):
                N, _ = face_shape(face_type, xi)
                xyz = np.einsum("qa,fai->fqi", N, Xf).reshape(-1, 3)
                parts.append(merger.ids(xyz).reshape(len(conn), -1))
            faces.append((face_type, np.concatenate(parts)))
        nodes = np.unique(np.concatenate([c.ravel() for _, c in faces])) if faces else None
        if nodes is None:  # a bare node set: its old nodes keep their positions
            nodes = merger.ids(mesh.points[bs.nodes])
        new_sets[name] = BoundarySet(nodes, faces)
    fine = Mesh(np.array(merger.points), cells.reshape(-1, elem.n_nodes), mesh.cell_type, regions)
    return fine, new_sets
