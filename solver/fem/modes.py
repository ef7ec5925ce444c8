"""Natural frequencies and mode shapes about a converged state of one stage.

The generalized eigenproblem K x = omega^2 M x on the stage's reduced unknowns (prescribed
dofs removed, ties kept as one unknown), K the consistent tangent at the converged state
(prestress, field and fibres included), M the consistent mass (``solver.fem.mass``). Potential
unknowns carry no mass: the shift-invert operator (K - sigma M)^-1 M of ARPACK (SciPy's
``eigsh``, mode 3) needs M only positive semi-definite, and its iterates satisfy the
potential rows of K x = omega^2 M x exactly (the potentials condensed implicitly).

At shift 0 the factorization of K - 0 M is the tangent's: when the stepper hands over the
Newton's own factorization at the converged state with its inertia (``Report.tangent``: the
adaptive stepper with PARDISO), the eigen solve reuses it and costs only ARPACK's
back-substitutions; otherwise this solver assembles K and factorizes it with its own handle.

omega^2 in s^-2 (K in N/mm, M in t); a frequency f = sign(omega^2) sqrt(|omega^2|) / (2 pi)
Hz, negative where omega^2 < 0 (an unstable state: past a loss of stability).
"""

from __future__ import annotations

import contextlib
import functools
import time
from dataclasses import dataclass

import numpy as np
from frde.solver.fem.linear import make_linear_solver

EXTRA_MODES = 2
"""Eigenpairs computed beyond the count asked (the lowest ``count`` of them are kept)."""

REUSE_NEWTON_FACTORIZATION = True
"""Shift 0: use the Newton's factorization of the tangent at the report's state when the
stepper hands it over (``Report.tangent``); False: always assemble and factorize anew (the
benchmark's reference)."""

ZERO_RELATIVE = 1e-4
"""A frequency below this fraction of the largest one found counts as zero (a rigid-body or
a critical mode: the state has lost, or is losing, its stability)."""


@dataclass
class Modes:
    """The modes of one state, in ascending frequency."""

    frequencies_Hz: np.ndarray  # (count,)
    eigenvalues_per_s2: np.ndarray  # (count,) omega^2
    shapes: np.ndarray  # (count, n_nodes, 3) displacement shapes, max |u| = 1 (dimensionless)
    seconds: float  # wall time of this eigen solve (assembly, factorization, ARPACK)
    unstable: int | None = None  # omega^2 < 0 in all (Sturm count); None: not known

    @property
    def note(self) -> str:
        """'' for a stable state, else what the lowest frequency says about stability."""
        f = self.frequencies_Hz
        top = float(np.abs(f).max(initial=0.0))
        if self.unstable:
            return (
                f"unstable: {self.unstable} mode(s) with omega^2 < 0 (negative frequencies; "
                "the tangent's Sturm count)"
            )
        if len(f) and f[0] < -ZERO_RELATIVE * top:
            return "frequency_1_Hz < 0 (omega^2 < 0): the state is unstable"
        if len(f) and abs(f[0]) <= ZERO_RELATIVE * top:
            n = int((np.abs(f) <= ZERO_RELATIVE * top).sum())
            return (
                f"{n} zero frequenc{'y' if n == 1 else 'ies'}: a rigid-body motion or a loss "
                "of stability (a limit point, or a membrane losing tension)"
            )
        return ""


class ModeSolver:
    """Modes about converged reports: ``count`` frequencies nearest ``shift_Hz`` (0: the
    lowest). ``element_mass``: one (ne, n_edof, n_edof) mass array per cell block (t)."""

    def __init__(
        self, assembler, element_mass, count: int, shift_Hz: float = 0.0, linear_solver=None
    ):
        self.assembler, self.Me = assembler, element_mass
        self.count, self.shift_Hz = count, shift_Hz
        self.lin_name = linear_solver
        self._factor = None
        self._mass = None  # (pattern, reduced M) of the stage last asked
        self.reuse = REUSE_NEWTON_FACTORIZATION
        self.reused = 0  # eigen solves that reused it

    def _factory(self):
        """factor(A) -> (solve, the number of negative eigenvalues of A or None): SuperLU in
        its symmetric mode, or PARDISO's symmetric-indefinite LDL^T (its iparm(23))."""
        if self._factor is None:  # a handle of its own: the Newton solver's stays untouched
            # K - sigma M is indefinite for sigma > 0 and under the potential formulation
            name, factor = make_linear_solver(self.lin_name, indefinite=True)
            if name == "scipy":
                self._factor = symmetric_lu
            else:
                self._factor = lambda A: _pardiso_inertia(factor, A)
        return self._factor

    def reduced_mass(self, system):
        """The stage's reduced mass matrix (CSR, t), kept while the stage lasts."""
        if self._mass is None or self._mass[0] is not system.pattern:
            self._mass = (system.pattern, system.pattern.matrix(self.Me).tocsr())
        return self._mass[1]

    def solve(self, report) -> Modes:
        """The modes of a converged ``Report`` (it carries its ``StageSystem``)."""
        import scipy.sparse.linalg as spla  # (with scipy.linalg: ~0.1 s, only with modes)

        t0 = time.perf_counter()
        system = report.system
        M = self.reduced_mass(system)
        n = M.shape[0]
        n_mass = int((M.diagonal() > 0).sum())
        # a few more than asked: past a loss of stability, the negative omega^2 may be
        # farther from the shift than small positive ones, and the lowest are reported
        k = min(self.count + EXTRA_MODES, n_mass - 1, n - 1)
        if k < 1:
            raise ValueError("modes: the stage has no free unknown that carries mass")
        sigma = (2.0 * np.pi * self.shift_Hz) ** 2
        reuse = getattr(report, "tangent", None)
        if self.reuse and sigma == 0.0 and reuse is not None and reuse[1] is not None:
            # the Newton's own factorization of the tangent at this state, and its inertia:
            # K - 0 M needs no assembly and no factorization of its own
            (lu, negative), K = reuse, None
            self.reused += 1
        else:
            lu, negative, K, sigma = self._factorize(report, M, sigma)
        # Sylvester and Haynsworth: the negative pivots of K - sigma M, less the massless
        # (potential) unknowns' block (negative definite), count the omega^2 below sigma
        unstable = None
        if negative is not None and sigma <= 0.0:
            unstable = negative - (n - n_mass)
        op = spla.LinearOperator((n, n), matvec=lu, dtype=float)
        if K is None:  # ARPACK's shift-invert mode multiplies by OPinv and M only, never K
            K = spla.LinearOperator((n, n), matvec=_not_needed, dtype=float)
        v0 = np.random.default_rng(0).standard_normal(n)  # reproducible
        with _one_blas_thread():
            w, X = spla.eigsh(K, k=k, M=M, sigma=sigma, which="LM", OPinv=op, v0=v0, tol=1e-10)
        if unstable is not None:  # a zero omega^2 (a rigid-body mode) may pivot either way
            f_all = np.sqrt(np.abs(w)) / (2.0 * np.pi)
            zero = (w < 0) & (f_all <= ZERO_RELATIVE * f_all.max(initial=0.0))
            unstable = max(unstable - int(zero.sum()), 0)
        # the lowest ``count`` (shift 0), else the ``count`` nearest the shift, ascending
        keep = np.argsort(w if self.shift_Hz == 0 else np.abs(w - sigma))[: self.count]
        order = keep[np.argsort(w[keep])]
        w, X = w[order], X[:, order]
        f = np.sign(w) * np.sqrt(np.abs(w)) / (2.0 * np.pi)
        shapes = np.array([self._shape(system, X[:, j]) for j in range(len(w))])
        return Modes(f, w, shapes, time.perf_counter() - t0, unstable)

    def _factorize(self, report, M, sigma: float):
        """Assemble the tangent at the report's state and factorize K - sigma M with this
        solver's own handle: (solve, negative eigenvalues or None, K, the shift used)."""
        system = report.system
        state = report.state if report.state is not None else report.u.ravel()
        _, _, Ke = self.assembler.assemble(state, report.field_scale, tangent=True, forces=False)
        K = system.pattern.matrix(Ke).tocsr()
        factor = self._factory()
        try:
            lu, negative = factor(K - sigma * M)
        except RuntimeError:  # exactly singular at the shift (e.g. a free body at sigma = 0)
            scale = float(np.abs(K.diagonal()).mean() / M.diagonal()[M.diagonal() > 0].mean())
            sigma -= 1e-10 * scale
            lu, negative = factor(K - sigma * M)
        return lu, negative, K, sigma

    def _shape(self, system, x) -> np.ndarray:
        """The displacement part of a reduced eigenvector, normalized: max |u| = 1, its
        largest component positive. (n_nodes, 3)."""
        n = self.assembler.mesh.n_nodes
        u = system.dm.expand(x)[: 3 * n].reshape(n, 3)
        flat = u.ravel()
        big = int(np.argmax(np.abs(flat)))
        return u / flat[big] if flat[big] != 0 else u


@functools.cache
def _scipy_openblas():
    """The OpenBLAS that SciPy's wheel bundles (ARPACK's BLAS), loaded already; None
    elsewhere (another BLAS, a source build)."""
    import ctypes
    import glob
    import os

    import scipy

    libs = os.path.join(os.path.dirname(os.path.dirname(scipy.__file__)), "scipy.libs")
    for path in glob.glob(os.path.join(libs, "libscipy_openblas*.so*")):  # one folder
        try:
            fn = ctypes.CDLL(path).openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_int]
        return fn
    return None


@contextlib.contextmanager
def _one_blas_thread():
    """ARPACK's BLAS on one thread while it runs: its vectors are (n, ~20), far too small for
    threads, and on a busy 2-core machine OpenBLAS's waiting threads made B3a's eigen solves
    2.3x slower (dseupd 130 ms a call). Best effort: nothing where that library is not found."""
    fn = _scipy_openblas()
    previous = fn(1) if fn is not None else None
    try:
        yield
    finally:
        if fn is not None:
            fn(previous)


def _not_needed(x):
    raise AssertionError("eigsh's shift-invert mode does not multiply by K")


def symmetric_lu(A):
    """SuperLU of a symmetric matrix with diagonal pivots on a symmetric ordering (an LDL^T
    in effect): (solve, the number of negative pivots = of negative eigenvalues), the count
    None if SuperLU pivoted off the diagonal after all."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    lu = spla.splu(
        sp.csc_matrix(A),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    negative = None
    if np.array_equal(lu.perm_r, lu.perm_c):
        negative = int((lu.U.diagonal() < 0).sum())
    return lu.solve, negative


def _pardiso_inertia(factor, A):
    """PARDISO (``solver.fem.linear``'s symmetric-indefinite handle) on the upper triangle:
    (solve, negative eigenvalues from iparm(23), None for another matrix type)."""
    import scipy.sparse as sp

    solve = factor(sp.triu(A, format="csr"))
    if getattr(factor, "mtype", 0) != -2:
        return solve, None
    return solve, factor.negative_eigenvalues()
