"""A large case with the iterative solver of the tangent (not a test): time, peak memory and
iteration counts, and the direct solver where it still fits.

    python benchmarks/large_case.py                      # 64 x 26 x 26 hex20: 555 903 unknowns
    python benchmarks/large_case.py --cells 24 10 10 --direct    # ~33k unknowns, both solvers
    python benchmarks/large_case.py --mesh-case          # the same as a problem = "mesh" case
    python benchmarks/large_case.py --mesh-case --cells 6 3 3 --refine 1 --direct   # small

``--mesh-case`` runs it as a user would: a ``.geo`` of the block (``--cells`` transfinite cells,
default 18 x 6 x 6, of 16 mm) meshed by gmsh, ``[mesh] refine`` (default 2: 72 x 24 x 24 cells
of 4 mm, 534 675 unknowns) and ``solve_case`` of a ``problem = "mesh"`` case with
``[solver] linear`` set, the pull as the far face's ``displacement_mm``.

A structured hex20 block (4 mm cells, full 3x3x3 rule by default) of cotton-silicone with its
fibres at 30 deg, clamped at x = 0 and pulled 2 % of its length along x at the far face
(transverse faces free), in ``--reports`` load steps. Each solver runs in a child process, so
its peak resident memory (``resource.getrusage``, max RSS) is its own. Prints one line per
solver: unknowns, status, Newton iterations, tangents (hierarchies or factorizations), Krylov
iterations (iterative), the far face's mean displacement, wall time and peak memory.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CELLS = [64, 26, 26]


def child(cells: list[int], linear: str, reports: int, reduced: bool) -> dict:
    import numpy as np
    from frde.solver.fem.assembly import Assembler, MaterialRegion
    from frde.solver.fem.constraints import Dirichlet
    from frde.solver.fem.mesh import layered_box
    from frde.solver.fem.solve import solve
    from frde.solver.fem.stage import NewtonOptions, Stage
    from frde.solver.material import preset

    nx, ny, nz = cells
    t0 = time.perf_counter()
    lx = 4.0 * nx
    mesh = layered_box(
        np.linspace(0, lx, nx + 1), np.linspace(0, 4.0 * ny, ny + 1),
        [("block", np.linspace(0, 4.0 * nz, nz + 1))],
    )  # fmt: skip
    region = MaterialRegion(
        np.arange(mesh.n_elements), preset("cotton-silicone", 30.0), np.zeros(3)
    )
    asm = Assembler(mesh, {"block": region}, quad_order=2 if reduced else None)
    x = mesh.points[:, 0]
    clamp, far = np.flatnonzero(x < 1e-9), np.flatnonzero(x > lx - 1e-9)
    bcs = [Dirichlet(clamp, c, lambda lam: 0.0) for c in range(3)]
    bcs.append(Dirichlet(far, 0, lambda lam: 0.02 * lx * lam))
    t_setup = time.perf_counter() - t0
    res = solve(asm, [Stage("pull", reports, bcs)], NewtonOptions(linear=linear))
    wall = time.perf_counter() - t0
    out = {
        "linear": res.linear_solver,
        "unknowns": int(asm.ndof),
        "status": res.status,
        "newton_iterations": len([h for h in res.history if h["iteration"] > 0]),
        "tangents": res.counts["tangent_assemblies"],
        "factorizations": res.counts["factorizations"],
        "krylov_iterations": res.counts.get("krylov_iterations"),
        "timings_s": {k: round(v, 1) for k, v in res.timings.items()},
        "setup_s": round(t_setup, 1),
        "wall_s": round(wall, 1),
        "peak_rss_GB": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
    }
    if res.reports:
        u = res.reports[-1].u
        corner = mesh.node_at((lx, 4.0 * ny, 4.0 * nz))  # the far top corner: contraction
        out["corner_uy_mm"] = float(u[corner, 1])
        out["corner_uz_mm"] = float(u[corner, 2])
    return out


GEO = """// a block of transfinite hexahedra (benchmarks/large_case.py --mesh-case)
lx = DefineNumber[{lx}, Name "Parameters/lx"];
ly = DefineNumber[{ly}, Name "Parameters/ly"];
lz = DefineNumber[{lz}, Name "Parameters/lz"];
Point(1) = {{0, 0, 0}};
Point(2) = {{lx, 0, 0}};
Point(3) = {{lx, ly, 0}};
Point(4) = {{0, ly, 0}};
Line(1) = {{1, 2}};
Line(2) = {{2, 3}};
Line(3) = {{3, 4}};
Line(4) = {{4, 1}};
Curve Loop(1) = {{1, 2, 3, 4}};
Plane Surface(1) = {{1}};
Transfinite Curve{{1, 3}} = {nx} + 1;
Transfinite Curve{{2, 4}} = {ny} + 1;
Transfinite Surface{{1}};
Recombine Surface{{1}};
v[] = Extrude {{0, 0, lz}} {{ Surface{{1}}; Layers{{{nz}}}; Recombine; }};
Physical Volume("block") = {{v[1]}};
Physical Surface("clamp") = {{v[5]}};
Physical Surface("far") = {{v[3]}};
"""


def mesh_case_child(cells: list[int], linear: str, reports: int, reduced: bool, refine: int):
    """The block as a ``problem = "mesh"`` case through ``solve_case`` (one child process)."""
    import tempfile

    from frde.solver.run import solve_case

    nx, ny, nz = cells
    cell = 4.0 * 2**refine  # mm: 4 mm cells after the refinements
    lx, ly, lz = cell * nx, cell * ny, cell * nz
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        geo = Path(tmp) / "block.geo"
        geo.write_text(GEO.format(lx=lx, ly=ly, lz=lz, nx=nx, ny=ny, nz=nz))
        case = {
            "problem": "mesh",
            "geometry": {"geo_file": str(geo)},
            "regions": {"block": {"material": "cotton-silicone", "fiber_angle_deg": 30.0}},
            "boundary": [
                {"set": "clamp", "fix": ["x", "y", "z"]},
                {"set": "far", "displacement_mm": {"x": 0.02 * lx}},
            ],
            "point": [{"name": "corner", "at_mm": [lx, ly, lz]}],
            "loading": {"voltage_V": 0.0, "increments": reports},
            "mesh": {"refine": refine, "integration": "reduced" if reduced else "full"},
            "solver": {"linear": linear},
        }
        r = solve_case(case)
    p = r["provenance"]
    out = {
        "linear": p.get("linear_solver"),
        "unknowns": p.get("dofs"),
        "status": r["status"],
        "reason": r.get("reason", ""),
        "newton_iterations": p.get("newton_iterations"),
        "work": p.get("work"),
        "timings_s": {k: round(v, 1) for k, v in (p.get("timings_s") or {}).items()},
        "wall_s": round(time.perf_counter() - t0, 1),
        "peak_rss_GB": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
    }
    if r["steps"]:
        last = r["steps"][-1]
        out["corner_uy_mm"] = last.get("corner_uy_mm")
        out["corner_uz_mm"] = last.get("corner_uz_mm")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", nargs=3, type=int, default=DEFAULT_CELLS, metavar=("NX", "NY", "NZ"))
    ap.add_argument("--reports", type=int, default=1)
    ap.add_argument("--direct", action="store_true", help="also run the direct solver")
    ap.add_argument("--reduced", action="store_true", help="2x2x2 points instead of 3x3x3")
    ap.add_argument("--mesh-case", action="store_true", help='as a problem = "mesh" case')
    ap.add_argument("--refine", type=int, default=2, help="--mesh-case: [mesh] refine")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.mesh_case and args.cells == DEFAULT_CELLS:
        args.cells = [18, 6, 6]
    if args.child:
        if args.mesh_case:
            out = mesh_case_child(args.cells, args.child, args.reports, args.reduced, args.refine)
        else:
            out = child(args.cells, args.child, args.reports, args.reduced)
        print(json.dumps(out))
        return
    kinds = ["iterative"] + (["direct"] if args.direct else [])
    for kind in kinds:
        cmd = [sys.executable, __file__, "--child", kind, "--reports", str(args.reports)]
        cmd += ["--cells", *map(str, args.cells)] + (["--reduced"] if args.reduced else [])
        if args.mesh_case:
            cmd += ["--mesh-case", "--refine", str(args.refine)]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
        if proc.returncode != 0:
            print(f"{kind}: failed (exit {proc.returncode}): {proc.stderr.strip()[-400:]}")
            continue
        print(f"{kind}: {proc.stdout.strip().splitlines()[-1]}", flush=True)


if __name__ == "__main__":
    main()
