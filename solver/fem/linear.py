"""Sparse solvers of the tangent: direct (SciPy's SuperLU by default, MKL PARDISO when
pypardiso and MKL are installed) and iterative (preconditioned conjugate gradients with PyAMG's
smoothed aggregation, for cases too large to factorize).

A solver is a factory ``factor(A) -> solve(b)`` so that one factorization (or one multigrid
hierarchy) can serve several right-hand sides (the chord correction in ``newton``). A factory
whose ``takes_upper_triangle`` is True (PARDISO) is given only the upper triangle of the
symmetric matrix; one with ``near_null_space`` (the iterative one) is told the rigid-body
modes of each stage's reduced unknowns before its first matrix. ``A`` is a SciPy CSR matrix or
a ``Csr`` (its arrays alone): PARDISO is called through ``ctypes`` on those arrays, so that a
solve with it imports neither SciPy's sparse module nor pypardiso (0.1-0.2 s of start-up).
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
import os
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np


class Csr(NamedTuple):
    """A sparse matrix in compressed-row form, as its arrays: ``data`` (nnz,) float64,
    ``indices`` (nnz,) int32 column of each entry (sorted within a row), ``indptr`` (n + 1,)
    int32 start of each row, ``shape`` (n, n). The attributes of a SciPy CSR matrix of the
    same name mean the same."""

    data: np.ndarray
    indices: np.ndarray
    indptr: np.ndarray
    shape: tuple[int, int]


Factor = Callable[[Any], Callable[[np.ndarray], np.ndarray]]
"""factor(A) -> solve(b); A a ``Csr`` or a SciPy sparse matrix."""


INDEX32_MAX = int(np.iinfo(np.int32).max) - 1
"""The largest index (and entry count) frde's int32 CSR arrays and MKL PARDISO's 32-bit
interface take (its one-based row starts end at nnz + 1): 2^31 - 2."""


def index32(a: np.ndarray, what: str = "entries") -> np.ndarray:
    """The index array ``a`` (CSR row starts or columns) as int32; ValueError where a value
    does not fit (a cast would wrap it silently: another matrix, or a crash in MKL)."""
    a = np.asarray(a)
    if a.size and not 0 <= int(a.min()) <= int(a.max()) <= INDEX32_MAX:
        raise ValueError(
            f"the sparse matrix has {int(a.max())} {what}: frde's CSR arrays (and MKL "
            f"PARDISO's 32-bit interface) take int32 indices, at most {INDEX32_MAX}"
        )
    return a.astype(np.int32, copy=False)


def to_scipy(A):
    """A SciPy CSR matrix of ``A`` (a ``Csr``, or a SciPy sparse matrix: returned as it is)."""
    if isinstance(A, Csr):
        import scipy.sparse as sp

        return sp.csr_matrix((A.data, A.indices, A.indptr), shape=A.shape)
    return A


def _scipy_factor() -> Factor:
    import scipy.sparse.linalg as spla  # (with scipy.linalg: ~0.1 s, only where used)

    def factor(A):
        lu = spla.splu(to_scipy(A).tocsc(), permc_spec="COLAMD")  # faster than MMD_AT_PLUS_A
        return lu.solve

    return factor


SINGLE_THREAD_BELOW_UNKNOWNS = 20_000
"""PARDISO runs on one MKL thread below this many unknowns: on a small system the threads'
start-up and synchronisation outweigh their work (B3a's 2.5k unknowns on 2 cores: the
back-substitution 0.5 ms on one thread against 1.4-2.2 ms on two, the factorization no
slower)."""


def _mkl_rt_path() -> str | None:
    """MKL's runtime library from the ``mkl`` wheel's own file list (None: not found).

    pypardiso otherwise looks for it with ``ctypes.util.find_library`` (a subprocess) and then
    a recursive glob of the whole environment, at its import and again for every solver
    handle: 0.2-0.5 s each, measured here."""
    from importlib import metadata

    try:
        files = metadata.files("mkl") or []
    except metadata.PackageNotFoundError:
        return None
    for f in sorted((f for f in files if "mkl_rt" in f.name), key=lambda f: len(str(f))):
        path = Path(str(f.locate())).resolve()
        if path.is_file():
            return str(path)
    return None


PARDISO_ERRORS = {
    -1: "input inconsistent",
    -2: "not enough memory",
    -3: "reordering problem",
    -4: "zero pivot (under Cholesky: the matrix is not positive definite)",
    -5: "unclassified internal error",
    -6: "reordering failed",
    -7: "diagonal matrix is singular",
    -8: "32-bit integer overflow (the factor is too large for the 32-bit interface)",
    -9: "not enough memory for the out-of-core mode",
    -10: "error opening the out-of-core files",
    -11: "read/write error with the out-of-core files",
    -12: "pardiso_64 called from the 32-bit library",
    -13: "interrupted by mkl_progress",
    -15: "internal error (switch matching off)",
}
"""MKL PARDISO's error numbers and their meaning (MKL's reference for ``pardiso``)."""

_PHASES = {11: "analysis", 22: "factorization", 33: "solve", -1: "release"}


class PardisoError(RuntimeError):
    """MKL PARDISO returned an error (``code``: its error number, e.g. -4 for a zero pivot,
    a matrix that is not positive definite under Cholesky; ``phase``: the phase it failed in,
    None if not known)."""

    def __init__(self, code: int, phase: int | None = None):
        self.code, self.phase = int(code), phase
        what = PARDISO_ERRORS.get(self.code, "unknown error")
        where = "" if phase is None else f" in its {_PHASES.get(phase, f'phase {phase}')}"
        super().__init__(f"MKL PARDISO failed{where} with error {self.code}: {what}")


@functools.cache
def _libmkl() -> ctypes.CDLL:
    """MKL's runtime library with ``pardiso``'s signature set, loaded once per process:
    $PYPARDISO_MKL_RT, else the ``mkl`` wheel's file list, else pypardiso's own search.
    ImportError where pypardiso (frde's marker that PARDISO is wanted) is not installed,
    OSError where MKL does not load."""
    if importlib.util.find_spec("pypardiso") is None:
        raise ImportError("pypardiso is not installed")
    path = os.environ.get("PYPARDISO_MKL_RT") or _mkl_rt_path()
    if path is not None:
        lib = ctypes.CDLL(path)
    else:  # MKL not from its wheel: pypardiso's search (find_library, a glob of the prefix)
        import pypardiso

        lib = pypardiso.PyPardisoSolver().libmkl
    # the 32-bit integer interface (LP64), which the int32 arrays below are for, before any
    # other MKL call: MKL_INTERFACE_LAYER=ILP64 in the environment would otherwise make
    # PARDISO read them as 64-bit integers (an error -2, or worse); this call outranks it
    layer = getattr(lib, "MKL_Set_Interface_Layer", None)  # mkl_rt's choice at run time
    if layer is not None:
        layer.restype, layer.argtypes = ctypes.c_int, [ctypes.c_int]
        if layer(0) != 0:  # MKL_INTERFACE_LP64; another layer was fixed earlier in-process
            raise OSError(
                "MKL runs its ILP64 interface in this process: frde's PARDISO call needs LP64"
            )
    p_i32, p_any = ctypes.POINTER(ctypes.c_int32), ctypes.c_void_p
    lib.pardiso.argtypes = [
        ctypes.POINTER(ctypes.c_int64),  # pt: the handle's 64 internal pointers
        p_i32, p_i32, p_i32, p_i32, p_i32,  # maxfct, mnum, mtype, phase, n
        p_any, p_i32, p_i32, p_i32,  # a, ia, ja, perm
        p_i32, p_i32, p_i32,  # nrhs, iparm, msglvl
        p_any, p_any, p_i32,  # b, x, error
    ]  # fmt: skip
    lib.pardiso.restype = None
    return lib


def _mkl_threads_local(libmkl, n: int) -> int:
    """Set MKL's thread count for the calling thread (0: back to the global setting); returns
    the previous local setting."""
    fn = libmkl.MKL_Set_Num_Threads_Local
    if fn.argtypes is None:  # its signature once (setting it cost ~0.1 ms at every call)
        fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_int]
    return int(fn(n))


def _pardiso(lib, pt, iparm, mtype: int, phase: int, n: int, a, ia, ja, perm, b, x) -> int:
    """One call of MKL's ``pardiso`` on the handle ``pt`` (64,) int64 with ``iparm`` (64,)
    int32: the (n, n) matrix of float64 ``a`` and one-based int32 ``ia``, ``ja``, right-hand
    sides ``b`` and solution ``x`` (n, nrhs) Fortran order (or (n,)); returns MKL's error."""
    i32, p_i32 = ctypes.c_int32, ctypes.POINTER(ctypes.c_int32)
    err = i32(0)
    lib.pardiso(
        pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
        ctypes.byref(i32(1)), ctypes.byref(i32(1)), ctypes.byref(i32(mtype)),
        ctypes.byref(i32(phase)), ctypes.byref(i32(n)),
        a.ctypes.data, ia.ctypes.data_as(p_i32), ja.ctypes.data_as(p_i32),
        perm.ctypes.data_as(p_i32), ctypes.byref(i32(1 if b.ndim == 1 else b.shape[1])),
        iparm.ctypes.data_as(p_i32), ctypes.byref(i32(0)),
        b.ctypes.data, x.ctypes.data, ctypes.byref(err),
    )  # fmt: skip
    return err.value


def _release(lib: ctypes.CDLL, pt: np.ndarray, iparm: np.ndarray, mtype: int) -> None:
    """PARDISO's phase -1 on the handle ``pt`` (64,) int64: all of its memory in MKL released
    (MKL zeroes ``pt``); nothing for a handle never analysed (``pt`` all zero)."""
    if not pt.any():
        return
    one, none = np.ones(1, dtype=np.int32), np.zeros(1)
    err = _pardiso(lib, pt, iparm, mtype, -1, 0, none, one, one, one, none, none)
    if err != 0:
        raise PardisoError(err, -1)


class _PardisoHandle:
    """One MKL PARDISO handle (its ``pt`` and ``iparm``) for real matrices of type ``mtype``
    in CSR (one-based arrays, as pypardiso passed them: its settings and its numbers)."""

    def __init__(self, mtype: int):
        self.lib = _libmkl()
        self.mtype = mtype
        self.pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        self.perm = np.zeros(0, dtype=np.int32)
        # MKL's memory of the handle (its factor: megabytes) is released with the handle, not
        # only by an explicit free(): a solver per solve (a study's cases in one worker) would
        # otherwise keep every factor it ever made; not at exit (the process frees it all)
        self._finalizer = weakref.finalize(self, _release, self.lib, self.pt, self.iparm, mtype)
        self._finalizer.atexit = False

    def call(self, phase: int, n: int, a: np.ndarray, ia: np.ndarray, ja: np.ndarray, b):
        """PARDISO's ``phase`` on the (n, n) matrix of one-based int32 ``ia``, ``ja`` and
        float64 ``a``, right-hand sides ``b`` (n, nrhs) Fortran order; returns x like b."""
        if phase == 33 and not self.pt.any():  # a fresh or released handle: MKL segfaults
            raise RuntimeError(
                "PARDISO solve on a handle without a factorization: the solver's matrix failed "
                "to factorize after this solve was made"
            )
        x = np.zeros_like(b)
        err = _pardiso(self.lib, self.pt, self.iparm, self.mtype, phase, n, a, ia, ja,
                       self.perm, b, x)  # fmt: skip
        if err != 0:
            raise PardisoError(err, phase)
        return x

    def free(self) -> None:
        """Release all of the handle's memory in MKL (phase -1) now; the handle is not to be
        used after it."""
        self._finalizer()


class _PardisoSymmetric:
    """MKL PARDISO on the upper triangle of a real symmetric matrix; it is given only that
    triangle (``takes_upper_triangle``), a ``Csr`` or a SciPy CSR matrix.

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
        self._error = PardisoError
        self.mtype = -2 if indefinite else 2
        self.solver = self._new_solver()
        self.pattern: tuple[np.ndarray, np.ndarray] | None = None  # (indptr, indices) analysed
        self._one_based: tuple[np.ndarray, np.ndarray] | None = None  # their ia, ja
        self.threads: int | None = None  # MKL threads of this handle, fixed at its first analysis

    def _new_solver(self) -> _PardisoHandle:
        """A PARDISO handle for ``self.mtype`` with explicit settings: METIS ordering, no
        iterative refinement unless pivots were perturbed (MKL's default of two refinement
        steps per solve cost 2.4x the back-substitution at 43k DOFs and barely changed the
        residual; Newton recomputes the residual itself), Bunch-Kaufman pivoting and 1e-8
        pivot perturbation for the indefinite type."""
        s = _PardisoHandle(self.mtype)
        s.iparm[0] = 1  # these settings, not all defaults
        s.iparm[1] = 2  # METIS nested dissection
        s.iparm[7] = 0  # refinement only after perturbed pivots (then 2 steps)
        s.iparm[9] = 8  # pivot perturbation 1e-8 (symmetric indefinite)
        s.iparm[11] = 0  # A itself, not its transpose (CSR in)
        s.iparm[20] = 1  # Bunch-Kaufman 1x1 and 2x2 pivots (symmetric indefinite)
        return s

    def _call(self, phase: int, U, b: np.ndarray) -> np.ndarray:
        """One PARDISO phase with this handle's MKL thread count (PARDISO must see the same
        count in every phase of a factorization: a change between them crashes it)."""
        s = self.solver
        n = U.shape[0]
        if self.threads is None:
            self.threads = 1 if n < SINGLE_THREAD_BELOW_UNKNOWNS else 0
        ia, ja = self._one_based or (None, None)  # (None: not analysed, so no solve)
        if not self.threads:
            return s.call(phase, n, U.data, ia, ja, b)
        previous = _mkl_threads_local(s.lib, self.threads)
        try:
            return s.call(phase, n, U.data, ia, ja, b)
        finally:
            _mkl_threads_local(s.lib, previous)

    @staticmethod
    def _checked(U):
        """U's (indptr, indices, data) for PARDISO: square, float64, sorted columns (a SciPy
        matrix is sorted in place), no empty row (PARDISO would crash on it: the matrix is
        singular), contiguous entries (PARDISO reads them as they lie in memory: a strided
        view's are copied, U with them)."""
        if U.shape[0] != U.shape[1]:
            raise ValueError(f"the matrix must be square, not of shape {U.shape}")
        if not U.data.flags.c_contiguous:
            U = U._replace(data=np.ascontiguousarray(U.data)) if isinstance(U, Csr) else U.copy()
        if hasattr(U, "has_sorted_indices") and not U.has_sorted_indices:
            U.sort_indices()
        if not np.diff(U.indptr).all():
            raise ValueError("the matrix is singular: it has an empty row")
        if U.data.dtype != np.float64:
            raise TypeError(f"PARDISO takes float64 matrices, not {U.data.dtype}")
        return U

    def _renew(self) -> None:
        """This handle's MKL memory released and a fresh handle of ``self.mtype`` in its
        place (analysis, thread count and all: as a new solver)."""
        self.solver.free()
        self.solver = self._new_solver()
        self.pattern = self._one_based = self.threads = None

    def _factorize(self, U) -> None:
        p = self.pattern
        same = p is not None and (
            (p[0] is U.indptr and p[1] is U.indices)
            or (np.array_equal(p[0], U.indptr) and np.array_equal(p[1], U.indices))
        )
        dummy = np.zeros((U.shape[0], 1))
        if not same:
            self.pattern = None  # analysed only once phase 11 has succeeded: a failure (or a
            # refused index range) must not make the next matrix of the pattern skip it
            self._one_based = (
                index32(U.indptr, "entries") + np.int32(1),
                index32(U.indices, "columns") + np.int32(1),
            )
            try:
                self._call(11, U, dummy)
            except PardisoError:  # MKL then refuses every later matrix on this handle (-2,
                self._renew()  # even for a good one): a fresh handle for the next matrix
                raise
            self.pattern = (U.indptr, U.indices)  # (a Csr's arrays are the pattern's own)
            if not isinstance(U, Csr):  # a SciPy matrix's may change with it
                self.pattern = (U.indptr.copy(), U.indices.copy())
        self._call(22, U, dummy)

    def __call__(self, U):
        U = self._checked(U)
        try:
            self._factorize(U)
        except PardisoError as exc:
            if self.mtype != 2 or exc.code != -4:
                raise
            self.mtype = -2  # not positive definite: pivoting LDL^T from now on
            self._renew()
            self._factorize(U)

        def solve(b: np.ndarray) -> np.ndarray:
            """x of U x = b: b (n,) or (n, nrhs), x of b's shape (as SuperLU's solve)."""
            b = np.asarray(b)
            if b.ndim == 1:
                x = self._call(33, U, np.asfortranarray(b.reshape(-1, 1), dtype=np.float64))
                return x[:, 0]
            if b.ndim != 2 or b.shape[0] != U.shape[0]:
                raise ValueError(
                    f"b must be ({U.shape[0]},) or ({U.shape[0]}, nrhs), not {b.shape}"
                )
            return self._call(33, U, np.asfortranarray(b, dtype=np.float64))  # nrhs columns

        return solve

    def negative_eigenvalues(self) -> int:
        """The number of negative eigenvalues of the last matrix factorized: 0 after a
        Cholesky (it exists only for a positive-definite matrix), else the LDL^T's negative
        pivots (Sylvester's inertia; PARDISO's iparm(23))."""
        return 0 if self.mtype == 2 else int(self.solver.iparm[22])


ITERATIVE_ABOVE_UNKNOWNS = 300_000
"""``[solver] linear = "auto"``: the iterative solver from this many reduced unknowns up (the
direct solvers' fill grows past a 16 GB machine somewhere above it for 3D hex20 meshes), the
direct solver below (every shipped case)."""


def rigid_body_modes(points_mm: np.ndarray) -> np.ndarray:
    """The six rigid-body displacement modes of nodes at ``points_mm`` (n, 3): (3 n, 6),
    flat (node, component) rows; translations x, y, z and rotations about x, y, z through the
    centroid, in mm per mm (rotations scaled by the body's size, so all six columns are of
    order one)."""
    X = np.asarray(points_mm, dtype=float)
    X = X - X.mean(axis=0)
    size = float(np.abs(X).max(initial=0.0)) or 1.0
    x, y, z = (X / size).T
    n = len(X)
    B = np.zeros((n, 3, 6))
    B[:, 0, 0] = B[:, 1, 1] = B[:, 2, 2] = 1.0
    B[:, 1, 3], B[:, 2, 3] = -z, y  # about x
    B[:, 0, 4], B[:, 2, 4] = z, -x  # about y
    B[:, 0, 5], B[:, 1, 5] = -y, x  # about z
    return B.reshape(3 * n, 6)


def reduce_modes(modes_full: np.ndarray, red: np.ndarray, n_red: int) -> np.ndarray:
    """Modes (n_full, m) on the reduced unknowns of ``red`` (n_full,) (reduced index, -1 for a
    prescribed dof): a free dof keeps its row, a tie column (several dofs, one unknown) gets
    their mean; (n_red, m)."""
    keep = red >= 0
    out = np.zeros((n_red, modes_full.shape[1]))
    np.add.at(out, red[keep], modes_full[keep])
    count = np.bincount(red[keep], minlength=n_red).astype(float)
    return out / np.maximum(count, 1.0)[:, None]


class LinearSolveError(ArithmeticError):
    """The iterative solver did not reach its tolerance."""


class _AmgCG:
    """Conjugate gradients preconditioned by a smoothed-aggregation multigrid V-cycle (PyAMG),
    the rigid-body modes as its near-null space; GMRES with the same preconditioner when CG
    breaks down (a tangent that is not positive definite: near a limit point).

    ``factor(A)`` builds the hierarchy (the analogue of a factorization: counted as one);
    ``solve(b)`` iterates to ``rtol`` of ||b|| (Newton measures its own residual). A solve
    that misses the tolerance returns NaN, which Newton treats as a singular tangent (the
    increment is cut). ``iterations`` counts the Krylov iterations of every solve,
    ``hierarchies`` the hierarchies built.
    """

    near_null_space = True

    def __init__(self, rtol: float = 1e-8, maxiter: int = 1000):
        import pyamg  # noqa: F401  (a dependency; fail here, not in the first solve)

        self.rtol, self.maxiter = rtol, maxiter
        self.B: np.ndarray | None = None
        self.iterations = 0
        self.hierarchies = 0
        self.solves = 0

    def set_near_null_space(self, B: np.ndarray) -> None:
        """The near-null space (n, m) of the next matrices: the reduced rigid-body modes."""
        self.B = np.ascontiguousarray(B, dtype=float)

    def __call__(self, A):
        import pyamg
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        A = sp.csr_matrix(to_scipy(A))
        n = A.shape[0]
        B = self.B if self.B is not None and len(self.B) == n else np.ones((n, 1))
        # scalar symmetric Gauss-Seidel: as many CG iterations as the 3x3 block smoother on
        # BSR and 40 % cheaper per iteration (measured on a 9k-unknown hex20 block)
        gs = ("gauss_seidel", {"sweep": "symmetric"})
        ml = pyamg.smoothed_aggregation_solver(
            A, B=B, strength=("symmetric", {"theta": 0.0}), max_coarse=500,
            presmoother=gs, postsmoother=gs, improve_candidates=None,
        )  # fmt: skip
        self.hierarchies += 1
        M = ml.aspreconditioner(cycle="V")
        norm_tol = self.rtol

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.asarray(b, dtype=float)
            self.solves += 1
            nb = float(np.linalg.norm(b))
            if nb == 0.0:
                return np.zeros_like(b)
            count = [0]

            def cb(_xk):
                count[0] += 1

            x, info = spla.cg(A, b, rtol=norm_tol, atol=0.0, maxiter=self.maxiter, M=M,
                              callback=cb)  # fmt: skip
            if info != 0 or not np.all(np.isfinite(x)):
                x, info = spla.gmres(A, b, rtol=norm_tol, atol=0.0, restart=60,
                                     maxiter=max(self.maxiter // 60, 1), M=M,
                                     callback=cb, callback_type="pr_norm")  # fmt: skip
            self.iterations += count[0]
            if info != 0 or np.linalg.norm(A @ x - b) > 10 * norm_tol * nb:
                return np.full_like(b, np.nan)
            return x

        return solve


def available() -> list[str]:
    """The direct solvers that load here: "scipy", and "pardiso" when pypardiso is installed and
    MKL loads."""
    names = ["scipy"]
    try:
        _libmkl()
        names.append("pardiso")
    except (ImportError, OSError):
        pass
    return names


LINEAR_KINDS = ("auto", "direct", "iterative")


def choose_kind(kind: str, n_unknowns: int, indefinite: bool) -> str:
    """ "direct" or "iterative" for ``[solver] linear`` = ``kind`` ("auto": iterative from
    ``ITERATIVE_ABOVE_UNKNOWNS`` unknowns up, except for the potential formulation's saddle
    point, which the iterative solver does not take yet). ValueError for an unknown kind or
    "iterative" with the potential formulation."""
    if kind not in LINEAR_KINDS:
        raise ValueError(f"solver.linear must be one of {', '.join(LINEAR_KINDS)}, got {kind!r}")
    if kind == "iterative" and indefinite:
        raise ValueError(
            "solver.linear = 'iterative' does not support electric.model = 'potential' yet "
            "(its saddle-point tangent needs a block preconditioner): use 'direct' or 'auto'"
        )
    if kind == "auto":
        return (
            "iterative" if n_unknowns >= ITERATIVE_ABOVE_UNKNOWNS and not indefinite else "direct"
        )
    return kind


def make_linear_solver(
    name: str | None = None,
    indefinite: bool = False,
    kind: str = "direct",
    n_unknowns: int = 0,
) -> tuple[str, Factor]:
    """(solver name, factor). ``kind`` (``[solver] linear``): "direct", "iterative"
    ("amg-cg") or "auto" (see ``choose_kind``; ``n_unknowns`` decides). Direct: ``name`` None
    or "auto": $FRDE_LINEAR_SOLVER, else the fastest available ("scipy" | "pardiso"). Asking
    for "pardiso" without pypardiso installed is a ValueError. ``indefinite``: every matrix
    will be symmetric indefinite (a saddle point, the potential formulation): PARDISO starts
    with the pivoting LDL^T (SuperLU pivots anyway)."""
    if choose_kind(kind, n_unknowns, indefinite) == "iterative":
        return "amg-cg", _AmgCG()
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
