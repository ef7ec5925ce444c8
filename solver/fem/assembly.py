"""Total-Lagrangian assembly of internal forces and the consistent tangent.

Vectorized over elements x quadrature points; element geometry (dN/dX, dV) and the sparse
pattern are computed once per mesh. The material law enters only through
``FiberDE.pk2_and_tangent`` (and ``energy``). Displacements ``u`` are (n_nodes, 3) in mm,
forces in N.

History (viscoelastic Maxwell branches, ``FiberDE.branches``): each cell block holds the
committed internal variables Cv per (element, quadrature point) of every region with branches
(``CellBlock.history``, region -> (n_region_elements, nq, history_slots, 3, 3): the branches'
Cv, then Cbar of the committed state for the exponential update) and the assembler
the time increment ``dt_s`` of the step being solved. Forces and tangents are the algorithmic
ones of that step (the update from the committed history); ``commit(u)`` takes the updated
history at a converged state and sets ``dt_s`` to 0, so a failed or cut-back step never
touches the history. Without branches nothing of this runs.

The potential formulation (``potential_scale_V`` given): the electric potential phi is a
nodal unknown with the displacement's interpolation, the field is E0 = -Grad phi and the
residual gains Gauss's law R_phi[a] = int D0 . Grad N_a dV (D0 = -dW/dE: no free charge in
the body; on an electrode, the charge is -R_phi summed over its nodes). The unknown stored is
psi = phi / s with s = ``potential_scale_V`` (V per mm-like unit), chosen so that the
potential block s^2 int eps J C^-1 of the tangent is of the order of the mechanical one; its
residual s R_phi is then in N like the forces. The coupled tangent is symmetric and
indefinite (the energy is a maximum in phi). The flat unknowns are (n_nodes, 3)
displacements then n_nodes potentials (``solver.fem.constraints.flat_dofs``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from frde.solver.fem.elements import element_for
from frde.solver.fem.linear import Csr, index32
from frde.solver.fem.mesh import Mesh
from frde.solver.fiber_layout import mean_angle
from frde.solver.material import FiberDE

CHUNK_ELEMENTS = 256  # bounds the memory of the 4th-order tangents per pass


@dataclass
class MaterialRegion:
    """Elements sharing one material law and one nominal field (V/mm at full load)."""

    elements: np.ndarray  # (n,) element numbers
    material: FiberDE
    field_V_per_mm: np.ndarray  # (3,)
    layout: object | None = None  # solver.fiber_layout.FiberLayout: fibres varying in space
    layout_elements: np.ndarray | None = None  # the layout's element ids (None: ``elements``)


def _check_cover(mesh: Mesh, regions: dict[str, MaterialRegion]) -> None:
    """Every element in exactly one region."""
    covered = np.zeros(mesh.n_elements, bool)
    for name, reg in regions.items():
        if covered[reg.elements].any():
            raise ValueError(f"region {name!r} overlaps another region")
        covered[reg.elements] = True
    if not covered.all():
        raise ValueError(f"{int((~covered).sum())} elements belong to no region")


class NonPositiveJacobian(ArithmeticError):
    """Some quadrature point has det F <= 0 (an inverted element)."""


class CellBlock:
    """The elements of one cell type: their reference geometry at the quadrature points
    (dN/dX (ne, nq, nn, 3), dV (ne, nq) mm^3), their dofs (ne, n_edof) and their material
    regions (element numbers local to the block). ``elements`` are the block's global element
    numbers (a mixed mesh numbers its elements block after block)."""

    def __init__(
        self,
        mesh: Mesh,
        regions: dict[str, MaterialRegion],
        quad_order: int | None,
        n_nodes: int,
        potential: bool,
        first_element: int = 0,
    ):
        self.mesh, self.regions = mesh, regions
        self.cell_type = mesh.cell_type
        self.elements = first_element + np.arange(mesh.n_elements)
        elem = element_for(mesh.cell_type)
        xi, w = elem.rule(quad_order)
        _, dNdxi = elem.shape(xi)  # (nq, nn, 3)
        X = mesh.points[mesh.cells]  # (ne, nn, 3)
        Jac = np.einsum("eai,qaj->eqij", X, dNdxi)  # dX_i/dxi_j
        detJ = np.linalg.det(Jac)
        if (detJ <= 0).any():
            bad = first_element + np.flatnonzero((detJ <= 0).any(axis=1))[:5]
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
        self.edof = (3 * mesh.cells[:, :, None] + np.arange(3)).reshape(len(mesh.cells), -1)
        if potential:  # element dofs: (a, i) displacements, then the potentials
            self.edof = np.hstack([self.edof, 3 * n_nodes + mesh.cells])
        self.history: dict[str, np.ndarray] = {
            name: reg.material.initial_history((len(reg.elements), self.gauss_points))
            for name, reg in regions.items()
            if reg.material.has_history
        }
        """Region -> the committed Cv of its branches, (n_region_elements, nq, nb, 3, 3)."""
        self.fibers = self._local_fibers(elem, xi, X)
        self._laws: dict[tuple[str, int], FiberDE] = {}  # (region, chunk start) -> its law
        """Region -> its fibres at the quadrature points (``fiber_layout.LocalFibers``,
        (n_region_elements, nq, ...)), for the regions with a layout."""

    def _local_fibers(self, elem, xi, X) -> dict:
        out = {}
        for name, reg in self.regions.items():
            if reg.layout is None:
                continue
            N, _ = elem.shape(xi)  # (nq, nn)
            Xq = np.einsum("qa,eai->eqi", N, X[reg.elements])  # (n, nq, 3) mm
            ids = reg.elements if reg.layout_elements is None else reg.layout_elements
            out[name] = reg.layout.evaluate(Xq, ids)
        return out

    def law(self, name: str, reg: MaterialRegion, sl: slice) -> FiberDE:
        """The material of the region's elements ``sl`` (a slice of ``reg.elements``): its
        law, with the layout's fibres there if it has one."""
        lf = self.fibers.get(name)
        if lf is None:
            return reg.material
        key = (name, sl.start)  # the chunks are fixed: each chunk's law is made once
        law = self._laws.get(key)
        if law is None:
            law = self._laws[key] = replace(reg.material, local_fibers=lf[sl])
        return law

    def fiber_angles(self) -> np.ndarray:
        """The volume-average fibre angle per element of the block (ne,), deg (NaN without
        fibres)."""
        out = np.full(self.mesh.n_elements, np.nan)
        for name, reg in self.regions.items():
            law = reg.material
            const = law.fiber_angle_deg if law.has_fibers else None
            out[reg.elements] = mean_angle(self.fibers.get(name), const, self.dV[reg.elements])
        return out

    @property
    def gauss_points(self) -> int:
        return int(self.dV.shape[1])

    def nominal_field(self, phi: np.ndarray, elements: np.ndarray) -> np.ndarray:
        """E0 = -Grad phi at the quadrature points of ``elements`` (local): (n, nq, 3), V/mm."""
        return -np.einsum("ea,eqaK->eqK", phi[self.mesh.cells[elements]], self.dNdX[elements])

    def field(self, reg: MaterialRegion, field_scale: float, phi, els) -> np.ndarray:
        """The nominal field at the quadrature points of ``els``: from the potential, or the
        region's field at full load times ``field_scale``."""
        if phi is not None:
            return self.nominal_field(phi, els)
        return reg.field_V_per_mm * field_scale

    def deformation_gradient(self, u: np.ndarray, elements: np.ndarray) -> np.ndarray:
        """F at the quadrature points of ``elements`` (local): (n, nq, 3, 3)."""
        ue = u[self.mesh.cells[elements]]  # (n, nn, 3)
        return np.eye(3) + ue.transpose(0, 2, 1)[:, None] @ self.dNdX[elements]

    def chunks_at(self):
        """(name, region, slice of the region's elements, local elements) per chunk."""
        for name, reg in self.regions.items():
            for s in range(0, len(reg.elements), CHUNK_ELEMENTS):
                sl = slice(s, s + CHUNK_ELEMENTS)
                yield name, reg, sl, reg.elements[sl]

    def chunk_history(self, name: str, sl: slice) -> np.ndarray | None:
        """The committed Cv of a chunk of a region (None: the region has no branches)."""
        H = self.history.get(name)
        return None if H is None else H[sl]


class Assembler:
    """Internal force vector and tangent matrix of a mesh with per-region materials and fields,
    over its cell blocks (one per cell type; a mixed mesh has several)."""

    def __init__(
        self,
        mesh: Mesh,
        regions: dict[str, MaterialRegion],
        quad_order: int | None = None,
        potential_scale_V: float | None = None,
    ):
        self.mesh = mesh
        self.regions = regions
        self.potential_scale = potential_scale_V
        self.ndof = (4 if self.potential else 3) * mesh.n_nodes
        _check_cover(mesh, regions)
        if self.potential and any(np.any(r.field_V_per_mm) for r in regions.values()):
            raise ValueError("the potential formulation takes no nominal region fields")
        parts = mesh.part_meshes() if mesh.mixed else [(mesh, np.arange(mesh.n_elements))]
        self.blocks: list[CellBlock] = []
        for sub, els in parts:  # on the same (global) nodes
            regs = {}
            for name, reg in regions.items():
                mask = (reg.elements >= els[0]) & (reg.elements <= els[-1])
                inside = reg.elements[mask]
                if len(inside):
                    ids = reg.elements if reg.layout_elements is None else reg.layout_elements
                    regs[name] = MaterialRegion(
                        inside - els[0], reg.material, reg.field_V_per_mm, reg.layout, ids[mask]
                    )
            if not mesh.mixed:
                regs = regions
            self.blocks.append(
                CellBlock(sub, regs, quad_order, mesh.n_nodes, self.potential, int(els[0]))
            )
        self.edof = [b.edof for b in self.blocks]
        """(ne, n_edof) element dofs per block."""
        self._dt_s = 0.0
        self.fibers = {name: lf for b in self.blocks for name, lf in b.fibers.items()}
        """Region name -> its fibres at the quadrature points (one block's, per region)."""

    def fiber_angles(self) -> np.ndarray:
        """The volume-average fibre angle per element (ne,), deg (NaN without fibres)."""
        out = np.full(self.mesh.n_elements, np.nan)
        for b in self.blocks:
            out[b.elements] = b.fiber_angles()
        return out

    # ------------------------------------------------------------------ history
    @property
    def has_history(self) -> bool:
        """True when some region's material has Maxwell branches."""
        return any(b.history for b in self.blocks)

    @property
    def dt_s(self) -> float:
        """The time increment (s) of the step being solved (0: the committed state itself)."""
        return self._dt_s

    @dt_s.setter
    def dt_s(self, value: float) -> None:
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"dt_s (= {value}) must be a finite number >= 0")
        self._dt_s = float(value)

    def history_snapshot(self) -> list[dict[str, np.ndarray]]:
        """A copy of the committed history: per cell block, region -> Cv."""
        return [{k: v.copy() for k, v in b.history.items()} for b in self.blocks]

    def restore_history(self, snap: list[dict[str, np.ndarray]]) -> None:
        """Set the committed history to a ``history_snapshot`` (dt_s is left as it is)."""
        if len(snap) != len(self.blocks) or any(
            set(s) != set(b.history) for s, b in zip(snap, self.blocks, strict=True)
        ):
            raise ValueError("the history snapshot is not of this assembler's regions")
        for s, b in zip(snap, self.blocks, strict=True):
            b.history = {k: np.array(v, dtype=float, copy=True) for k, v in s.items()}

    def updated_history(self, u: np.ndarray, dt_s: float | None = None):
        """The history (a ``history_snapshot``) that the step to the state u (flat or
        (n_nodes, 3)) commits, with the time increment ``dt_s`` (default: the assembler's)."""
        dt = self._dt_s if dt_s is None else dt_s
        disp, _ = self.split(u)
        out = []
        for b in self.blocks:
            new = {k: v.copy() for k, v in b.history.items()}
            for name, reg, sl, els in b.chunks_at():
                if name not in new:
                    continue
                F = b.deformation_gradient(disp, els)
                new[name][sl] = reg.material.updated_history(F, b.history[name][sl], dt)
            out.append(new)
        return out

    def commit(self, u: np.ndarray) -> None:
        """Commit the updated history of the converged state u and set ``dt_s`` to 0."""
        if self.has_history:
            self.restore_history(self.updated_history(u))
        self._dt_s = 0.0

    def _law(self, b: CellBlock, name: str, reg: MaterialRegion, sl, F, E, tangent: bool, J=None):
        """S, 2 dS/dC of a chunk: the algorithmic ones (from the committed history and dt_s)
        where the region has branches, else the elastic law's own (``J``: det F if known)."""
        law = b.law(name, reg, sl)
        H = b.chunk_history(name, sl)
        if H is None:
            return law.pk2_and_tangent(F, E, tangent=tangent, J=J)
        S, CC, _ = law.pk2_and_tangent(F, E, tangent=tangent, history=H, dt_s=self._dt_s, J=J)
        return S, CC

    def volume_mm3(self) -> float:
        """The reference volume of the mesh, mm^3 (the quadrature's)."""
        return sum(float(b.dV.sum()) for b in self.blocks)

    @property
    def gauss_points_per_element(self) -> int | dict[str, int]:
        """Quadrature points per element (per cell type for a mixed mesh)."""
        if self.mesh.mixed:
            return {b.cell_type: b.gauss_points for b in self.blocks}
        return self.blocks[0].gauss_points

    @property
    def potential(self) -> bool:
        """True when the electric potential is an unknown (the potential formulation)."""
        return self.potential_scale is not None

    def split(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Displacements (n_nodes, 3) mm and potentials (n_nodes,) V of a state: a flat
        (ndof,) vector, or (n_nodes, 3) displacements alone."""
        n = self.mesh.n_nodes
        u = np.asarray(u)
        if u.ndim == 2:
            if self.potential:
                raise ValueError("the potential formulation needs the flat state (ndof,)")
            return u, None
        disp = u[: 3 * n].reshape(n, 3)
        if not self.potential:
            return disp, None
        return disp, u[3 * n :] * self.potential_scale

    def deformation_gradient(self, u: np.ndarray, elements: np.ndarray) -> np.ndarray:
        """F at the quadrature points of ``elements`` of a one-block mesh: (n, nq, 3, 3)."""
        if len(self.blocks) != 1:
            raise ValueError("a mixed mesh: take F from each of Assembler.blocks")
        return self.blocks[0].deformation_gradient(u, elements)

    # ------------------------------------------------------------------ forces and tangent
    def assemble(
        self, u: np.ndarray, field_scale: float, tangent: bool = True, forces: bool = True
    ):
        """Internal force (ndof,), its absolute-contribution scale (ndof,) and element matrices.

        Returns (r, r_abs, Ke) with Ke a list (one per cell block) of (ne, n_edof, n_edof)
        arrays in element dof order, or None without ``tangent``; r and r_abs are None without
        ``forces`` (a tangent at a state whose forces the caller has). Raises
        NonPositiveJacobian if any det F <= 0.
        """
        # a trial Newton state far from equilibrium may overflow the fibre exponential: the
        # caller sees the non-finite residual and cuts the step back, so no warning is due
        with np.errstate(over="ignore", invalid="ignore"):
            r = r_abs = None
            Ke = []
            for b in self.blocks:
                if self.potential:
                    Re, K = self._coupled(b, u, tangent, forces)
                else:
                    Re, K = self._mechanical(b, u, field_scale, tangent, forces)
                if forces:
                    r_k, ra_k = self._sum(b, Re)
                    r = r_k if r is None else r + r_k
                    r_abs = ra_k if r_abs is None else r_abs + ra_k
                Ke.append(K)
            return r, r_abs, (Ke if tangent else None)

    def _mechanical(self, b: CellBlock, u, field_scale: float, tangent: bool, forces: bool):
        u, _ = self.split(u)
        ne, nn = b.mesh.n_elements, b.nn
        Re = np.empty((ne, nn, 3)) if forces else None
        Ke = np.empty((ne, 3 * nn, 3 * nn)) if tangent else None
        for name, reg, sl, els in b.chunks_at():
            F, J = self._checked_F(b, u, els, with_J=True)
            E = reg.field_V_per_mm * field_scale
            S, CC = self._law(b, name, reg, sl, F, E, tangent, J)
            G = b.G[els]
            if forces:
                Re[els] = self._element_forces(F, S, G)
            if tangent:
                Ke[els] = self._element_tangent(F, S, CC, b.dNdX[els], G)
        return (Re.reshape(ne, -1) if forces else None), Ke

    @staticmethod
    def _checked_F(b: CellBlock, u: np.ndarray, els: np.ndarray, with_J: bool = False):
        """F at the quadrature points of ``els`` (and its det, ``with_J``); raises
        NonPositiveJacobian if any det F <= 0."""
        F = b.deformation_gradient(u, els)
        J = np.linalg.det(F)
        if not (J > 0).all():
            raise NonPositiveJacobian(f"det F = {J.min():.3g} <= 0")
        return (F, J) if with_J else F

    @staticmethod
    def _element_forces(F, S, G) -> np.ndarray:
        """Re[e, a, i] = sum_(q,J) G[e, a, (q,J)] (F S)[e, q, i, J]: (n, nn, 3), N."""
        P = F @ S
        return G @ P.transpose(0, 1, 3, 2).reshape(len(F), -1, 3)

    def _sum(self, b: CellBlock, Re_flat: np.ndarray):
        """A block's element vectors (ne, n_edof) summed into (r, r_abs), each (ndof,)."""
        e = b.edof.ravel()
        r = np.bincount(e, Re_flat.ravel(), minlength=self.ndof)
        return r, np.bincount(e, np.abs(Re_flat).ravel(), minlength=self.ndof)

    def _coupled(self, b: CellBlock, u: np.ndarray, tangent: bool, forces: bool):
        """Forces, Gauss's law and the coupled tangent of the potential formulation: element
        vectors [(a, i) forces, a: s R_phi] and matrices [[K_uu, K_upsi], [K_upsi^T,
        K_psipsi]] (K_psipsi = -s^2 int dN eps J C^-1 dN, negative definite)."""
        disp, phi = self.split(u)
        s = self.potential_scale
        ne, nn = b.mesh.n_elements, b.nn
        Re = np.empty((ne, 4 * nn)) if forces else None
        Ke = np.empty((ne, 4 * nn, 4 * nn)) if tangent else None
        m = 3 * nn
        for name, reg, sl, els in b.chunks_at():
            F = self._checked_F(b, disp, els)
            E = b.nominal_field(phi, els)
            H = b.chunk_history(name, sl)
            law = b.law(name, reg, sl)
            if H is None:
                out = law.coupled(F, E, tangent=tangent)
            else:
                out = law.coupled(F, E, tangent=tangent, history=H, dt_s=self._dt_s)
            S = out["S"]
            G = b.G[els]  # (n, nn, (q, J))
            dN = b.dNdX[els]
            n, nq = dN.shape[:2]
            if forces:
                Re[els, :m] = self._element_forces(F, S, G).reshape(n, m)
                Re[els, m:] = s * (G @ out["D0"].reshape(n, nq * 3, 1))[..., 0]
            if tangent:
                Ke[els, :m, :m] = self._element_tangent(F, S, out["CC"], dN, G)
                # K_upsi[(a,i), b] = -s sum_q dV dN_aJ F_iI dS_IJ/dE_K dN_bK
                B = np.einsum("eqiI,eqIJK->eqJiK", F, out["dS_dE"], optimize=True)
                T = B.reshape(n * nq, 9, 3) @ dN.reshape(n * nq, nn, 3).transpose(0, 2, 1)
                Kup = -s * (G @ T.reshape(n, nq * 3, 3 * nn))  # (e, a, (i, b))
                Kup = Kup.reshape(n, nn, 3, nn).reshape(n, m, nn)
                Ke[els, :m, m:] = Kup
                Ke[els, m:, :m] = Kup.transpose(0, 2, 1)
                # K_psipsi[a, b] = -s^2 sum_q dV dN_aJ (eps J C^-1)_JK dN_bK
                T = out["dD0_dE"].reshape(n * nq, 3, 3) @ dN.reshape(n * nq, nn, 3).transpose(
                    0, 2, 1
                )
                Ke[els, m:, m:] = -(s * s) * (G @ T.reshape(n, nq * 3, nn))
        return Re, Ke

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
        """Total stored (strain + electric) energy, N mm (the branches' at the committed
        history)."""
        total = 0.0
        disp, phi = self.split(u)
        for b in self.blocks:
            part = 0.0
            for name, reg, sl, els in b.chunks_at():
                F = b.deformation_gradient(disp, els)
                E = b.field(reg, field_scale, phi, els)
                W = b.law(name, reg, sl).energy(F, E, history=b.chunk_history(name, sl))
                part += float((W * b.dV[els]).sum())
            total += part
        return total

    def element_fields(self, u: np.ndarray, field_scale: float) -> tuple[np.ndarray, np.ndarray]:
        """Volume averages per element of J (ne,) and Cauchy stress (ne, 3, 3) in MPa."""
        return tuple(self.element_averages(u, field_scale)[k] for k in ("J", "cauchy_MPa"))

    def element_averages(
        self, u: np.ndarray, field_scale: float, history=None
    ) -> dict[str, np.ndarray]:
        """Volume averages per element: "J" (ne,), "cauchy_MPa" (ne, 3, 3), the nominal field
        "nominal_field_V_per_mm" (ne, 3) and displacement "nominal_displacement_C_per_mm2"
        (ne, 3) (reference configuration). With branches the stress is the one at the
        ``history`` given (a ``history_snapshot``; default: the committed one) and
        "viscous_stretch" (ne, n_branches_max) is added: per branch, the largest principal
        stretch of its viscous part, sqrt(max eig Cv) (1 where a region has fewer branches);
        the fibre angle "fiber_angle_deg" (ne,), deg (NaN without fibres)."""
        if history is not None:
            saved = self.history_snapshot()
            self.restore_history(history)
            try:
                return self.element_averages(u, field_scale)
            finally:
                self.restore_history(saved)
        ne = self.mesh.n_elements
        out = {
            "J": np.empty(ne),
            "cauchy_MPa": np.empty((ne, 3, 3)),
            "nominal_field_V_per_mm": np.empty((ne, 3)),
            "nominal_displacement_C_per_mm2": np.empty((ne, 3)),
            "fiber_angle_deg": self.fiber_angles(),
        }
        nb = max((len(r.material.branches) for r in self.regions.values()), default=0)
        if nb:
            out["viscous_stretch"] = np.ones((ne, nb))
        disp, phi = self.split(u)
        for b in self.blocks:
            for name, reg, sl, els in b.chunks_at():
                F = b.deformation_gradient(disp, els)
                E = np.broadcast_to(b.field(reg, field_scale, phi, els), F.shape[:-1])
                dV = b.dV[els]
                vol = dV.sum(axis=1)

                def avg(a, dV=dV, vol=vol):
                    shape = (-1,) + (1,) * (a.ndim - 2)
                    return np.einsum("eq,eq...->e...", dV, a) / vol.reshape(shape)

                g = b.elements[els]
                out["J"][g] = avg(np.linalg.det(F))
                law = b.law(name, reg, sl)
                H = b.chunk_history(name, sl)
                if H is None:
                    out["cauchy_MPa"][g] = avg(law.cauchy(F, E))
                else:  # the stress at the committed history (dt = 0)
                    S = law.pk2_and_tangent(F, E, tangent=False, history=H)[0]
                    sig = F @ S @ np.swapaxes(F, -1, -2) / np.linalg.det(F)[..., None, None]
                    out["cauchy_MPa"][g] = avg(sig)
                    nbr = len(reg.material.branches)  # the Cv slots (then Cbar_n)
                    lam_v = np.sqrt(np.linalg.eigvalsh(H[:, :, :nbr])[..., -1])  # (n, nq, nb)
                    out["viscous_stretch"][g, : lam_v.shape[-1]] = avg(lam_v)
                out["nominal_field_V_per_mm"][g] = avg(E)
                out["nominal_displacement_C_per_mm2"][g] = 1e-3 * avg(
                    law.electric_displacement(F, E)
                )
        return out


class SparsePattern:
    """Maps element-matrix entries to a CSR matrix over reduced unknowns, computed once.

    ``red`` (ndof,) gives each full dof its reduced unknown, or -1 when it is prescribed.
    Several dofs may share one unknown (a rigid tie).
    """

    def __init__(self, edof: list[np.ndarray], red: np.ndarray, n_red: int):
        keys, self.valid = [], []
        for e in edof:  # one (ne, m) dof array per cell block
            ne, m = e.shape
            rows = red[e][:, :, None]
            cols = red[e][:, None, :]
            valid = ((rows >= 0) & (cols >= 0)).ravel()
            keys.append((
                np.broadcast_to(rows, (ne, m, m)).ravel() * n_red
                + np.broadcast_to(cols, (ne, m, m)).ravel()
            )[valid])  # fmt: skip
            self.valid.append(valid)
        key = np.concatenate(keys)
        uniq, inv = np.unique(key, return_inverse=True)
        self.inverse = inv
        self.indices = (uniq % n_red).astype(np.int32)
        row_of = uniq // n_red
        self.indptr = index32(np.searchsorted(row_of, np.arange(n_red + 1)))
        self.n = n_red
        self.nnz = len(uniq)
        # the upper triangle (col >= row) of the same CSR, for symmetric solvers
        self.upper = self.indices >= row_of
        self.upper_indices = self.indices[self.upper]
        self.upper_indptr = index32(np.searchsorted(row_of[self.upper], np.arange(n_red + 1)))
        self._upper_entries = None  # (positions per block, inverse): made at the first use

    def csr(self, Ke: list[np.ndarray], upper: bool = False) -> Csr:
        """The assembled (n, n) matrix of the blocks' element matrices Ke (one (ne, m, m)
        array per cell block) as CSR arrays (sorted columns; the index arrays are this
        pattern's own, shared by every matrix of it), or only its upper triangle (``upper``)."""
        if upper:  # only the element entries that land in the upper triangle: half the work
            pos, inv = self._upper()
            entries = np.concatenate([K.reshape(-1)[p] for K, p in zip(Ke, pos, strict=True)])
            data = np.bincount(inv, entries, minlength=len(self.upper_indices))
            return Csr(data, self.upper_indices, self.upper_indptr, (self.n, self.n))
        entries = np.concatenate([K.reshape(-1)[v] for K, v in zip(Ke, self.valid, strict=True)])
        data = np.bincount(self.inverse, entries, minlength=self.nnz)
        return Csr(data, self.indices, self.indptr, (self.n, self.n))

    def matrix(self, Ke: list[np.ndarray], upper: bool = False):
        """``csr(Ke, upper)`` as a SciPy CSR matrix (scipy.sparse.csr_matrix)."""
        import scipy.sparse as sp  # (~0.1 s of start-up: not on the solve path with PARDISO)

        data, indices, indptr, shape = self.csr(Ke, upper)
        return sp.csr_matrix((data, indices, indptr), shape=shape)

    def _upper(self):
        """Per block, the flat positions of the element entries whose global entry is in the
        upper triangle (in the order ``matrix`` sums them, so the sums are the same bits), and
        each one's index among the upper entries."""
        if self._upper_entries is None:
            rank = np.cumsum(self.upper) - 1  # a global entry's index among the upper ones
            pos, inv, start = [], [], 0
            for v in self.valid:
                where = np.flatnonzero(v)
                glob = self.inverse[start : start + len(where)]
                keep = self.upper[glob]
                pos.append(where[keep])
                inv.append(rank[glob[keep]])
                start += len(where)
            self._upper_entries = (pos, np.concatenate(inv))
        return self._upper_entries
