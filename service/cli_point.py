"""``frde point``: material-point (homogeneous) states of a preset material."""

from __future__ import annotations

import argparse
import json

import numpy as np


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("point", help="homogeneous material-point states (no mesh)")
    p.add_argument("state", choices=["uniaxial"], help="which homogeneous state")
    p.add_argument("--material", default="cotton-silicone", help="preset name")
    p.add_argument("--angle", type=float, default=None, help="fibre angle, deg (none: no fibres)")
    p.add_argument("--stretch-max", type=float, default=1.3, help="largest stretch (-)")
    p.add_argument("--points", type=int, default=7, help="number of stretches")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from solver.material import preset

    if not args.stretch_max > 1.0:
        raise ValueError(f"--stretch-max (= {args.stretch_max}) must be > 1")
    if not 2 <= args.points <= 10000:
        raise ValueError(f"--points (= {args.points}) must be in [2, 10000]")
    mat = preset(args.material, args.angle)
    lam = np.linspace(1.0, args.stretch_max, args.points)
    # exact uniaxial state: P11 from stretch with lateral stresses zero
    from solver.homogeneous import uniaxial

    r = uniaxial(mat, lam)
    rows = [
        {"stretch": float(a), "nominal_stress_MPa": float(s), "lateral_stretch": [*map(float, t)]}
        for a, s, t in zip(lam, r.nominal_stress, r.lateral_stretch, strict=True)
    ]
    if args.json:
        print(json.dumps({"material": args.material, "fiber_angle_deg": args.angle, "rows": rows}))
    else:
        print(f"uniaxial tension of {args.material}, fibres at +-{args.angle} deg")
        print(f"{'stretch':>8} {'P11 MPa':>10} {'lambda2':>9} {'lambda3':>9}")
        for row in rows:
            l2, l3 = row["lateral_stretch"]
            print(f"{row['stretch']:8.4f} {row['nominal_stress_MPa']:10.5f} {l2:9.5f} {l3:9.5f}")
    return 0
