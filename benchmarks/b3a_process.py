"""B3a as a whole process (issue 22's target: <= 1.2 s on this machine), not a test.

Runs ``frde solve CASE --json OUT --quiet`` as a fresh process, alternating between the
checkouts given (each with ``PYTHONPATH`` = the checkout), and prints per checkout the
median process wall time, the user and system CPU time (``os.wait4``), the solve's own wall
time and work from the result's provenance, and the load average seen.

    python benchmarks/b3a_process.py [--repeat 5] [--repo CHECKOUT ...] [--case CASE.toml]

Default case: B3a (the bilayer, default material and mesh, 4 kV in 4 reports); default
checkout: this one.

The processes read and write their bytecode in a cache of their own
(``PYTHONPYCACHEPREFIX``, a temporary folder; ``PYTHONDONTWRITEBYTECODE`` removed), after one
untimed warm-up process per checkout: as an installed frde, whose modules pip compiled, and
not a checkout whose sources are compiled anew at every start (0.05-0.1 s; the checkouts'
own folders are not written). ``--no-pycache``: the environment as it is.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
B3A = 'problem = "bilayer"\n[loading]\nvoltage_V = 4000.0\nincrements = 4\n'


def _one(repo: Path, case: Path, out: Path, pycache: Path | None) -> dict:
    env = {**os.environ, "PYTHONPATH": str(repo)}
    if pycache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(pycache)
    t = time.perf_counter()
    p = subprocess.Popen(
        [sys.executable, "-m", "frde.service.cli", "solve", str(case), "--json", str(out),
         "--quiet"], env=env, cwd=out.parent,
    )  # fmt: skip
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    if status != 0:
        raise SystemExit(f"{repo}: frde solve exited with status {status}")
    prov = json.loads(out.read_text())["provenance"]
    return {"wall": wall, "user": ru.ru_utime, "sys": ru.ru_stime, "prov": prov,
            "load": os.getloadavg()[0]}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--repo", type=Path, nargs="*", default=[ROOT])
    ap.add_argument("--case", type=Path, default=None)
    ap.add_argument("--no-pycache", action="store_true", help="no bytecode cache of their own")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        case = args.case or Path(tmp) / "b3a.toml"
        if args.case is None:
            case.write_text(B3A)
        pycache = None if args.no_pycache else Path(tmp) / "pycache"
        out = Path(tmp) / "r.json"
        if pycache is not None:  # the warm-up: compile every module once
            for repo in args.repo:
                _one(repo.resolve(), case, out, pycache)
        runs: dict[Path, list[dict]] = {r: [] for r in args.repo}
        for _ in range(args.repeat):
            for repo in args.repo:
                runs[repo].append(_one(repo.resolve(), case, out, pycache))
    print(f"{os.cpu_count()} cores; {args.repeat} processes per checkout, alternating; "
          + ("bytecode as found" if args.no_pycache else "bytecode cached"))  # fmt: skip
    for repo, rows in runs.items():

        def med(key: str, rows=rows) -> float:
            return statistics.median(r[key] for r in rows)

        prov = [r["prov"] for r in rows]
        its = sorted({p["newton_iterations"] for p in prov})
        tangents = sorted({p["work"]["tangent_assemblies"] for p in prov})
        asm = statistics.median(p["timings_s"]["assembly_s"] for p in prov)
        lin = statistics.median(p["timings_s"]["linear_solve_s"] for p in prov)
        loads = [r["load"] for r in rows]
        print(
            f"{repo}: process wall {med('wall'):.2f} s ("
            + ", ".join(f"{r['wall']:.2f}" for r in rows)
            + f"; best {min(r['wall'] for r in rows):.2f}), user {med('user'):.2f} s (least "
            f"{min(r['user'] for r in rows):.2f}), sys {med('sys'):.2f} s; solve "
            f"{statistics.median(p['wall_s'] for p in prov):.2f} s (assembly {asm:.3f} s, "
            f"linear {lin:.3f} s), {prov[0]['dofs']} DOFs, Newton iterations {its}, tangents "
            f"{tangents}; load average {min(loads):.1f}-{max(loads):.1f}"
        )


if __name__ == "__main__":
    main()
