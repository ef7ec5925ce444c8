"""PARDISO settings on a real tangent (not a test): symbolic analysis, numerical
factorization and one solve, single-threaded, for the tangent of a paper case on its default
mesh (default: the blocked tip at 0 deg, 44.7k DOFs), at the flat state with half the field.

    python benchmarks/pardiso_settings.py [ANGLE_DEG] [free|blocked]

Rows: frde 0.2's LDL^T (mtype -2, MKL's defaults), Cholesky (mtype 2) with MKL's defaults,
and the handle ``solver.fem.linear`` makes now (Cholesky, no iterative refinement unless
pivots were perturbed). Times are the best of 3; the last column is the relative residual
of the solve.
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402


def main() -> None:
    import pypardiso
    from frde.solver.fem.assembly import Assembler, SparsePattern
    from frde.solver.fem.constraints import DofMap
    from frde.solver.fem.linear import _PardisoSymmetric
    from frde.solver.problems import bilayer
    from frde.solver.run import resolve_case

    angle = float(sys.argv[1]) if len(sys.argv) > 1 else 0.0
    tip = sys.argv[2] if len(sys.argv) > 2 else "blocked"
    case = resolve_case({"active": {"fiber_angle_deg": angle}, "loading": {"tip": tip}})
    setup = bilayer.build(case)
    asm = Assembler(setup.mesh, setup.regions, quad_order=setup.quad_order)
    stage = setup.stages[0]
    dm = DofMap.build(asm.ndof, stage.dirichlet, stage.ties, stage.forces)
    _, _, Ke = asm.assemble(np.zeros((setup.mesh.n_nodes, 3)), stage.field_scale(0.5))
    U = SparsePattern(asm.edof, dm.red, dm.n_red).matrix(Ke, True)
    U.sort_indices()
    A = U + U.T - sp.diags(U.diagonal())
    b = np.random.default_rng(0).random((U.shape[0], 1))
    print(f"{tip} tip, fibres {angle:g} deg: {U.shape[0]} unknowns, {U.nnz} entries (upper)")
    print("| handle | analysis s | factorization s | solve s | refinement steps | residual |")
    print("|---|---|---|---|---|---|")
    frde = _PardisoSymmetric()
    handles = {
        "LDL^T (mtype -2), MKL defaults (frde 0.2)": pypardiso.PyPardisoSolver(mtype=-2),
        "Cholesky (mtype 2), MKL defaults": pypardiso.PyPardisoSolver(mtype=2),
        "Cholesky, frde's settings (solver.fem.linear)": frde._new_solver(),
    }
    zero = np.zeros((U.shape[0], 1))
    ia, ja = U.indptr.astype(np.int32) + 1, U.indices.astype(np.int32) + 1
    for name, s in handles.items():
        times = {}
        for phase in (11, 22, 33):
            best = np.inf
            for _ in range(1 if phase == 11 else 3):
                rhs = b if phase == 33 else zero
                t0 = time.perf_counter()
                if isinstance(s, pypardiso.PyPardisoSolver):
                    s.set_phase(phase)
                    x = s._call_pardiso(U, rhs)
                else:  # frde's own ctypes handle (solver.fem.linear._PardisoHandle)
                    x = s.call(phase, U.shape[0], U.data, ia, ja, rhs)
                best = min(best, time.perf_counter() - t0)
            times[phase] = best
        res = np.linalg.norm(A @ x - b) / np.linalg.norm(b)
        print(
            f"| {name} | {times[11]:.3f} | {times[22]:.3f} | {times[33]:.4f} | "
            f"{s.iparm[6]} | {res:.1e} |"
        )


if __name__ == "__main__":
    main()
