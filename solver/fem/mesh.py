"""Meshes: nodes, cells in meshio/VTK node order, element regions, node sets."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Mesh:
    """A single-cell-type mesh.

    points: (n_nodes, 3) reference coordinates, mm.
    cells: (n_elem, n_nodes_per_elem) node indices in meshio/VTK order.
    cell_type: meshio name ("hexahedron", "hexahedron20", "hexahedron27", "tetra", "tetra10").
    regions: name -> element indices (e.g. "active", "passive").
    """

    points: np.ndarray
    cells: np.ndarray
    cell_type: str
    regions: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return len(self.points)

    @property
    def n_elements(self) -> int:
        return len(self.cells)

    def nodes_where(self, predicate) -> np.ndarray:
        """Indices of nodes whose coordinates satisfy ``predicate(x, y, z) -> bool array``."""
        x, y, z = self.points.T
        return np.flatnonzero(predicate(x, y, z))

    def node_at(self, point, tol: float = 1e-9) -> int:
        """Index of the node at ``point`` (mm); ValueError if there is none within ``tol``."""
        d = np.linalg.norm(self.points - np.asarray(point, float), axis=1)
        i = int(np.argmin(d))
        if d[i] > tol * max(1.0, float(np.abs(self.points).max())):
            raise ValueError(f"no mesh node at {tuple(point)} (nearest is {d[i]:.3g} mm away)")
        return i
