"""Sparse direct solvers: SciPy's SuperLU by default, pypardiso (MKL) when installed.

A solver is a factory ``factor(A) -> solve(b)`` so that one factorization can serve several
right-hand sides (the chord correction in ``newton``).
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

Factor = Callable[[sp.csr_matrix], Callable[[np.ndarray], np.ndarray]]


def _scipy_factor(A: sp.csr_matrix):
    lu = spla.splu(A.tocsc(), permc_spec="COLAMD")
    return lu.solve


def _pardiso_factor() -> Factor:
    import pypardiso

    def factor(A: sp.csr_matrix):
        solver = pypardiso.PyPardisoSolver()
        A = sp.csr_matrix(A)
        solver.factorize(A)

        def solve(b: np.ndarray) -> np.ndarray:
            return solver.solve(A, b)

        return solve

    return factor


def available() -> list[str]:
    names = ["scipy"]
    try:
        import pypardiso  # noqa: F401

        names.append("pardiso")
    except ImportError:
        pass
    return names


def make_linear_solver(name: str | None = None) -> tuple[str, Factor]:
    """("scipy" | "pardiso", factor). ``name`` None or "auto": $FRDE_LINEAR_SOLVER, else the fastest
    available. Asking for "pardiso" without pypardiso installed is a ValueError."""
    name = name or os.environ.get("FRDE_LINEAR_SOLVER", "auto")
    if name == "auto":
        name = "pardiso" if "pardiso" in available() else "scipy"
    if name == "scipy":
        return name, _scipy_factor
    if name == "pardiso":
        if "pardiso" not in available():
            raise ValueError("linear solver 'pardiso' needs pypardiso: pip install 'frde[fast]'")
        return name, _pardiso_factor()
    raise ValueError(f"linear solver must be 'auto', 'scipy' or 'pardiso', got {name!r}")
