"""Sparse direct solvers: SciPy's SuperLU by default, pypardiso (MKL) when installed.

A solver is a factory ``factor(A) -> solve(b)`` so that one factorization can serve several
right-hand sides (the chord correction in ``newton``). A factory whose ``takes_upper_triangle``
is True (PARDISO) is given only the upper triangle of the symmetric matrix.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

Factor = Callable[[sp.csr_matrix], Callable[[np.ndarray], np.ndarray]]


def _scipy_factor() -> Factor:
    def factor(A: sp.csr_matrix):
        lu = spla.splu(A.tocsc(), permc_spec="COLAMD")  # measured faster than MMD_AT_PLUS_A here
        return lu.solve

    return factor


class _PardisoSymmetric:
    """MKL PARDISO on the upper triangle of a real symmetric matrix; it is given only that
    triangle (``takes_upper_triangle``).

    A stable equilibrium has a positive-definite tangent, so the first choice is a Cholesky
    factorization (mtype 2, about a third cheaper than the pivoting LDL^T); the first matrix
    that is not positive definite (PARDISO error -4: near a limit point, or a trial state far
    from equilibrium) switches this solver to the symmetric-indefinite LDL^T (mtype -2) for
    good. The symbolic analysis (phase 11) runs once per sparsity pattern and type; each new
    matrix of the same pattern only gets a numerical factorization (phase 22), each
    right-hand side a solve (phase 33).
    """

    takes_upper_triangle = True

    def __init__(self, indefinite: bool = False):
        import pypardiso
        from pypardiso.pardiso_wrapper import PyPardisoError

        self._pypardiso = pypardiso
        self._error = PyPardisoError
        self.mtype = -2 if indefinite else 2
        self.solver = self._new_solver()
        self.pattern: tuple[np.ndarray, np.ndarray] | None = None

    def _new_solver(self):
        """A PARDISO handle for ``self.mtype`` with explicit settings: METIS ordering, no
        iterative refinement unless pivots were perturbed (MKL's default of two refinement
        steps per solve cost 2.4x the back-substitution at 43k DOFs and barely changed the
        residual; Newton recomputes the residual itself), Bunch-Kaufman pivoting and 1e-8
        pivot perturbation for the indefinite type."""
        s = self._pypardiso.PyPardisoSolver(mtype=self.mtype)
        s.iparm[0] = 1  # these settings, not all defaults
        s.iparm[1] = 2  # METIS nested dissection
        s.iparm[7] = 0  # refinement only after perturbed pivots (then 2 steps)
        s.iparm[9] = 8  # pivot perturbation 1e-8 (symmetric indefinite)
        s.iparm[20] = 1  # Bunch-Kaufman 1x1 and 2x2 pivots (symmetric indefinite)
        return s

    def _factorize(self, U: sp.csr_matrix) -> None:
        s = self.solver
        s._check_A(U)
        same = self.pattern is not None and (
            np.array_equal(self.pattern[0], U.indptr) and np.array_equal(self.pattern[1], U.indices)
        )
        dummy = np.zeros((U.shape[0], 1))
        if not same:
            s.set_phase(11)
            s._call_pardiso(U, dummy)
            self.pattern = (U.indptr.copy(), U.indices.copy())
        s.set_phase(22)
        s._call_pardiso(U, dummy)

    def __call__(self, U: sp.csr_matrix):
        U.sort_indices()
        try:
            self._factorize(U)
        except self._error as exc:
            if self.mtype != 2 or "-4" not in str(exc):
                raise
            self.solver.free_memory(everything=True)
            self.mtype = -2  # not positive definite: pivoting LDL^T from now on
            self.solver = self._new_solver()
            self.pattern = None
            self._factorize(U)
        s = self.solver

        def solve(b: np.ndarray) -> np.ndarray:
            s.set_phase(33)
            return s._call_pardiso(U, np.asfortranarray(b.reshape(-1, 1)))[:, 0]

        return solve


def available() -> list[str]:
    names = ["scipy"]
    try:
        import pypardiso  # noqa: F401

        names.append("pardiso")
    except ImportError:
        pass
    return names


def make_linear_solver(name: str | None = None, indefinite: bool = False) -> tuple[str, Factor]:
    """("scipy" | "pardiso", factor). ``name`` None or "auto": $FRDE_LINEAR_SOLVER, else the fastest
    available. Asking for "pardiso" without pypardiso installed is a ValueError.
    ``indefinite``: every matrix will be symmetric indefinite (a saddle point, the potential
    formulation): PARDISO starts with the pivoting LDL^T (SuperLU pivots anyway)."""
    name = name or os.environ.get("FRDE_LINEAR_SOLVER", "auto")
    if name == "auto":
        name = "pardiso" if "pardiso" in available() else "scipy"
    if name == "scipy":
        return name, _scipy_factor()
    if name == "pardiso":
        if "pardiso" not in available():
            raise ValueError(
                "linear solver 'pardiso' needs pypardiso (a dependency of frde on x86-64 "
                "Linux and Windows; elsewhere try pip install pypardiso)"
            )
        return name, _PardisoSymmetric(indefinite)
    raise ValueError(f"linear solver must be 'auto', 'scipy' or 'pardiso', got {name!r}")
