"""Solve a fixed set of cases (the paper's and the examples') and write, or compare, their
step tables: the check that a refactoring changed no answer.

    FRDE_LINEAR_SOLVER=scipy python scripts/compare_results.py --write before.json
    ... change the code ...
    FRDE_LINEAR_SOLVER=scipy python scripts/compare_results.py --compare before.json
    ... or, after a change of the stepping (other Newton counts, the same answers):
    ... --compare before.json --rtol 1e-6 --ignore newton_iterations

SciPy's SuperLU is deterministic (PARDISO's threads may change the last bits, and with them
a Newton count now and then), so compare under it. ``--compare`` prints each case's largest
relative difference of any step value and exits 1 unless every case is bit-identical (or
within ``--rtol`` when given). Works on frde before 0.6 too (top-level ``solver`` imports), so
a baseline can be taken from an older commit's checkout.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASES: dict[str, dict | str] = {
    "B3a bilayer no fibres 4 kV": {"problem": "bilayer"},
    "bilayer 90 deg free": {"active": {"fiber_angle_deg": 90.0}},
    "bilayer 30 deg free": {"active": {"fiber_angle_deg": 30.0}},
    "bilayer 90 deg blocked": {"active": {"fiber_angle_deg": 90.0}, "loading": {"tip": "blocked"}},
    "bilayer potential 50 mm electrode": {
        "electric": {"model": "potential"},
        "geometry": {"electrode_length_mm": 50.0},
    },
    "pure shear VHB": {"problem": "pure_shear"},
    "tensile 30 deg": {"problem": "tensile"},
    "film": {"problem": "film"},
    "film arc length": {
        "problem": "film",
        "loading": {"voltage_V": 7000.0, "increments": 10},
        "solver": {"continuation": "arc_length"},
    },  # fmt: skip
    "example gripper finger": "examples/gripper-finger/finger.toml",
    "example three-layer stack": "examples/three-layer-stack/stack.toml",
    "example stack potential": "examples/three-layer-stack/stack-potential.toml",
}


def _solver():
    """This checkout's solver (not an installed frde's)."""
    sys.path.insert(0, str(ROOT))
    if (ROOT / "frde" / "__init__.py").is_file():
        from frde.solver.case import load_case
        from frde.solver.run import solve_case
    else:  # frde before 0.6: top-level packages
        from solver.case import load_case  # type: ignore[no-redef]
        from solver.run import solve_case  # type: ignore[no-redef]
    return load_case, solve_case


def run(names: list[str]) -> dict[str, dict]:
    load_case, solve_case = _solver()
    out = {}
    for name in names:
        case = CASES[name]
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory():
            data = load_case(ROOT / case) if isinstance(case, str) else case
            r = solve_case(data)
        out[name] = {"status": r["status"], "message": r["message"], "steps": r["steps"],
                     "limit_points": r.get("limit_points", [])}  # fmt: skip
        print(f"{name}: {r['status']}, {len(r['steps'])} steps, {time.perf_counter() - t0:.1f} s",
              flush=True)  # fmt: skip
    return out


def difference(a, b) -> float:
    """The largest relative difference of two results' numbers (inf if their shapes differ)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return float("inf")
        return max([difference(a[k], b[k]) for k in a], default=0.0)
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return float("inf")
        return max([difference(x, y) for x, y in zip(a, b, strict=True)], default=0.0)
    if isinstance(a, int | float) and isinstance(b, int | float):
        if a == b:
            return 0.0
        return abs(a - b) / max(abs(a), abs(b), 1e-300)
    return 0.0 if a == b else float("inf")


def _without(result: dict, keys: list[str]) -> dict:
    """The result with the step (and limit point) keys ``keys`` removed."""
    if not keys:
        return result
    out = dict(result)
    for part in ("steps", "limit_points"):
        out[part] = [{k: v for k, v in s.items() if k not in keys} for s in result.get(part, [])]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", metavar="JSON", help="solve the cases and write their results")
    g.add_argument("--compare", metavar="JSON", help="solve them and compare with this file")
    ap.add_argument("--only", nargs="*", default=None, help="case names (default: all)")
    ap.add_argument("--rtol", type=float, default=0.0, help="accepted relative difference")
    ap.add_argument(
        "--ignore",
        nargs="*",
        default=[],
        metavar="KEY",
        help="step keys left out of the comparison, e.g. newton_iterations (a change of the "
        "stepping changes the counts, not the answers)",
    )
    args = ap.parse_args()
    names = args.only or list(CASES)
    results = run(names)
    if args.write:
        Path(args.write).write_text(json.dumps(results, indent=1))
        return 0
    before = json.loads(Path(args.compare).read_text())
    worst = 0.0
    for name in names:
        d = (
            difference(_without(before[name], args.ignore), _without(results[name], args.ignore))
            if name in before
            else float("inf")
        )
        worst = max(worst, d)
        print(f"{'identical' if d == 0 else f'{d:.2e}':>10}  {name}")
    return 0 if worst <= args.rtol else 1


if __name__ == "__main__":
    sys.exit(main())
