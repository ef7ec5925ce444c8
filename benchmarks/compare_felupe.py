"""frde against FElupe on B3a (docs/benchmarks.md: no fibres, 0-4 kV), timed as whole processes.

It installs nothing and ships no peer code: bring a FElupe script of the same problem (it must
print its tip u_z the way the original peer script does). Make the peer's venv first:

    python3 -m venv .venv-felupe && .venv-felupe/bin/pip install felupe==11.3.0 tensortrax==0.29.0

then

    python benchmarks/compare_felupe.py --peer-python .venv-felupe/bin/python \\
        --peer-script PATH/TO/felupe_bilayer.py

The peer runs at its cheapest setting within 1 % of its own converged u_z(4 kV) (hex20,
50 x 2 x 1, 32 increments, SuperLU); frde runs `frde solve` on the same case with its default
mesh and eps_r = 3.23 (the peer's value), once per linear solver in ``--frde-solvers`` (``auto``
is PARDISO when the `fast` extra is installed), each the median of ``--repeat`` processes,
after one untimed warm-up process whose bytecode the timed ones reuse (``PYTHONPYCACHEPREFIX``
in a temporary folder, ``PYTHONDONTWRITEBYTECODE`` removed: as an installed frde, compiled
by pip, and as the peer's installed FElupe).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CASE = """problem = "bilayer"
[active]
material = "cotton-silicone"
eps_r = 3.23
[loading]
voltage_V = 4000.0
increments = 4
tip = "free"
"""


REPO = Path(__file__).resolve().parents[1]


def timed(cmd: list[str], env=None) -> tuple[float, str, float]:
    """(wall s, stdout, CPU s: user + system of the process and its children, os.wait4)."""
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as so, tempfile.TemporaryFile("w+") as se:
        p = subprocess.Popen(cmd, stdout=so, stderr=se, text=True, env=env)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        so.seek(0), se.seek(0)
        if status:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{se.read()}")
        return wall, so.read(), ru.ru_utime + ru.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peer-python", required=True, type=Path)
    ap.add_argument("--peer-script", required=True, type=Path)
    ap.add_argument(
        "--peer-args",
        default="--elements hex20 --nx 50 --ny 2 --nz-per-layer 1 --increments 32 --solver scipy",
    )
    ap.add_argument("--frde-solvers", default="auto,scipy")
    ap.add_argument("--repeat", type=int, default=3, help="frde processes per solver (median)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        case = Path(tmp) / "b3a.toml"
        case.write_text(CASE)
        out = Path(tmp) / "frde.json"
        frde = {}
        bytecode = {"PYTHONPYCACHEPREFIX": str(Path(tmp) / "pycache")}
        for solver in args.frde_solvers.split(","):
            times, cpus = [], []
            for i in range(args.repeat + 1):  # the first: the warm-up, untimed
                t, _, cpu = timed(
                    [
                        sys.executable,
                        "-m",
                        "frde.service.cli",
                        "solve",
                        str(case),
                        "--json",
                        str(out),
                        "--quiet",
                    ],
                    env={
                        **{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"},
                        **bytecode,
                        "FRDE_LINEAR_SOLVER": solver,
                        "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
                    },
                )
                if i:
                    times.append(t)
                    cpus.append(cpu)
            frde[solver] = (
                sorted(times)[len(times) // 2],
                json.loads(out.read_text()),
                sorted(cpus)[len(cpus) // 2],
            )
        t_peer, peer_out, cpu_peer = timed(
            [str(args.peer_python), str(args.peer_script), *args.peer_args.split()]
        )
        p = json.loads(peer_out.strip().splitlines()[-1])
    uz_peer = p["uz_tip_mm"]["4000"]
    print(
        f"{'code':16} {'process s':>10} {'CPU s':>7} {'DOFs':>7} {'Newton its':>10} "
        f"{'u_z(4 kV) mm':>13}"
    )
    for t, r, cpu in frde.values():
        name = f"frde ({r['provenance']['linear_solver']})"
        print(
            f"{name:16} {t:10.2f} {cpu:7.2f} {r['provenance']['dofs']:>7} "
            f"{r['provenance']['newton_iterations']:>10} {r['steps'][-1]['tip_uz_mm']:13.4f}"
        )
    print(
        f"{'FElupe (scipy)':16} {t_peer:10.2f} {cpu_peer:7.2f} {p['dofs']:>7} "
        f"{p['newton_iterations']:>10} {uz_peer:13.4f}"
    )
    for t, r, cpu in frde.values():
        print(
            f"speed-up (FElupe / frde {r['provenance']['linear_solver']}): {t_peer / t:.2f}x "
            f"wall, {cpu_peer / cpu:.2f}x CPU"
        )
    print(f"load average {os.getloadavg()[0]:.1f} (at the end)")


if __name__ == "__main__":
    main()
