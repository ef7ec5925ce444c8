"""Viscoelastic cost benchmark (not a test): the B3a bilayer (free tip, 4 kV, no fibres, the
default mesh) elastic, and with three Maxwell branches in both layers over 100 s (a 1 s
ramp, then held; 30 reports spaced logarithmically), with the default (exponential, second
order) branch update at its default ``time_rtol`` and a loose one, and with the issue's
first-order Shutov update at its default. Each run in its own process (wall and CPU time of
the solve, work counts, the tip deflection).

    python benchmarks/visco_speed.py [--runs elastic,elastic30,visco,visco_loose,visco_shutov]

Branches: the relaxation times of the vhb4910 preset (0.6074, 6.56, 61.25 s) with moduli
of the order of the silicone's network (0.05, 0.05, 0.02 MPa).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BRANCHES = [
    {"mu_MPa": 0.05, "tau_s": 0.6074},
    {"mu_MPa": 0.05, "tau_s": 6.56},
    {"mu_MPa": 0.02, "tau_s": 61.25},
]


def case(kind: str) -> dict:
    c: dict = {"problem": "bilayer", "loading": {"voltage_V": 4000.0}}
    if kind == "elastic30":
        c["loading"]["increments"] = 30
    if kind.startswith("visco"):
        c["active"] = {"branches": BRANCHES}
        c["passive"] = {"branches": BRANCHES}
        c["loading"].update(ramp_s=1.0, hold_s=99.0, increments=30, report_spacing="log")
        if kind == "visco_loose":
            c["solver"] = {"time_rtol": 1e-2}
        if kind == "visco_shutov":
            for m in ("active", "passive"):
                c[m]["branch_update"] = "shutov"
    return c


def run_one(kind: str) -> dict:
    import time

    from frde.solver.run import solve_case

    t, cpu = time.perf_counter(), time.process_time()
    res = solve_case(case(kind))
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    last = res["steps"][-1]
    return {
        "run": kind,
        "status": res["status"],
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "steps": len(res["steps"]),
        "work": res["provenance"]["work"],
        "tip_uz_mm": last["tip_uz_mm"],
        "time_s": last.get("time_s"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="elastic,elastic30,visco,visco_loose,visco_shutov")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(run_one(args.one)))
        return
    for kind in args.runs.split(","):
        out = subprocess.run(
            [sys.executable, __file__, "--one", kind],
            cwd=REPO, capture_output=True, text=True, check=True,
        )  # fmt: skip
        print(out.stdout.strip().splitlines()[-1], flush=True)


if __name__ == "__main__":
    main()
