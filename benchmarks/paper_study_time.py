"""Wall time of the paper's bilayer study: `frde sweep` of paper-fig16-tip-deflection.toml and
paper-fig18-blocking-force.toml (default meshes, 0-4 kV) with N local workers, from an empty
output directory (nothing reused).

    python benchmarks/paper_study_time.py --workers 2
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--studies", default="paper-fig16-tip-deflection.toml,paper-fig18-blocking-force.toml"
    )
    args = ap.parse_args()
    total = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for study in args.studies.split(","):
            t0 = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "service.cli",
                    "sweep",
                    study,
                    "--workers",
                    str(args.workers),
                    "--out",
                    f"{tmp}/{study}",
                    "--no-fields",
                    "--quiet",
                ],
                check=True,
                env={**os.environ, "PYTHONPATH": str(REPO)},
            )
            dt = time.perf_counter() - t0
            total += dt
            print(f"{study}: {dt:.1f} s", flush=True)
    print(f"total: {total:.1f} s with {args.workers} workers")


if __name__ == "__main__":
    main()
