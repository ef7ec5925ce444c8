"""What the potential model costs: B3a (the free bilayer, no fibres, 4 kV, default mesh)
under the nominal-field model and under the potential model, on the same mesh.

    python benchmarks/potential_speed.py [--runs 3] [--angle DEG] [--tip free|blocked]

Each run is a whole ``frde solve`` process (import, build, solve, write JSON), timed from
outside; the runs alternate between the two models so that a busy machine slows both alike.
Prints each model's wall times, the solver's own wall time (``provenance.wall_s``), Newton
iterations, factorizations and DOFs, and the median ratio potential / nominal.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def case_toml(model: str, angle: float | None, tip: str) -> str:
    active = f"fiber_angle_deg = {angle}\n" if angle is not None else ""
    return (
        f'problem = "bilayer"\n[active]\nmaterial = "cotton-silicone"\n{active}'
        f'[loading]\nvoltage_V = 4000.0\nincrements = 4\ntip = "{tip}"\n'
        f'[electric]\nmodel = "{model}"\n'
    )


def run(folder: Path, model: str, angle: float | None, tip: str) -> dict:
    case = folder / f"{model}.toml"
    case.write_text(case_toml(model, angle, tip))
    out = folder / f"{model}.json"
    t0 = time.perf_counter()
    subprocess.run(["frde", "solve", str(case), "--json", str(out), "--quiet"], check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    wall = time.perf_counter() - t0
    res = json.loads(out.read_text())
    prov = res["provenance"]
    last = res["steps"][-1]
    return {
        "process_s": wall,
        "solver_s": prov["wall_s"],
        "newton_iterations": prov["newton_iterations"],
        "factorizations": prov["work"]["factorizations"],
        "dofs": prov["dofs"],
        "output": last["blocking_force_N"] if tip == "blocked" else last["tip_uz_mm"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--angle", type=float, default=None, help="fibre angle (default: none)")
    ap.add_argument("--tip", choices=["free", "blocked"], default="free")
    args = ap.parse_args(argv)
    rows: dict[str, list[dict]] = {"nominal_field": [], "potential": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.runs):
            for model in rows:
                rows[model].append(run(Path(tmp), model, args.angle, args.tip))
    med = {}
    for model, rs in rows.items():
        med[model] = statistics.median(r["process_s"] for r in rs)
        r0 = rs[0]
        times = ", ".join(f"{r['process_s']:.2f}" for r in rs)
        solver = statistics.median(r["solver_s"] for r in rs)
        print(
            f"{model:14s} process {times} s (median {med[model]:.2f}); solver {solver:.2f} s; "
            f"{r0['dofs']} DOFs, {r0['newton_iterations']} Newton iterations, "
            f"{r0['factorizations']} factorizations; output {r0['output']:.6g}"
        )
    ratio = med["potential"] / med["nominal_field"]
    print(f"potential / nominal (median process time): {ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
