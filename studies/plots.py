"""The study plots (PNG, matplotlib's Agg canvas; no pyplot state, safe in any process).

Which plots appear depends on what the study's cases are:

- bilayer, free tip: ``tip-deflection-vs-voltage.png`` (u_z and u_x of the tip, one line per
  case, labelled by fibre angle);
- bilayer, blocked tip: ``blocking-force-vs-voltage.png``;
- bilayer with three or more fibre angles: ``tip-deflection-vs-angle.png`` and/or
  ``blocking-force-vs-angle.png`` at each case's highest reported voltage (no-fibre cases as
  dashed horizontal lines);
- pure shear: ``pure-shear-stretch-vs-voltage.png``;
- tensile: ``tensile-stress-vs-stretch.png``, one panel per angle: the FE gauge stress beside
  the exact homogeneous uniaxial state and the paper's Eq. 47 (from ``solver.homogeneous``;
  that overlay is left out, and the plot says so, when the module is not available).

Only cases with at least one reported step are drawn; a curve that ended at a limit point is
marked with an ``x`` at its last step.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from studies.store import CaseOutcome

ANGLE_PATHS = ("active.fiber_angle_deg", "material.fiber_angle_deg")


def fibre_angle(case: Any) -> float | None:
    spec = getattr(case, "active", None) or getattr(case, "material", None)
    return getattr(spec, "fiber_angle_deg", None)


def angle_label(angle: float | None) -> str:
    if angle is None:
        return "no fibres"
    a = f"{angle:g}"
    return f"{a}°" if angle in (0.0, 90.0) else f"±{a}°"


def _legend(o: CaseOutcome, varying: dict[str, str]) -> str:
    """The fibre angle, plus any other varying parameter where it differs from the usual."""
    bits = [angle_label(fibre_angle(o.case))]
    for p, usual in varying.items():
        if p not in ANGLE_PATHS and p != "loading.tip" and repr(o.params.get(p)) != usual:
            bits.append(f"{p.rsplit('.', 1)[-1]}={o.params.get(p)}")
    return ", ".join(bits)


def _varying(outcomes: list[CaseOutcome]) -> dict[str, str]:
    """The parameters that differ among the outcomes -> their most common value (repr)."""
    paths = list(dict.fromkeys(p for o in outcomes for p in o.params))
    out = {}
    for p in paths:
        values = [repr(o.params.get(p)) for o in outcomes]
        if len(set(values)) > 1:
            out[p] = max(values, key=values.count)
    return out


# The unloaded state of every case, a point of its curve that the solver does not report as a
# step (it starts from it): (x key, y key) -> (x, y) there.
AT_REST = {
    ("voltage_V", "tip_ux_mm"): (0.0, 0.0),
    ("voltage_V", "tip_uz_mm"): (0.0, 0.0),
    ("voltage_V", "blocking_force_N"): (0.0, 0.0),
    ("stretch", "nominal_stress_MPa"): (1.0, 0.0),
    ("stretch", "force_N"): (1.0, 0.0),
}


def _series(o: CaseOutcome, x: str, y: str, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The (x, y * scale) points of a case's steps, from its unloaded state when it has one."""
    steps = [s for s in (o.result or {}).get("steps", []) if s.get(x) is not None]
    steps = [s for s in steps if s.get(y) is not None]
    xs = [float(s[x]) for s in steps]
    ys = [float(s[y]) * scale for s in steps]
    rest = AT_REST.get((x, y))
    if rest is not None and xs and xs[0] != rest[0]:
        xs.insert(0, rest[0])
        ys.insert(0, rest[1] * scale)
    return np.array(xs), np.array(ys)


def _sorted_by_angle(outcomes: list[CaseOutcome]) -> list[CaseOutcome]:
    def key(o: CaseOutcome) -> tuple[float, str]:
        a = fibre_angle(o.case)
        return (-1.0 if a is None else a, o.label)

    return sorted(outcomes, key=key)


def _figure(ncols: int = 1):
    from matplotlib.figure import Figure

    fig = Figure(figsize=((6.4 if ncols <= 2 else 4.2) * ncols, 4.6), layout="constrained")
    axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes


def _curves(ax, outcomes, x, y, *, xscale=1.0, yscale=1.0) -> int:
    varying = _varying(outcomes)
    n = 0
    for o in _sorted_by_angle(outcomes):
        xs, ys = _series(o, x, y, yscale)
        if not len(xs):
            continue
        style = "--o" if fibre_angle(o.case) is None else "-o"
        (line,) = ax.plot(xs * xscale, ys, style, ms=3, label=_legend(o, varying))
        if o.status == "limit_point":
            ax.plot(xs[-1:] * xscale, ys[-1:], "x", ms=9, mew=2, color=line.get_color())
        n += 1
    if n:
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", ncols=2 if n > 8 else 1)
    return n


def _vs_angle(ax, outcomes, y, scale) -> int:
    pts, refs = [], []
    for o in outcomes:
        xs, ys = _series(o, "voltage_V", y, scale)
        if len(xs):
            a = fibre_angle(o.case)
            (refs if a is None else pts).append((a, xs[-1], ys[-1], o))
    if len({a for a, *_ in pts}) < 3:
        return 0
    pts.sort(key=lambda t: t[0])
    volts = sorted({round(v) for _, v, *_ in pts})
    ax.plot([a for a, *_ in pts], [v for _, _, v, _ in pts], "-o", ms=4, label="fibres at ±θ")
    for (_, _, v, o), ls in zip(refs, ["--", ":", "-."] * len(refs), strict=False):
        ax.axhline(v, ls=ls, color="0.35", label=o.label)
    ax.set_xlabel("fibre angle θ (deg)")
    ax.set_ylabel("blocking force (mN)" if y == "blocking_force_N" else "tip deflection u_z (mm)")
    ax.set_xticks(np.arange(0, 91, 15))
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(f"at {', '.join(f'{v / 1000:g}' for v in volts)} kV", fontsize="medium")
    return len(pts)


def _tensile_overlay(ax, o: CaseOutcome, stretch_max: float, color) -> bool:
    try:
        from solver.homogeneous import uniaxial, uniaxial_eq47
    except ImportError:
        return False
    lam = np.linspace(1.0, stretch_max, 60)
    mat = o.case.material.build()
    exact = np.asarray(uniaxial(mat, stretch=lam).nominal_stress)
    ax.plot(lam, exact, "--", color="0.3", lw=1, label="homogeneous uniaxial (exact)")
    eq47 = np.asarray(uniaxial_eq47(mat, stretch=lam))
    ax.plot(lam, eq47, ":", color="0.3", lw=1.5, label="paper Eq. 47")
    return True


def _tensile(axes, outcomes: list[CaseOutcome]) -> int:
    """One panel per case (the stresses of 0 and 45 degrees differ a hundredfold)."""
    varying = _varying(outcomes)
    has_steps = [len(_series(o, "stretch", "nominal_stress_MPa")[0]) > 0 for o in outcomes]
    drawn = _sorted_by_angle([o for o, ok in zip(outcomes, has_steps, strict=True) if ok])
    overlay = True
    for ax, o in zip(axes, drawn, strict=False):
        xs, ys = _series(o, "stretch", "nominal_stress_MPa")
        (line,) = ax.plot(xs, ys, "-o", ms=3, label="FE, gauge section")
        overlay = _tensile_overlay(ax, o, float(xs.max()), line.get_color()) and overlay
        ax.set(xlabel="gauge stretch λ", ylabel="nominal stress P11 (MPa)")
        ax.set_title(_legend(o, varying), fontsize="medium")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    if drawn and not overlay:
        axes[0].annotate(
            "homogeneous curves not shown: solver.homogeneous is not available",
            (0.02, 0.02),
            xycoords="figure fraction",
            fontsize="small",
        )
    return len(drawn)


def write_plots(outcomes: Iterable[CaseOutcome], out_dir: str | Path, name: str = "") -> list[Path]:
    """Write every plot that the outcomes support into ``out_dir``; returns the files."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    outcomes = [o for o in outcomes if o.result is not None]
    bilayer = [o for o in outcomes if o.case.problem == "bilayer"]
    by = {
        "free": [o for o in bilayer if o.case.loading.tip == "free"],
        "blocked": [o for o in bilayer if o.case.loading.tip == "blocked"],
        "pure_shear": [o for o in outcomes if o.case.problem == "pure_shear"],
        "tensile": [o for o in outcomes if o.case.problem == "tensile"],
    }
    free, blocked = by["free"], by["blocked"]
    kv = "voltage (kV)"

    def deflection(az, ax) -> int:
        n = _curves(az, free, "voltage_V", "tip_uz_mm", xscale=1e-3)
        _curves(ax, free, "voltage_V", "tip_ux_mm", xscale=1e-3)
        az.set(xlabel=kv, ylabel="tip deflection u_z (mm)")
        ax.set(xlabel=kv, ylabel="tip displacement u_x (mm)")
        return n

    def force(ax) -> int:
        ax.set(xlabel=kv, ylabel="blocking force (mN)")
        return _curves(ax, blocked, "voltage_V", "blocking_force_N", xscale=1e-3, yscale=1e3)

    def stretch(ax) -> int:
        ax.set(xlabel=kv, ylabel="vertical stretch λ1 (clamp separation / H)")
        return _curves(ax, by["pure_shear"], "voltage_V", "stretch_vertical", xscale=1e-3)

    def tensile(*axes) -> int:
        return _tensile(axes, by["tensile"])

    plots = [
        (
            "tip-deflection-vs-voltage",
            "free bilayer, tip at (L, W/2, passive thickness)",
            deflection,
        ),
        (
            "tip-deflection-vs-angle",
            "tip deflection against fibre angle",
            lambda ax: _vs_angle(ax, free, "tip_uz_mm", 1.0),
        ),
        ("blocking-force-vs-voltage", "blocked bilayer, Z reaction on the tip face", force),
        (
            "blocking-force-vs-angle",
            "blocking force against fibre angle",
            lambda ax: _vs_angle(ax, blocked, "blocking_force_N", 1e3),
        ),
        ("pure-shear-stretch-vs-voltage", "VHB 4905 pure shear under a dead load", stretch),
        ("tensile-stress-vs-stretch", "tensile tests of the fibre specimens", tensile),
    ]
    written: list[Path] = []
    for stem, title, draw in plots:
        ncols = len(by["tensile"]) if draw is tensile else draw.__code__.co_argcount
        fig, axes = _figure(max(ncols, 1))
        if draw(*axes):
            fig.suptitle(f"{name}: {title}" if name else title)
            fig.savefig(out_dir / f"{stem}.png", dpi=120)
            written.append(out_dir / f"{stem}.png")
    return written
