"""Transient cost benchmark (not a test): the B3 bilayer (free tip, no fibres, its default
mesh 30 x 4 x 1, 2763 DOFs) under a voltage step held for 20 periods of its first bending
mode, with the
default [dynamics] (generalized-alpha, rho_inf = 0.8, dt = T1 / 30: 600 steps) and light
Rayleigh damping (zeta_1 = 0.02). Prints the wall time of the solve, the steps, the Newton
iterations and the tangents (factorizations) it took, and the tip at the end.

    python benchmarks/transient_speed.py [--voltage 1000] [--periods 20] [--coarse]
        [--fibres 90] [--rho-inf 0.8] [--drive step|sine] [--steps-per-period 30]

``--drive sine``: lam = sin(pi f1 t) instead of the step (the field squared drives the
first mode at resonance, from a smooth start). ``--coarse``: the 6 x 2 x 1 mesh of the
frequency-response study instead of the default;
``--fibres 90``: B3a's 90-degree fibres (in the near-flat strip they sit at the switch of
their tension-only law, and the kink in the tangent costs Newton iterations: docs/dynamics.md).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time


def case(
    voltage_V,
    periods,
    coarse: bool,
    f1_Hz: float | None,
    fibres=None,
    rho_inf=0.8,
    drive="step",
    steps_per_period: int | None = None,
) -> dict:
    c: dict = {
        "problem": "bilayer",
        "active": {"fiber_angle_deg": fibres},
        "loading": {"voltage_V": voltage_V, "increments": 20},
    }
    if coarse:
        c["mesh"] = {"elements_length": 6, "elements_width": 2, "elements_per_layer": 1}
    if f1_Hz is not None:
        if drive == "sine":  # lam = sin(pi f1 t): the field squared drives at f1
            sine = {"kind": "sine", "amplitude": 1.0, "frequency_Hz": f1_Hz / 2}
            c["loading"]["waveform"] = {**sine, "periods": periods / 2}
        else:
            c["loading"].update(ramp_s=0.0, hold_s=periods / f1_Hz)
        c["dynamics"] = {"alpha_per_s": 2 * 0.02 * 2 * math.pi * f1_Hz, "rho_inf": rho_inf}
        if steps_per_period is not None:
            c["dynamics"]["steps_per_period"] = steps_per_period
    return c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voltage", type=float, default=1000.0)
    ap.add_argument("--periods", type=float, default=20.0)
    ap.add_argument("--coarse", action="store_true")
    ap.add_argument("--fibres", type=float, default=None, help="fibre angle (deg)")
    ap.add_argument("--rho-inf", type=float, default=0.8)
    ap.add_argument("--drive", choices=["step", "sine"], default="step")
    ap.add_argument("--steps-per-period", type=int, default=None, help="default: 30")
    args = ap.parse_args()
    from frde.solver.run import solve_case

    modes = case(0.0, 0, args.coarse, None, args.fibres)
    modes.update(modes={"count": 1}, loading={"voltage_V": 0.0, "increments": 1})
    f1 = solve_case(modes)["steps"][-1]["frequency_1_Hz"]
    t, cpu = time.perf_counter(), time.process_time()
    res = solve_case(
        case(
            args.voltage,
            args.periods,
            args.coarse,
            f1,
            args.fibres,
            args.rho_inf,
            args.drive,
            args.steps_per_period,
        )  # fmt: skip
    )
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    prov = res["provenance"]
    dyn = prov["dynamics"]["voltage"]
    print(json.dumps({
        "status": res["status"],
        "message": res["message"],
        "dofs": prov["dofs"],
        "fibres_deg": args.fibres,
        "drive": args.drive,
        "rho_inf": args.rho_inf,
        "steps_per_period": args.steps_per_period or 30,
        "f1_Hz": round(f1, 5),
        "periods": args.periods,
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "steps": dyn["steps"],
        "steps_failed": dyn["steps_failed"],
        "time_step_s": dyn["time_step_s"],
        "newton_iterations": prov["newton_iterations"],
        "tangents": prov["work"].get("factorizations"),
        "residuals": prov["work"].get("residual_assemblies"),
        "tip_uz_mm_end": res["steps"][-1]["tip_uz_mm"],
    }, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
