"""Table and plot of the bilayer mesh-convergence study (runs.json of convergence_study.py).

    python scripts/convergence_report.py docs/convergence/runs.json > docs/convergence_table.md

For each case: the default mesh's value, the value with 2x elements along the length, across
the width and per layer, the relative change under each, and their sum as the estimate of the
default's discretisation error (the changes are of one sign per direction in these runs).
Also writes docs/img/convergence.png.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def label(angle) -> str:
    return "no fibres" if angle is None else f"{angle:g} deg"


def main() -> None:
    runs = json.loads(Path(sys.argv[1]).read_text())
    img = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("docs/img/convergence.png")
    by = {}
    for r in runs:
        by.setdefault((r["tip"], r["angle"]), {})[r["mesh_name"]] = r
    order = [None, 0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0]
    rows = []
    for tip, qty, unit, scale in (
        ("free", "tip_uz_mm", "mm", 1.0),
        ("blocked", "blocking_force_N", "uN", 1e6),
    ):
        print(
            f"\n### {'Free tip: u_z' if tip == 'free' else 'Blocked tip: blocking force'}"
            f" at 4 kV ({unit})\n"
        )
        print(
            "| case | default mesh | DOFs | default | 2x length | 2x width | 2x layers |"
            " estimated error | within 1 % |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for a in order:
            d = by.get((tip, a), {})
            if "default" not in d or d["default"]["status"] != "completed":
                continue
            base = d["default"][qty]
            m = d["default"]["mesh"]
            cells, err = [], 0.0
            for name in ("2x length", "2x width", "2x layers"):
                r = d.get(name)
                if r is None or r["status"] != "completed":
                    cells.append("-")
                    continue
                rel = r[qty] / base - 1.0
                err += abs(rel)
                cells.append(f"{scale * r[qty]:.5g} ({100 * rel:+.2f} %)")
            ok = "yes" if err <= 0.01 else "**no**"
            mesh = f"{m['elements_length']} x {m['elements_width']} x {m['elements_per_layer']}"
            print(
                f"| {label(a)} | {mesh} | {d['default']['dofs']} | {scale * base:.5g} | "
                + " | ".join(cells)
                + f" | {100 * err:.2f} % | {ok} |"
            )
            rows.append((tip, a, err))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for k, tip in enumerate(("free", "blocked")):
        xs = [i + 0.2 * (2 * k - 1) for i, (t, _a, _e) in enumerate(r for r in rows if r[0] == tip)]
        es = [100 * e for t, _a, e in rows if t == tip]
        ax.bar(xs, es, width=0.4, label=f"{tip} tip")
    ax.set_xticks(range(len(order)), [label(a) for a in order], rotation=30)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_ylabel("estimated error of the default mesh (%)")
    ax.set_title("Bilayer at 4 kV: change under 2x refinement (sum over directions)")
    ax.legend()
    fig.tight_layout()
    img.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(img, dpi=120)


if __name__ == "__main__":
    main()
