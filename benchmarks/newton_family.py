"""Newton work over a family of bilayers (not a test): B3a (no fibres) and the 90 deg free
bilayer at 3.9, 3.95, 4.0, 4.05 and 4.1 kV in 4 reports, default mesh, for NewtonOptions
variants given as JSON (e.g. '[{}, {"max_chord_steps": 0}]'). Prints per variant the total
tangents, residual assemblies and Newton iterations, the tangents per case and the largest
relative difference of the tips (u_x, u_z) from the first variant's. The counts scatter with
round-off on so soft a strip: compare totals over the family, not one case.

    python benchmarks/newton_family.py ['[{}, {"chord_contraction": 0.9}]']
"""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np


def main() -> None:
    from frde.solver.fem.solve import solve
    from frde.solver.problems.registry import problem_of
    from frde.solver.run import resolve_case

    variants = json.loads(sys.argv[1]) if len(sys.argv) > 1 else [{}]
    family = []
    for angle in (None, 90.0):
        for volts in (3900.0, 3950.0, 4000.0, 4050.0, 4100.0):
            spec: dict = {"loading": {"voltage_V": volts, "increments": 4}}
            if angle is not None:
                spec["active"] = {"fiber_angle_deg": angle}
            family.append((f"{'no-fibres' if angle is None else f'{angle:g}deg'}/{volts:g}V", spec))
    first: dict[str, np.ndarray] = {}
    for var in variants:
        total = {"tangents": 0, "residuals": 0, "iterations": 0}
        per_case, diff, solver = [], 0.0, ""
        for key, spec in family:
            case = resolve_case(spec)
            setup = problem_of(case).build(case)
            res = solve(setup.assembler(), setup.stages, dataclasses.replace(setup.options, **var))
            solver = res.linear_solver
            rows = [setup.step_values(r) for r in res.reports]
            tips = np.array([[v["tip_ux_mm"], v["tip_uz_mm"]] for v in rows])
            if key in first:
                diff = max(diff, float(np.abs(tips - first[key]).max() / np.abs(first[key]).max()))
            else:
                first[key] = tips
            total["tangents"] += res.counts["tangent_assemblies"]
            total["residuals"] += res.counts["residual_assemblies"]
            total["iterations"] += sum(r.newton_iterations for r in res.reports)
            per_case.append(f"{key}:{res.counts['tangent_assemblies']}")
        print(
            f"{json.dumps(var)} ({solver}): {total['tangents']} tangents, "
            f"{total['residuals']} residuals, {total['iterations']} iterations; tips within "
            f"{diff:.1e} of the first variant; tangents {' '.join(per_case)}",
            flush=True,
        )


if __name__ == "__main__":
    main()
