"""Tables of docs/paper-reproduction.md from the `frde sweep` outputs of the paper's studies.

frde sweep paper-fig16-tip-deflection.toml --out OUT/fig16
frde sweep paper-fig18-blocking-force.toml --out OUT/fig18
frde sweep paper-fig13-vhb-pure-shear.toml --out OUT/fig13
frde sweep paper-fig6-9-tensile.toml --out OUT/fig6-9
python scripts/reproduction_report.py OUT
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path


def rows(path: Path) -> list[dict]:
    return list(csv.DictReader(path.open())) if path.exists() else []


def case_label(r: dict) -> str:
    a = r.get("active.fiber_angle_deg", "")
    return r["case"] if not a else f"±{float(a):g}°"


def bilayer_table(table: list[dict], qty: str, scale: float, unit: str) -> tuple[str, dict]:
    by: dict[str, dict[float, float]] = {}
    for r in table:
        if r["status"] not in ("completed", "limit_point") or not r.get(qty):
            continue
        by.setdefault(case_label(r), {})[float(r["voltage_V"])] = scale * float(r[qty])
    volts = sorted({v for d in by.values() for v in d})
    out = [
        "| case | " + " | ".join(f"{v / 1000:g} kV" for v in volts) + " |",
        "|---|" + "---|" * len(volts),
    ]
    for name, d in by.items():
        out.append(
            f"| {name} | "
            + " | ".join(f"{d[v]:.4g}" if v in d else "-" for v in volts)
            + f" |  <!-- {unit} -->"
        )
    at4 = {name: d.get(max(volts)) for name, d in by.items()}
    return "\n".join(out), at4


def main() -> None:
    base = Path(sys.argv[1])
    for fig, qty, scale, unit, what in (
        ("fig16", "tip_uz_mm", 1.0, "mm", "Tip deflection u_z (mm) at (L, W/2, t_p)"),
        ("fig18", "blocking_force_N", 1e6, "uN", "Blocking force (uN)"),
    ):
        t = rows(base / fig / "table.csv")
        if not t:
            continue
        text, at4 = bilayer_table(t, qty, scale, unit)
        print(f"\n### {what}\n\n{text}\n")
        ref = at4.get("no fibres")
        if ref:
            print("Magnitude relative to no fibres (cotton-silicone matrix) at 4 kV:\n")
            for name, v in at4.items():
                if v is not None and name != "no fibres":
                    side = "" if v * ref > 0 else ", the opposite direction"
                    print(f"- {name}: {v:.4g} ({100 * (abs(v) / abs(ref) - 1):+.1f} %{side})")
    t = rows(base / "fig13" / "table.csv")
    if t:
        print("\n### VHB pure shear: vertical stretch vs voltage\n")
        print(
            "| voltage (kV) | " + " | ".join(f"{float(r['voltage_V']) / 1000:g}" for r in t) + " |"
        )
        print("|---|" + "---|" * len(t))
        print("| stretch | " + " | ".join(f"{float(r['stretch_vertical']):.4f}" for r in t) + " |")
        print(f"\nDead load P1 = {float(t[0]['dead_load_N']):.4g} N (default mesh).")
    t = rows(base / "fig6-9" / "table.csv")
    if t:
        print("\n### Tensile tests: nominal stress (MPa) at the gauge stretch\n")
        print("| angle | gauge stretch | FE | homogeneous (exact) | FE / homogeneous |")
        print("|---|---|---|---|---|")
        for r in t:
            fe, hom = float(r["nominal_stress_MPa"]), float(r["homogeneous_stress_MPa"])
            print(
                f"| ±{float(r['material.fiber_angle_deg']):g}° | {float(r['stretch']):.4f} |"
                f" {fe:.4g} | {hom:.4g} | {fe / hom:.4f} |"
            )


if __name__ == "__main__":
    main()
