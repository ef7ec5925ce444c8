"""PARDISO's fill-reducing ordering on real tangents (not a test): METIS nested dissection
(iparm(2) = 2) against minimum degree (iparm(2) = 0), single-threaded, for the tangent at
the flat state with half the field of bilayer strips of several sizes, the blocked bilayer
and the examples' finger and three-layer stack. Prints per case the unknowns and, per
ordering, the first analysis with its factorization, the best of 5 refactorizations and of
10 solves (ms), and the factor's entries (PARDISO's iparm(18)). frde orders by METIS
(``solver.fem.linear``); docs/performance.md says why minimum degree is not used below some
size although it has less fill on strips.

    python benchmarks/pardiso_ordering.py [--quick]     # --quick: without the 43k blocked case
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES: dict[str, dict | str] = {
    "B3a bilayer 30x4x1": {"loading": {"voltage_V": 4000.0, "increments": 4}},
    "bilayer 30x4x2": {"mesh": {"elements_length": 30, "elements_width": 4,
                                "elements_per_layer": 2}},
    "example gripper finger": "examples/gripper-finger/finger.toml",
    "bilayer 60x8x1": {"mesh": {"elements_length": 60, "elements_width": 8,
                                "elements_per_layer": 1}},
    "example three-layer stack": "examples/three-layer-stack/stack.toml",
    "bilayer 90x12x1": {"mesh": {"elements_length": 90, "elements_width": 12,
                                 "elements_per_layer": 1}},
    "bilayer 0 deg blocked": {"active": {"fiber_angle_deg": 0.0}, "loading": {"tip": "blocked"}},
}  # fmt: skip


def _best(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    from frde.solver.case import load_case
    from frde.solver.fem.linear import _PardisoSymmetric
    from frde.solver.fem.stage import NewtonOptions
    from frde.solver.fem.system import SolveContext, StageSystem
    from frde.solver.problems.registry import problem_of
    from frde.solver.run import resolve_case

    names = [n for n in CASES if not ("--quick" in sys.argv and "blocked" in n)]
    print("| case | unknowns | ordering | analysis + factorization ms | factorization ms "
          "| solve ms | factor entries |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name in names:
        spec = CASES[name]
        case = resolve_case(load_case(ROOT / spec) if isinstance(spec, str) else spec)
        setup = problem_of(case).build(case)
        asm = setup.assembler()
        stage = setup.stages[0]
        system = StageSystem(SolveContext(asm, NewtonOptions()), stage)
        _, _, Ke = asm.assemble(np.zeros(asm.ndof), stage.field_scale(0.5), forces=False)
        U = system.pattern.csr(Ke, True)
        b = np.ones(U.shape[0])
        for label, order in (("METIS", 2), ("minimum degree", 0)):
            f = _PardisoSymmetric(asm.potential)
            f.solver.iparm[1] = order  # before the first analysis
            f.solver.iparm[17] = -1  # report the factor's entries
            t0 = time.perf_counter()
            solve = f(U)
            first = time.perf_counter() - t0
            fact = _best(lambda f=f, U=U: f(U), 5)
            sol = _best(lambda solve=solve, b=b: solve(b), 10)
            print(f"| {name} | {U.shape[0]} | {label} | {1e3 * first:.1f} | {1e3 * fact:.2f} | "
                  f"{1e3 * sol:.2f} | {int(f.solver.iparm[17])} |", flush=True)  # fmt: skip
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
