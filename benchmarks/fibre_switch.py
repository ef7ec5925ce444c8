"""The fibre switch on the gripper finger (issue 22, docs/mesh-cases.md): the example finger
(examples/gripper-finger/finger.toml) with 90 deg cotton-silicone fibres in its tip pad,
which no field stretches, and the full 3x3x3 rule, 4 reports to 4 kV. The pad's fibres sit
at the tension-only switch (I_f = 1) and Newton's residual falls slowly there. Prints the
Newton iterations, tangents (factorizations), wall time and the tip deflection per report.

    python benchmarks/fibre_switch.py                 # PARDISO when installed, else SuperLU
    FRDE_LINEAR_SOLVER=scipy python benchmarks/fibre_switch.py
"""

from __future__ import annotations

import shutil
import tempfile
import time
import tomllib
from pathlib import Path

from frde.solver.run import solve_case

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "gripper-finger"


def case() -> dict:
    """The finger example with fibres in its pad and the full rule (a dict for solve_case)."""
    c = tomllib.loads((EXAMPLE / "finger.toml").read_text())
    c["regions"]["tip_pad"] = {"material": "cotton-silicone", "fiber_angle_deg": 90.0}
    c["mesh"] = {"integration": "full"}
    return c


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy(EXAMPLE / "finger.geo", tmp)
        c = case()
        c["geometry"]["geo_file"] = str(Path(tmp) / "finger.geo")
        t = time.perf_counter()
        r = solve_case(c)
        wall = time.perf_counter() - t
    p = r["provenance"]
    print(f"status {r['status']} {r.get('reason', '')}".rstrip())
    print(
        f"{p['dofs']} DOFs, {p['newton_iterations']} Newton iterations, "
        f"{p['work']['factorizations']} tangents, {wall:.1f} s ({p['linear_solver']})"
    )
    for s in r["steps"]:
        print(
            f"  {s['voltage_V']:6.0f} V  tip_uz_mm {s['tip_uz_mm']:.12g}  "
            f"({s['newton_iterations']} iterations)"
        )


if __name__ == "__main__":
    main()
