"""The fibre switch on the gripper finger (issue 22, docs/mesh-cases.md): the example finger
(examples/gripper-finger/finger.toml) with 90 deg cotton-silicone fibres in its tip pad,
which no field stretches, and the full 3x3x3 rule, 4 reports to 4 kV. The pad's fibres sit
at the tension-only switch (I_f = 1) and Newton's residual falls slowly there. Prints the
Newton iterations, tangents (factorizations), wall time and the tip deflection per report.

    python benchmarks/fibre_switch.py                 # PARDISO when installed, else SuperLU
    FRDE_LINEAR_SOLVER=scipy python benchmarks/fibre_switch.py
    FRDE_LINEAR_SOLVER=scipy python benchmarks/fibre_switch.py --census
    FRDE_LINEAR_SOLVER=scipy python benchmarks/fibre_switch.py --rtol 1e-6   # [solver] rtol

``--census`` solves the first report alone (0 to 1 kV in one increment) and prints, per Newton
iteration, the residual and a census of the tip pad's fibre invariant x = I_f - 1 at its
quadrature points: how many are stretched (x > 0), how many changed side since the previous
iterate, and how many sit within 1e-6 and 1e-9 of the switch (docs/mesh-cases.md).
"""

from __future__ import annotations

import argparse
import logging
import re
import shutil
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
from frde.solver import material_terms
from frde.solver.run import solve_case

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "gripper-finger"


def case() -> dict:
    """The finger example with fibres in its pad and the full rule (a dict for solve_case)."""
    c = tomllib.loads((EXAMPLE / "finger.toml").read_text())
    c["regions"]["tip_pad"] = {"material": "cotton-silicone", "fiber_angle_deg": 90.0}
    c["mesh"] = {"integration": "full"}
    return c


def pad_elements() -> int:
    """Elements of the finger's tip pad: its .geo's elements_tip x elements_width x
    elements_layer (one active layer beyond the electrode)."""
    text = (EXAMPLE / "finger.geo").read_text()

    def number(name: str) -> int:
        return int(re.search(rf"^{name}\s*=\s*DefineNumber\[\s*(\d+)", text, re.M).group(1))

    return number("elements_tip") * number("elements_width") * number("elements_layer")


class Census(logging.Handler):
    """Records the pad's fibre invariant at every material evaluation and prints, at each of
    the Newton solver's iteration lines, the census of the latest one."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.last: np.ndarray | None = None
        self.previous: np.ndarray | None = None
        self.pad_elements = pad_elements()
        self._families = material_terms.FiberFamilies._families

        def families(term, k):
            out = self._families(term, k)
            x = out[0][1]
            if x.shape[0] == self.pad_elements:  # (the fibred active root has 96)
                self.last = x.ravel().copy()
            return out

        material_terms.FiberFamilies._families = families
        print("iteration  |r| N      stretched  changed side  |x|<1e-6  |x|<1e-9  (of points)")

    def emit(self, record: logging.LogRecord) -> None:
        if " it=" not in record.getMessage() or self.last is None:
            return
        x, p = self.last, self.previous
        flips = "-" if p is None or p.shape != x.shape else str(int(((x > 0) != (p > 0)).sum()))
        it, r = record.args[2], record.args[3]
        print(
            f"{it:9d}  {r:.3e}  {int((x > 0).sum()):9d}  {flips:>12}  "
            f"{int((np.abs(x) < 1e-6).sum()):8d}  {int((np.abs(x) < 1e-9).sum()):8d}  ({x.size})"
        )
        self.previous = x

    def close(self) -> None:
        material_terms.FiberFamilies._families = self._families
        super().close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--census", action="store_true", help="the first report's switch census")
    ap.add_argument("--rtol", type=float, default=None, help="[solver] rtol (default: frde's)")
    args = ap.parse_args()
    census = args.census
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy(EXAMPLE / "finger.geo", tmp)
        c = case()
        c["geometry"]["geo_file"] = str(Path(tmp) / "finger.geo")
        if args.rtol is not None:
            c["solver"] = {"rtol": args.rtol}
        if census:
            c["loading"].update(voltage_V=1000.0, increments=1)
            log = logging.getLogger("frde.newton")
            handler = Census()
            log.addHandler(handler)
            log.setLevel(logging.DEBUG)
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
