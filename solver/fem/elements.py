"""Reference elements: nodes (meshio/VTK order), shape functions and Gauss quadrature.

An element is reference data only (scikit-fem style): ``shape(xi)`` returns N (n_points, n_nodes)
and dN/dxi (n_points, n_nodes, 3) at reference points xi (n_points, 3) in [-1, 1]^3
(tetrahedra: the unit simplex; wedges: the unit triangle in (xi, eta) times [-1, 1] in zeta).

Hexahedra integrate with tensor Gauss rules (``quad_order`` points per direction). Tetrahedra
and wedges carry their own rules: tet4 1 point, tet10 the 4-point rule of degree 2 (as C3D10),
wedge6 1 x 2 points, wedge15 3 x 3 points (a degree-2 triangle rule times 3 Gauss points along
the wedge; ``quad_order`` 2 gives 3 x 2). The simplex elements' shape functions are products of
barycentric coordinates; their derivatives are taken by the complex step, exact to round-off
for polynomials.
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
# the corner pairs whose mid-edge nodes follow the corners, in VTK order (hex20, tet10, wedge15)
HEX_EDGES = [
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
_HEX20 = np.vstack([_HEX8, [(_HEX8[a] + _HEX8[b]) / 2 for a, b in HEX_EDGES]])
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


_TET4 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
TET_EDGES = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]  # VTK order of the mid-nodes
_TET10 = np.vstack([_TET4, [(_TET4[a] + _TET4[b]) / 2 for a, b in TET_EDGES]])
_WEDGE6 = np.array(
    [[0, 0, -1], [1, 0, -1], [0, 1, -1], [0, 0, 1], [1, 0, 1], [0, 1, 1]], dtype=float
)
WEDGE_EDGES = [(0, 1), (1, 2), (2, 0), (3, 4), (4, 5), (5, 3), (0, 3), (1, 4), (2, 5)]
_WEDGE15 = np.vstack([_WEDGE6, [(_WEDGE6[a] + _WEDGE6[b]) / 2 for a, b in WEDGE_EDGES]])


def _barycentric(x, y):
    return (1 - x - y, x, y)


def _tet_polys(cell_type: str, x, y, z):
    """Shape functions of the tetrahedra at (x, y, z) (arrays, real or complex)."""
    L = (1 - x - y - z, x, y, z)
    if cell_type == "tetra":
        return list(L)
    return [Li * (2 * Li - 1) for Li in L] + [4 * L[a] * L[b] for a, b in TET_EDGES]


def _wedge_polys(cell_type: str, x, y, z):
    """Shape functions of the wedges (VTK order): triangle (x, y), axis z in [-1, 1]."""
    L = _barycentric(x, y)
    lo, hi = (1 - z) / 2, (1 + z) / 2
    if cell_type == "wedge":
        return [Li * lo for Li in L] + [Li * hi for Li in L]
    bub = 1 - z * z
    corners = [Li * (2 * Li - 1) * lo - Li * bub / 2 for Li in L]
    corners += [Li * (2 * Li - 1) * hi - Li * bub / 2 for Li in L]
    mids = [4 * L[a] * L[b] * lo for a, b in ((0, 1), (1, 2), (2, 0))]
    mids += [4 * L[a] * L[b] * hi for a, b in ((0, 1), (1, 2), (2, 0))]
    mids += [Li * bub for Li in L]
    return corners + mids


_POLYS = {"tetra": _tet_polys, "tetra10": _tet_polys, "wedge": _wedge_polys,
          "wedge15": _wedge_polys}  # fmt: skip


def polynomial_shape(polys, cell_type: str, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """N (n, nn) and dN/dxi (n, nn, d) at xi (n, d) of shape functions given as polynomials
    ``polys(cell_type, *coordinates) -> [N_a]``; the derivatives by the complex step, exact to
    round-off for polynomials (no subtraction, so any step that small works)."""
    N = np.stack(polys(cell_type, *xi.T), axis=-1)
    h = 1e-30
    dN = np.empty(N.shape + (xi.shape[1],))
    for k in range(xi.shape[1]):
        z = xi.astype(complex)
        z[:, k] += 1j * h
        dN[:, :, k] = np.stack(polys(cell_type, *z.T), axis=-1).imag / h
    return N, dN


def _polynomial_shape(cell_type: str, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return polynomial_shape(_POLYS[cell_type], cell_type, xi)


def tet_rule(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Tetrahedron rules on the unit simplex (volume 1/6): 1 point (degree 1), 4 (degree 2)."""
    if points == 1:
        return np.full((1, 3), 0.25), np.array([1 / 6])
    a, b = 0.5854101966249685, 0.1381966011250105
    X = np.array([[b, b, b], [a, b, b], [b, a, b], [b, b, a]])
    return X, np.full(4, 1 / 24)


def triangle_rule(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Triangle rules on the unit triangle (area 1/2): 1 point (degree 1), 3 (degree 2)."""
    if points == 1:
        return np.array([[1 / 3, 1 / 3]]), np.array([0.5])
    X = np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3]])
    return X, np.full(3, 1 / 6)


def wedge_rule(tri_points: int, line_points: int) -> tuple[np.ndarray, np.ndarray]:
    """A triangle rule times a Gauss-Legendre rule along the wedge's axis."""
    T, wt = triangle_rule(tri_points)
    z, wz = np.polynomial.legendre.leggauss(line_points)
    X = np.array([[t[0], t[1], zz] for t in T for zz in z])
    W = np.array([a * b for a in wt for b in wz])
    return X, W


@dataclass(frozen=True)
class Element:
    """Reference element: meshio cell type, reference nodes (n_nodes, 3), quadrature order
    (Gauss points per direction of the hexahedra; the default rule of the others, see
    :meth:`rule`)."""

    cell_type: str
    ref_nodes: np.ndarray
    quad_order: int

    @property
    def n_nodes(self) -> int:
        return len(self.ref_nodes)

    @property
    def is_hexahedron(self) -> bool:
        return self.cell_type.startswith("hexahedron")

    @cached_property
    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        return self.rule(None)

    def rule(self, quad_order: int | None) -> tuple[np.ndarray, np.ndarray]:
        """Quadrature points (nq, 3) and weights (nq,): ``quad_order`` Gauss points per
        direction for hexahedra and along a wedge's axis (None: the element's default)."""
        n = self.quad_order if quad_order is None else quad_order
        if self.is_hexahedron:
            return gauss_hex(n)
        if self.cell_type == "tetra":
            return tet_rule(1)
        if self.cell_type == "tetra10":
            return tet_rule(4)
        if self.cell_type == "wedge":
            return wedge_rule(1, n)
        return wedge_rule(3, n)

    def shape(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xi = np.atleast_2d(np.asarray(xi, float))
        if self.cell_type in _POLYS:
            return _polynomial_shape(self.cell_type, xi)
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
    "tetra": Element("tetra", _TET4, 1),
    "tetra10": Element("tetra10", _TET10, 2),
    "wedge": Element("wedge", _WEDGE6, 2),
    "wedge15": Element("wedge15", _WEDGE15, 3),
}
# first-order cells: accepted, but they lock in bending and near incompressibility
LINEAR_CELL_TYPES = ("hexahedron", "tetra", "wedge")


def element_for(cell_type: str) -> Element:
    """The reference element of a meshio cell type."""
    try:
        return ELEMENTS[cell_type]
    except KeyError:
        raise ValueError(
            f"cell type {cell_type!r} is not supported (use one of {sorted(ELEMENTS)})"
        ) from None
