"""Reference elements: nodes (meshio/VTK order), shape functions and Gauss quadrature.

An element is reference data only (scikit-fem style): ``shape(xi)`` returns N (n_points, n_nodes)
and dN/dxi (n_points, n_nodes, 3) at reference points xi (n_points, 3) in [-1, 1]^3
(tetrahedra: the unit simplex).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

_HEX8 = np.array(
    [
        [-1, -1, -1],
        [1, -1, -1],
        [1, 1, -1],
        [-1, 1, -1],
        [-1, -1, 1],
        [1, -1, 1],
        [1, 1, 1],
        [-1, 1, 1],
    ],
    dtype=float,
)
_HEX_EDGES = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
]
_HEX20 = np.vstack([_HEX8, [(_HEX8[a] + _HEX8[b]) / 2 for a, b in _HEX_EDGES]])
_HEX27 = np.vstack(
    [_HEX20, [[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1], [0, 0, 0]]]
)


def gauss_hex(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Tensor Gauss-Legendre rule with n points per direction: points (n^3, 3), weights (n^3,)."""
    x, w = np.polynomial.legendre.leggauss(n)
    X = np.stack(np.meshgrid(x, x, x, indexing="ij"), axis=-1).reshape(-1, 3)
    W = np.einsum("i,j,k->ijk", w, w, w).ravel()
    return X, W


def _lagrange_1d(xi: np.ndarray, node: float):
    """Quadratic Lagrange polynomial through -1, 0, 1 that is 1 at ``node``, and its derivative."""
    if node == -1:
        return 0.5 * xi * (xi - 1), xi - 0.5
    if node == 0:
        return 1 - xi**2, -2 * xi
    return 0.5 * xi * (xi + 1), xi + 0.5


@dataclass(frozen=True)
class Element:
    """Reference element: meshio cell type, reference nodes (n_nodes, 3), quadrature order."""

    cell_type: str
    ref_nodes: np.ndarray
    quad_order: int

    @property
    def n_nodes(self) -> int:
        return len(self.ref_nodes)

    @cached_property
    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        return gauss_hex(self.quad_order)

    def shape(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xi = np.atleast_2d(np.asarray(xi, float))
        x, y, z = xi[:, 0:1], xi[:, 1:2], xi[:, 2:3]
        a, b, c = self.ref_nodes.T
        if self.cell_type == "hexahedron":
            fx, fy, fz = 1 + a * x, 1 + b * y, 1 + c * z
            N = fx * fy * fz / 8
            dN = np.stack([a * fy * fz, b * fx * fz, c * fx * fy], axis=-1) / 8
            return N, dN
        if self.cell_type == "hexahedron27":
            Ns, dNs = [], []
            for ax, xx in zip((a, b, c), (x, y, z), strict=True):
                cols = [_lagrange_1d(xx[:, 0], n) for n in ax]
                Ns.append(np.stack([p for p, _ in cols], axis=1))
                dNs.append(np.stack([d for _, d in cols], axis=1))
            N = Ns[0] * Ns[1] * Ns[2]
            dN = np.stack(
                [dNs[0] * Ns[1] * Ns[2], Ns[0] * dNs[1] * Ns[2], Ns[0] * Ns[1] * dNs[2]], axis=-1
            )
            return N, dN
        if self.cell_type == "hexahedron20":
            N = np.zeros((len(xi), 20))
            dN = np.zeros((len(xi), 20, 3))
            corner = np.arange(8)
            ac, bc, cc = a[corner], b[corner], c[corner]
            fx, fy, fz = 1 + ac * x, 1 + bc * y, 1 + cc * z
            s = ac * x + bc * y + cc * z - 2
            N[:, corner] = fx * fy * fz * s / 8
            dN[:, corner, 0] = ac * fy * fz * (s + fx) / 8
            dN[:, corner, 1] = bc * fx * fz * (s + fy) / 8
            dN[:, corner, 2] = cc * fx * fy * (s + fz) / 8
            for k in range(8, 20):
                p = self.ref_nodes[k]
                fac, d = [], []
                for ax in range(3):
                    t = xi[:, ax]
                    if p[ax] == 0:
                        fac.append(1 - t**2)
                        d.append(-2 * t)
                    else:
                        fac.append(1 + p[ax] * t)
                        d.append(np.full_like(t, p[ax]))
                N[:, k] = fac[0] * fac[1] * fac[2] / 4
                dN[:, k, 0] = d[0] * fac[1] * fac[2] / 4
                dN[:, k, 1] = fac[0] * d[1] * fac[2] / 4
                dN[:, k, 2] = fac[0] * fac[1] * d[2] / 4
            return N, dN
        raise ValueError(f"no shape functions for {self.cell_type!r}")


ELEMENTS = {
    "hexahedron": Element("hexahedron", _HEX8, 2),
    "hexahedron20": Element("hexahedron20", _HEX20, 3),
    "hexahedron27": Element("hexahedron27", _HEX27, 3),
}


def element_for(cell_type: str) -> Element:
    """The reference element of a meshio cell type."""
    try:
        return ELEMENTS[cell_type]
    except KeyError:
        raise ValueError(
            f"cell type {cell_type!r} is not supported (use one of {sorted(ELEMENTS)})"
        ) from None
