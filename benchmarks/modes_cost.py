"""What ``[modes] count = 6`` adds to a solve (not a test): B3a (the free bilayer without
fibres, 4 kV in 4 reports, default mesh) solved without modes, with the modes at every report
reusing the Newton's factorization of the converged tangent (the default, PARDISO), and with
the modes assembling and factorizing their own K (the reference). Prints the median over
``--repeat`` in-process solves of the solve's wall time and of the eigen solves' share
(``provenance.timings_s.modes_s``), the user CPU time, and the largest relative difference
of any frequency between the two modes runs.

    python benchmarks/modes_cost.py [--repeat 5] [--count 6]

The machine's load average is printed with the numbers (timings on a shared machine vary).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time


def _solve(case: dict) -> tuple[dict, float, float]:
    from frde.solver.run import solve_case

    t, c = time.perf_counter(), time.process_time()
    r = solve_case(case)
    return r, time.perf_counter() - t, time.process_time() - c


def main() -> None:
    import frde.solver.fem.modes as fem_modes

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--count", type=int, default=6)
    args = ap.parse_args()
    base = {"problem": "bilayer", "loading": {"voltage_V": 4000.0, "increments": 4}}
    runs = {
        "no modes": (base, True),
        "modes, reusing the Newton factorization": ({**base, "modes": {"count": args.count}}, True),
        "modes, own assembly + factorization": ({**base, "modes": {"count": args.count}}, False),
    }
    _solve(base)  # warm: imports, first MKL handle
    freqs = {}
    print(f"load average {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores")
    print(f"{'run':>42} {'wall s':>8} {'user s':>8} {'modes s':>8} {'tangents':>9} {'its':>5}")
    for name, (case, reuse) in runs.items():
        fem_modes.REUSE_NEWTON_FACTORIZATION = reuse
        walls, cpus, modes = [], [], []
        for _ in range(args.repeat):
            r, wall, cpu = _solve(case)
            assert r["status"] == "completed", r["message"]
            walls.append(wall)
            cpus.append(cpu)
            modes.append(r["provenance"]["timings_s"].get("modes_s", 0.0))
        prov = r["provenance"]
        print(
            f"{name:>42} {statistics.median(walls):8.3f} {statistics.median(cpus):8.3f} "
            f"{statistics.median(modes):8.3f} {prov['work']['tangent_assemblies']:9d} "
            f"{prov['newton_iterations']:5d}"
        )
        keys = [f"frequency_{j + 1}_Hz" for j in range(args.count)]
        freqs[reuse] = [[s[k] for k in keys] for s in r["steps"]] if "modes" in case else None
    fem_modes.REUSE_NEWTON_FACTORIZATION = True
    a, b = freqs[True], freqs[False]
    diff = max(abs(x - y) / abs(y) for sa, sb in zip(a, b, strict=True)
               for x, y in zip(sa, sb, strict=True))  # fmt: skip
    print(f"lowest frequencies at 4 kV: {', '.join(f'{f:.4f}' for f in a[-1])} Hz")
    print(f"largest relative difference of a frequency, reused vs own factorization: {diff:.1e}")


if __name__ == "__main__":
    main()
