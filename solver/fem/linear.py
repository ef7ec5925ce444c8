"""Sparse direct solvers: SciPy's SuperLU by default, pypardiso (MKL) when installed."""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

LinearSolver = Callable[[sp.csr_matrix, np.ndarray], np.ndarray]


def _scipy(A: sp.csr_matrix, b: np.ndarray) -> np.ndarray:
    return spla.spsolve(A.tocsc(), b)


def _pardiso() -> LinearSolver:
    import pypardiso

    def solve(A: sp.csr_matrix, b: np.ndarray) -> np.ndarray:
        return pypardiso.spsolve(A, b)

    return solve


def available() -> list[str]:
    names = ["scipy"]
    try:
        import pypardiso  # noqa: F401

        names.append("pardiso")
    except ImportError:
        pass
    return names


def make_linear_solver(name: str | None = None) -> tuple[str, LinearSolver]:
    """("scipy" | "pardiso", solve). ``name`` None or "auto": $FRDE_LINEAR_SOLVER, else the fastest
    available. Asking for "pardiso" without pypardiso installed is a ValueError."""
    name = name or os.environ.get("FRDE_LINEAR_SOLVER", "auto")
    if name == "auto":
        name = "pardiso" if "pardiso" in available() else "scipy"
    if name == "scipy":
        return name, _scipy
    if name == "pardiso":
        if "pardiso" not in available():
            raise ValueError("linear solver 'pardiso' needs pypardiso: pip install 'frde[fast]'")
        return name, _pardiso()
    raise ValueError(f"linear solver must be 'auto', 'scipy' or 'pardiso', got {name!r}")
