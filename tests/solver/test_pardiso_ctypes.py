"""frde's own ctypes call of MKL PARDISO (solver.fem.linear): the handles' memory in MKL, the
right-hand sides and the index range it takes, against SciPy's solve and MKL's own counters."""

import ctypes
import gc

import numpy as np
import pytest
import scipy.sparse as sp

pytest.importorskip("pypardiso")
linear = pytest.importorskip("frde.solver.fem.linear")
if "pardiso" not in linear.available():
    pytest.skip("MKL does not load here", allow_module_level=True)


def _laplacian(m: int) -> sp.csr_matrix:
    """The 7-point finite-difference Laplacian on an m^3 grid: SPD, (m^3, m^3)."""
    T = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))
    eye = sp.eye(m)
    return (
        sp.kron(sp.kron(T, eye), eye)
        + sp.kron(sp.kron(eye, T), eye)
        + sp.kron(eye, sp.kron(eye, T))
    ).tocsr()


def _mkl_bytes() -> int:
    """Bytes MKL's memory manager holds now (MKL_Mem_Stat), PARDISO's factors among them."""
    fn = linear._libmkl().MKL_Mem_Stat
    fn.restype, fn.argtypes = ctypes.c_int64, [ctypes.POINTER(ctypes.c_int)]
    return int(fn(ctypes.byref(ctypes.c_int(0))))


def test_dropped_pardiso_solvers_release_their_factors():
    """A solver per solve (a study's cases in one worker process): each one dropped gives its
    factor back to MKL, so MKL's memory does not grow with the number of solves."""
    A = _laplacian(8)
    U = sp.triu(A, format="csr")
    b = np.ones(A.shape[0])

    def one_solve():
        _, factor = linear.make_linear_solver("pardiso")
        factor(U.copy())(b)

    one_solve()
    gc.collect()
    before = _mkl_bytes()
    for _ in range(4):
        one_solve()
    gc.collect()
    assert _mkl_bytes() <= before


def test_more_entries_than_int32_takes_is_a_clear_error_not_a_wrap():
    """A matrix past 2^31 - 2 entries (SciPy's int64 row starts) is refused with a message,
    not cast to int32, which wraps 2^32 + 2 to 2 and let PARDISO solve another matrix."""
    big = linear.Csr(np.ones(2), np.array([0, 1]), np.array([0, 1, 2**32 + 2]), (2, 2))
    _, factor = linear.make_linear_solver("pardiso")
    with pytest.raises(ValueError, match="int32 indices"):
        factor(big)
    with pytest.raises(ValueError, match="int32 indices"):
        linear.index32(np.array([0, linear.INDEX32_MAX + 1]))
    ok = linear.index32(np.array([0, linear.INDEX32_MAX]))
    assert ok.dtype == np.int32 and ok[-1] == 2**31 - 2


@pytest.mark.parametrize("indefinite", [False, True])
def test_several_right_hand_sides_match_scipy(indefinite):
    """solve(B) of an (n, 2) B (as SuperLU's solve takes it) solves each column, against
    SciPy's spsolve, for the Cholesky and the LDL^T handle; a 1-D b as before."""
    import scipy.sparse.linalg as spla

    A = _laplacian(6)
    n = A.shape[0]
    if indefinite:  # two negative eigenvalues
        A = (A - sp.diags(np.r_[10.0, 10.0, np.zeros(n - 2)])).tocsr()
    rng = np.random.default_rng(7)
    B = rng.standard_normal((n, 2))
    X = spla.spsolve(A.tocsc(), B)
    _, factor = linear.make_linear_solver("pardiso", indefinite=indefinite)
    solve = factor(sp.triu(A, format="csr"))
    got = solve(B)
    assert got.shape == (n, 2)
    for k in range(2):
        assert np.linalg.norm(got[:, k] - X[:, k]) <= 1e-10 * np.linalg.norm(X[:, k])
        x1 = solve(B[:, k])
        assert x1.shape == (n,)
        assert np.linalg.norm(x1 - X[:, k]) <= 1e-10 * np.linalg.norm(X[:, k])
    with pytest.raises(ValueError):
        solve(np.ones((n + 1, 2)))


def test_a_pardiso_error_says_what_failed():
    """PARDISO's error number comes with its meaning and the phase: a Cholesky handle forced
    onto an indefinite matrix fails in the factorization with -4, a zero pivot."""
    A = (_laplacian(4) - 20.0 * sp.eye(64)).tocsr()  # negative definite
    U = sp.triu(A, format="csr")
    handle = linear._PardisoSymmetric()  # the type's own fallback is skipped below
    handle._one_based = (U.indptr + np.int32(1), U.indices + np.int32(1))
    handle._call(11, U, np.zeros((64, 1)))
    with pytest.raises(linear.PardisoError) as info:
        handle._call(22, U, np.zeros((64, 1)))
    assert info.value.code == -4 and info.value.phase == 22
    assert str(info.value) == (
        "MKL PARDISO failed in its factorization with error -4: zero pivot (under Cholesky: "
        "the matrix is not positive definite)"
    )
    assert "not enough memory" in str(linear.PardisoError(-2))
    x = handle(U)(np.ones(64))  # and the fallback to LDL^T still takes it
    assert handle.mtype == -2
    import scipy.sparse.linalg as spla

    ref = spla.spsolve(A.tocsc(), np.ones(64))
    assert np.linalg.norm(x - ref) <= 1e-10 * np.linalg.norm(ref)


def test_strided_entries_are_read_as_the_matrix_not_as_memory():
    """A Csr or SciPy matrix whose entries are a strided view (every other element of a
    larger array) is solved as that matrix, against spsolve: PARDISO is handed contiguous
    entries, not the view's first address (from which it read the gaps as entries)."""
    import scipy.sparse.linalg as spla

    A = _laplacian(3) + sp.diags(np.linspace(0.0, 1.0, 27))
    U = sp.triu(A, format="csr")
    wide = np.zeros((len(U.data), 2))
    wide[:, 0] = U.data
    strided = wide[:, 0]  # stride 16 bytes
    assert not strided.flags.c_contiguous
    b = np.arange(1.0, 28.0)
    ref = spla.spsolve(A.tocsc(), b)
    for M in (
        linear.Csr(strided, U.indices, U.indptr, U.shape),
        sp.csr_matrix((strided, U.indices, U.indptr), shape=U.shape),
    ):
        _, factor = linear.make_linear_solver("pardiso")
        x = factor(M)(b)
        assert np.linalg.norm(x - ref) <= 1e-10 * np.linalg.norm(ref)


def test_mkl_interface_layer_ilp64_in_the_environment_is_overridden():
    """MKL_INTERFACE_LAYER=ILP64 (set for another program's MKL) does not reach frde's call,
    which passes 32-bit integers: the solve in such a process matches spsolve (it failed
    with error -2, the int32 arrays read as int64)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import numpy as np, scipy.sparse as sp, scipy.sparse.linalg as spla\n"
        "from frde.solver.fem.linear import make_linear_solver\n"
        "A = (sp.diags([-1.0, 2.5, -1.0], [-1, 0, 1], shape=(50, 50))).tocsr()\n"
        "b = np.arange(50.0)\n"
        "_, factor = make_linear_solver('pardiso')\n"
        "x = factor(sp.triu(A, format='csr'))(b)\n"
        "ref = spla.spsolve(A.tocsc(), b)\n"
        "print(np.linalg.norm(x - ref) / np.linalg.norm(ref))\n"
    )
    env = dict(os.environ, MKL_INTERFACE_LAYER="ILP64")
    root = Path(__file__).resolve().parents[2]
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(root), env.get("PYTHONPATH")]))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert float(out.stdout.split()[-1]) <= 1e-10


def test_a_failed_analysis_is_not_taken_for_done():
    """A pattern whose symbolic analysis (phase 11) failed is analysed again for its next
    matrix, not factorized on the failed analysis (the pattern was recorded before phase 11
    ran: the retry failed in phase 22 instead), and the solver still takes a good matrix
    afterwards (MKL refused every later matrix, good ones too, on the handle that failed)."""
    bad = sp.csr_matrix(  # upper triangle without row 0's diagonal: PARDISO refuses it
        (np.array([1.0, 2.0]), np.array([1, 1]), np.array([0, 1, 2])), shape=(2, 2)
    )
    _, factor = linear.make_linear_solver("pardiso")
    for _ in range(2):
        with pytest.raises(linear.PardisoError) as info:
            factor(bad.copy())
        assert info.value.phase == 11
    with pytest.raises(ValueError, match="int32 indices"):  # refused before phase 11
        factor(linear.Csr(np.ones(2), np.array([0, 1]), np.array([0, 1, 2**32 + 2]), (2, 2)))
    good = sp.csr_matrix(np.array([[4.0, 1.0], [0.0, 3.0]]))  # upper of [[4, 1], [1, 3]]
    x = factor(good)(np.array([1.0, 2.0]))
    assert np.linalg.norm(x - np.array([1.0, 7.0]) / 11.0) <= 1e-12


def test_a_solve_whose_handle_lost_its_factorization_raises_not_crashes():
    """A solve made before a later matrix failed to factorize (its handle released and
    replaced) raises a clear error, not a TypeError of the missing arrays; and PARDISO's
    phase 33 on a handle without a factorization, which it would reach with them, is a
    segfault. Run in a child process, so that a crash fails only this test."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import numpy as np, scipy.sparse as sp\n"
        "from frde.solver.fem.linear import PardisoError, make_linear_solver\n"
        "_, factor = make_linear_solver('pardiso')\n"
        "solve = factor(sp.csr_matrix(np.array([[4.0, 1.0], [0.0, 3.0]])))\n"
        "bad = sp.csr_matrix((np.array([1.0, 2.0]), np.array([1, 1]), np.array([0, 1, 2])),"
        " shape=(2, 2))\n"
        "try:\n"
        "    factor(bad)\n"
        "except PardisoError:\n"
        "    pass\n"
        "try:\n"
        "    solve(np.ones(2))\n"
        "except RuntimeError as exc:\n"
        "    print('raised:', exc)\n"
    )
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(root), env.get("PYTHONPATH")]))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, f"exit {out.returncode}: {out.stderr[-2000:]}"
    assert "raised: PARDISO solve on a handle without a factorization" in out.stdout
