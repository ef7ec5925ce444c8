"""Boundary conditions: prescribed displacements, rigid ties, and the reduced unknowns left.

Values are functions of the stage load factor lam in [0, 1]. A ``Dirichlet`` prescribes one
displacement component (mm) on a node set; a ``Tie`` makes every node of a set share one
unknown displacement component (further sets and components may share it too: ``also``),
either prescribed (``displacement_mm``) or loaded by a dead force (``force_N``, total on the
set).

Components 0, 1, 2 are the displacement components; ``POTENTIAL`` (3) is the electric
potential unknown of the potential formulation (its values are in the assembler's scaled
units, see ``solver.fem.assembly``). The flat dof vector holds the displacements node by
node, (u_x, u_y, u_z) of node 0, then node 1, ..., and after them the potentials, one per node
(``flat_dofs``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

POTENTIAL = 3
"""The component index of the electric potential."""


def flat_dofs(nodes, component: int, n_nodes: int) -> np.ndarray:
    """The flat dof indices of ``component`` on ``nodes`` (a mesh of ``n_nodes`` nodes)."""
    nodes = np.asarray(nodes)
    if component == POTENTIAL:
        return 3 * n_nodes + nodes
    return 3 * nodes + component


def constant(value) -> Callable[[float], np.ndarray | float]:
    return lambda lam: value


def ramp(start, end) -> Callable[[float], np.ndarray | float]:
    """Linear in the load factor: start at lam = 0, end at lam = 1 (scalars or arrays)."""
    start = np.asarray(start, float)
    end = np.asarray(end, float)
    return lambda lam: start + lam * (end - start)


@dataclass
class Dirichlet:
    nodes: np.ndarray
    component: int
    value_mm: Callable[[float], np.ndarray | float]
    name: str = ""


@dataclass
class Tie:
    nodes: np.ndarray
    component: int
    displacement_mm: Callable[[float], float] | None = None
    force_N: Callable[[float], float] | None = None
    name: str = ""
    also: list[tuple[np.ndarray, int]] = field(default_factory=list)
    """Further (nodes, component) sets sharing the same unknown (e.g. u_x on one edge and u_y
    on another: an equal-biaxial stretch); the force is then their total."""

    def dofs(self, n_nodes: int) -> np.ndarray:
        """The flat dofs that share this tie's unknown (a mesh of ``n_nodes`` nodes)."""
        sets = [(self.nodes, self.component), *self.also]
        return np.concatenate([flat_dofs(n, c, n_nodes) for n, c in sets])

    def __post_init__(self):
        if (self.displacement_mm is None) == (self.force_N is None):
            raise ValueError(f"tie {self.name!r}: give exactly one of displacement_mm, force_N")


@dataclass
class NodalForces:
    """Dead forces (N) on the nodes of a set in one component: ``force_N(lam)`` -> (n_nodes,)."""

    nodes: np.ndarray
    component: int
    force_N: Callable[[float], np.ndarray | float]
    name: str = ""


@dataclass
class DofMap:
    """Reduced unknowns q of one constraint set: u = u_prescribed + T q (T is 0/1)."""

    red: np.ndarray  # (ndof,) reduced index or -1
    n_red: int
    prescribed: list[tuple[np.ndarray, Callable[[float], np.ndarray | float]]]
    tie_columns: list[tuple[int, Callable[[float], float]]]  # (reduced index, force_N)
    nodal_forces: list[NodalForces] = field(default_factory=list)
    n_nodes: int = 0

    @classmethod
    def build(
        cls,
        ndof: int,
        dirichlet: list[Dirichlet],
        ties: list[Tie],
        forces: list[NodalForces] | None = None,
        n_nodes: int | None = None,
    ) -> DofMap:
        """The reduced unknowns of ``ndof`` flat dofs (``n_nodes`` nodes; default ndof / 3,
        a displacement-only problem)."""
        n_nodes = ndof // 3 if n_nodes is None else n_nodes
        red = np.zeros(ndof, dtype=np.int64)  # 0 = free, -1 = prescribed, -2-k = tie k
        prescribed = []
        for bc in dirichlet:
            dofs = flat_dofs(bc.nodes, bc.component, n_nodes)
            red[dofs] = -1
            prescribed.append((dofs, bc.value_mm))
        forced = []
        for k, tie in enumerate(ties):
            dofs = tie.dofs(n_nodes)
            if (red[dofs] == -1).any():
                raise ValueError(f"tie {tie.name!r} overlaps a prescribed displacement")
            if tie.displacement_mm is not None:
                red[dofs] = -1
                fn = tie.displacement_mm
                prescribed.append((dofs, fn))
            else:
                red[dofs] = -2 - k
                forced.append((k, dofs, tie.force_N))
        free = red == 0
        out = np.full(ndof, -1, dtype=np.int64)
        out[free] = np.arange(int(free.sum()))
        n = int(free.sum())
        tie_columns = []
        for _k, dofs, force in forced:
            out[dofs] = n
            tie_columns.append((n, force))
            n += 1
        return cls(out, n, prescribed, tie_columns, list(forces or []), n_nodes)

    def prescribed_values(self, u: np.ndarray, lam: float) -> None:
        """Write the prescribed displacements at load factor lam into the flat vector u."""
        for dofs, fn in self.prescribed:
            u[dofs] = fn(lam)

    def external_force(self, lam: float) -> np.ndarray:
        """Dead forces on the reduced unknowns (n_red,), N."""
        f = np.zeros(self.n_red)
        for col, fn in self.tie_columns:
            f[col] += fn(lam)
        if self.nodal_forces:
            full = np.zeros(len(self.red))
            for nf in self.nodal_forces:
                dofs = flat_dofs(nf.nodes, nf.component, self.n_nodes)
                np.add.at(full, dofs, nf.force_N(lam))
            f += self.reduce(full)
        return f

    def reduce(self, r_full: np.ndarray) -> np.ndarray:
        """T^T r: sum of full-dof values into the reduced unknowns."""
        m = self.red >= 0
        return np.bincount(self.red[m], r_full[m], minlength=self.n_red)

    def expand(self, q: np.ndarray) -> np.ndarray:
        """T q as a full vector (zero on prescribed dofs)."""
        out = np.zeros(len(self.red))
        m = self.red >= 0
        out[m] = q[self.red[m]]
        return out
