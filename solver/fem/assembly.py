"""Total-Lagrangian assembly of internal forces and the consistent tangent.

Vectorized over elements x quadrature points; element geometry (dN/dX, dV) and the sparse
pattern are computed once per mesh. The material law enters only through
``FiberDE.pk2_and_tangent`` (and ``energy``). Displacements ``u`` are (n_nodes, 3) in mm,
forces in N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from solver.fem.elements import element_for
from solver.fem.mesh import Mesh
from solver.material import FiberDE

CHUNK_ELEMENTS = 256  # bounds the memory of the 4th-order tangents per pass


@dataclass
class Region:
    """Elements sharing one material law and one nominal field (V/mm at full load)."""

    elements: np.ndarray
    material: FiberDE
    field_V_per_mm: np.ndarray  # (3,)


class NonPositiveJacobian(ArithmeticError):
    """Some quadrature point has det F <= 0 (an inverted element)."""


class Assembler:
    """Internal force vector and tangent matrix of a mesh with per-region materials and fields."""

    def __init__(self, mesh: Mesh, regions: dict[str, Region], quad_order: int | None = None):
        self.mesh = mesh
        self.regions = regions
        elem = element_for(mesh.cell_type)
        xi, w = elem.rule(quad_order)
        _, dNdxi = elem.shape(xi)  # (nq, nn, 3)
        X = mesh.points[mesh.cells]  # (ne, nn, 3)
        Jac = np.einsum("eai,qaj->eqij", X, dNdxi)  # dX_i/dxi_j
        detJ = np.linalg.det(Jac)
        if (detJ <= 0).any():
            bad = np.flatnonzero((detJ <= 0).any(axis=1))[:5]
            raise ValueError(f"mesh has inverted or degenerate elements, e.g. {bad.tolist()}")
        invJ = np.linalg.inv(Jac)
        self.dNdX = np.einsum("qaj,eqji->eqai", dNdxi, invJ)  # (ne, nq, nn, 3)
        self.dV = detJ * w  # (ne, nq) mm^3
        # dV-weighted gradients ordered (e, a, (q, J)): one batched product per element gives
        # the internal forces and, with the tangent's T, the element matrices
        ne_, nq_, nn_, _ = self.dNdX.shape
        self.G = (
            (self.dNdX * self.dV[:, :, None, None]).transpose(0, 2, 1, 3).reshape(ne_, nn_, 3 * nq_)
        )
        self.nn = elem.n_nodes
        self.ndof = 3 * mesh.n_nodes
        self.edof = (3 * mesh.cells[:, :, None] + np.arange(3)).reshape(len(mesh.cells), -1)
        covered = np.zeros(mesh.n_elements, bool)
        for name, reg in regions.items():
            if covered[reg.elements].any():
                raise ValueError(f"region {name!r} overlaps another region")
            covered[reg.elements] = True
        if not covered.all():
            raise ValueError(f"{int((~covered).sum())} elements belong to no region")

    # ------------------------------------------------------------------ kinematics
    def deformation_gradient(self, u: np.ndarray, elements: np.ndarray) -> np.ndarray:
        """F at the quadrature points of ``elements``: (n, nq, 3, 3)."""
        ue = u[self.mesh.cells[elements]]  # (n, nn, 3)
        return np.eye(3) + ue.transpose(0, 2, 1)[:, None] @ self.dNdX[elements]

    def _chunks(self):
        for name, reg in self.regions.items():
            for s in range(0, len(reg.elements), CHUNK_ELEMENTS):
                yield name, reg, reg.elements[s : s + CHUNK_ELEMENTS]

    # ------------------------------------------------------------------ forces and tangent
    def assemble(
        self, u: np.ndarray, field_scale: float, tangent: bool = True, forces: bool = True
    ):
        """Internal force (ndof,), its absolute-contribution scale (ndof,) and element matrices.

        Returns (r, r_abs, Ke) with Ke (ne, 3nn, 3nn) in element dof order, or None without
        ``tangent``; r and r_abs are None without ``forces`` (a tangent at a state whose forces
        the caller has). Raises NonPositiveJacobian if any det F <= 0.
        """
        # a trial Newton state far from equilibrium may overflow the fibre exponential: the
        # caller sees the non-finite residual and cuts the step back, so no warning is due
        with np.errstate(over="ignore", invalid="ignore"):
            return self._assemble(u, field_scale, tangent, forces)

    def _assemble(self, u: np.ndarray, field_scale: float, tangent: bool, forces: bool):
        ne, nn = self.mesh.n_elements, self.nn
        Re = np.empty((ne, nn, 3)) if forces else None
        Ke = np.empty((ne, 3 * nn, 3 * nn)) if tangent else None
        for _name, reg, els in self._chunks():
            F = self.deformation_gradient(u, els)
            J = np.linalg.det(F)
            if not (J > 0).all():
                raise NonPositiveJacobian(f"det F = {J.min():.3g} <= 0")
            E = reg.field_V_per_mm * field_scale
            S, CC = reg.material.pk2_and_tangent(F, E, tangent=tangent)
            G = self.G[els]
            if forces:
                P = F @ S  # (n, nq, i, J)
                # Re[e, a, i] = sum_(q,J) G[e, a, (q,J)] P[e, q, i, J]
                Re[els] = G @ P.transpose(0, 1, 3, 2).reshape(len(els), -1, 3)
            if tangent:
                Ke[els] = self._element_tangent(F, S, CC, self.dNdX[els], G)
        if not forces:
            return None, None, Ke
        r = np.bincount(self.edof.ravel(), Re.ravel(), minlength=self.ndof)
        r_abs = np.bincount(self.edof.ravel(), np.abs(Re).ravel(), minlength=self.ndof)
        return r, r_abs, Ke

    @staticmethod
    def _element_tangent(F, S, CC, dN, G) -> np.ndarray:
        """K_e[(a,i),(b,k)] = sum_q dV dN_aJ (F_iI CC_IJKL F_kK + d_ik S_JL) dN_bL, with
        G[e, a, (q,J)] = dV dN_aJ."""
        n, nq, nn, _ = dN.shape
        A = np.einsum("eqiI,eqIJKL,eqkK->eqiJkL", F, CC, F, optimize=True)
        for i in range(3):  # the geometric (initial-stress) part d_ik S_JL
            A[:, :, i, :, i, :] += S
        # T[e,q,(i,J,k),b] = A_iJkL dN_bL, then ordered (e, (q,J), (i,b,k)) so that the product
        # with G below comes out in element-dof order (a,i) x (b,k) without a final transpose
        T = A.reshape(n * nq, 27, 3) @ dN.reshape(n * nq, nn, 3).transpose(0, 2, 1)
        T = T.reshape(n, nq, 3, 3, 3, nn).transpose(0, 1, 3, 2, 5, 4)  # (e, q, J, i, b, k)
        K = G @ T.reshape(n, nq * 3, 9 * nn)  # (e, a, (i, b, k))
        return K.reshape(n, 3 * nn, 3 * nn)

    def energy(self, u: np.ndarray, field_scale: float) -> float:
        """Total stored (strain + electric) energy, N mm."""
        total = 0.0
        for _name, reg, els in self._chunks():
            F = self.deformation_gradient(u, els)
            W = reg.material.energy(F, reg.field_V_per_mm * field_scale)
            total += float((W * self.dV[els]).sum())
        return total

    def element_fields(self, u: np.ndarray, field_scale: float) -> tuple[np.ndarray, np.ndarray]:
        """Volume averages per element of J (ne,) and Cauchy stress (ne, 3, 3) in MPa."""
        ne = self.mesh.n_elements
        Jm = np.empty(ne)
        sm = np.empty((ne, 3, 3))
        for _name, reg, els in self._chunks():
            F = self.deformation_gradient(u, els)
            s = reg.material.cauchy(F, reg.field_V_per_mm * field_scale)
            dV = self.dV[els]
            vol = dV.sum(axis=1)
            Jm[els] = (np.linalg.det(F) * dV).sum(axis=1) / vol
            sm[els] = np.einsum("eq,eqij->eij", dV, s) / vol[:, None, None]
        return Jm, sm




class SparsePattern:
    """Maps element-matrix entries to a CSR matrix over reduced unknowns, computed once.

    ``red`` (ndof,) gives each full dof its reduced unknown, or -1 when it is prescribed.
    Several dofs may share one unknown (a rigid tie).
    """

    def __init__(self, edof: np.ndarray, red: np.ndarray, n_red: int):
        ne, m = edof.shape
        rows = red[edof][:, :, None]
        cols = red[edof][:, None, :]
        valid = ((rows >= 0) & (cols >= 0)).ravel()
        key = (
            np.broadcast_to(rows, (ne, m, m)).ravel() * n_red
            + np.broadcast_to(cols, (ne, m, m)).ravel()
        )[valid]
        uniq, inv = np.unique(key, return_inverse=True)
        self.valid = valid
        self.inverse = inv
        self.indices = (uniq % n_red).astype(np.int32)
        row_of = uniq // n_red
        self.indptr = np.searchsorted(row_of, np.arange(n_red + 1)).astype(np.int32)
        self.n = n_red
        self.nnz = len(uniq)
        # the upper triangle (col >= row) of the same CSR, for symmetric solvers
        self.upper = self.indices >= row_of
        self.upper_indices = self.indices[self.upper]
        self.upper_indptr = np.searchsorted(row_of[self.upper], np.arange(n_red + 1)).astype(
            np.int32
        )

    def matrix(self, Ke: np.ndarray, upper: bool = False) -> sp.csr_matrix:
        """The assembled (n, n) CSR matrix, or only its upper triangle (``upper``)."""
        data = np.bincount(self.inverse, Ke.reshape(-1)[self.valid], minlength=self.nnz)
        if upper:
            return sp.csr_matrix(
                (data[self.upper], self.upper_indices, self.upper_indptr), shape=(self.n, self.n)
            )
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
