"""The study plots (PNG, matplotlib's Agg canvas; no pyplot state, safe in any process).

Which plots appear depends on what the study's cases are:

- bilayer, free tip: ``tip-deflection-vs-voltage.png`` (u_z and u_x of the tip, one line per
  case, labelled by fibre angle);
- bilayer, blocked tip: ``blocking-force-vs-voltage.png``;
- bilayer with three or more fibre angles: ``tip-deflection-vs-angle.png`` and/or
  ``blocking-force-vs-angle.png`` at each case's highest reported voltage (no-fibre cases as
  dashed horizontal lines);
- bilayer with three or more electrode lengths (``geometry.electrode_length_mm``, absent =
  the whole length): ``tip-deflection-vs-electrode-length.png`` and/or
  ``blocking-force-vs-electrode-length.png`` at each case's highest reported voltage, one
  line per fibre angle (and electric model, when both occur);
- pure shear: ``pure-shear-stretch-vs-voltage.png``;
- tensile: ``tensile-stress-vs-stretch.png``, one panel per angle: the FE gauge stress beside
  the exact homogeneous uniaxial state and the paper's Eq. 47 (from ``solver.homogeneous``;
  that overlay is left out, and the plot says so, when the module is not available).
- film: ``film-field-vs-stretch.png`` (nominal field against the in-plane stretch, every
  traced curve over the homogeneous one, limit points starred) and
  ``pull-in-vs-fibre-angle.png`` (the critical nominal field and stretch against the fibre
  angle, one colour per pre-stretch: FE limit points as markers, ``solver.homogeneous.pull_in``
  as lines, the no-fibre cases as horizontal lines; a case whose field rises with no peak is
  an ``x`` on the axis).

- a sine drive ([dynamics], ``loading.waveform = {kind = "sine", ...}``):
  ``amplitude-vs-frequency.png``, each case's ``amplitude_KEY`` (its last step: the last
  period's amplitude) against its drive frequency (a frequency-response curve);
- time loading (steps with ``time_s``): ``tip-deflection-vs-time.png``,
  ``blocking-force-vs-time.png`` (bilayer) and ``film-stretch-vs-time.png`` (film): creep and
  relaxation curves against time.

Only cases with at least one reported step are drawn; a curve that ended at a limit point is
marked with an ``x`` at its last step.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from frde.studies.results import CaseOutcome

ANGLE_PATHS = ("active.fiber_angle_deg", "material.fiber_angle_deg")


def fiber_angle(case: Any) -> float | None:
    spec = getattr(case, "active", None) or getattr(case, "material", None)
    return getattr(spec, "fiber_angle_deg", None)


def angle_label(angle: float | None) -> str:
    if angle is None:
        return "no fibres"
    a = f"{angle:g}"
    return f"{a}°" if angle in (0.0, 90.0) else f"±{a}°"


def _legend(o: CaseOutcome, varying: dict[str, str | None]) -> str:
    """The fibre angle, plus any other varying parameter where it differs from the usual
    (every case shows a swept parameter that has no usual value)."""
    bits = [angle_label(fiber_angle(o.case))]
    for p, usual in varying.items():
        if p not in ANGLE_PATHS and p != "loading.tip" and repr(o.params.get(p)) != usual:
            bits.append(f"{p.rsplit('.', 1)[-1]}={o.params.get(p)}")
    return ", ".join(bits)


def _varying(outcomes: list[CaseOutcome]) -> dict[str, str | None]:
    """The parameters that differ among the outcomes -> their most common value (repr), or
    None for a swept axis (more than two values, none more common than the others)."""
    paths = list(dict.fromkeys(p for o in outcomes for p in o.params))
    out: dict[str, str | None] = {}
    for p in paths:
        values = [repr(o.params.get(p)) for o in outcomes]
        distinct = set(values)
        if len(distinct) > 1:
            usual = max(values, key=values.count)
            swept = len(distinct) > 2 and values.count(usual) == len(values) // len(distinct)
            out[p] = None if swept else usual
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
    """By fibre angle (no fibres first), electrode length, then the numeric values of the
    swept parameters (7600 V before 11400 V, which a sort of the labels reverses)."""

    def number(v: Any) -> tuple[int, float, str]:
        try:
            return (0, float(v), "")
        except (TypeError, ValueError):
            return (1, 0.0, str(v))

    def key(o: CaseOutcome) -> tuple:
        a = fiber_angle(o.case)
        swept = tuple(number(o.params[k]) for k in sorted(o.params))
        return (-1.0 if a is None else a, electrode_length(o.case) or 0.0, swept, o.label)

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
        style = "--o" if fiber_angle(o.case) is None else "-o"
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
            a = fiber_angle(o.case)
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


def electrode_length(case: Any) -> float | None:
    """A bilayer's electrode length (mm): absent means the whole length."""
    g = getattr(case, "geometry", None)
    if g is None or not hasattr(g, "electrode_length_mm"):
        return None
    return g.electrode_length_mm if g.electrode_length_mm is not None else g.length_mm


def _vs_electrode(ax, outcomes, y, scale) -> int:
    """y at each case's highest voltage against the electrode length, a line per fibre angle
    (and per electric model when the outcomes have both)."""
    models = {getattr(o.case, "electric", None) and o.case.electric.model for o in outcomes}
    series: dict[str, list[tuple[float, float, float]]] = {}
    for o in outcomes:
        xs, ys = _series(o, "voltage_V", y, scale)
        le = electrode_length(o.case)
        if len(xs) and le is not None:
            label = angle_label(fiber_angle(o.case))
            if len(models) > 1:
                label += f", {o.case.electric.model}"
            series.setdefault(label, []).append((le, xs[-1], ys[-1]))
    if max((len({p[0] for p in pts}) for pts in series.values()), default=0) < 3:
        return 0
    volts = sorted({round(v) for pts in series.values() for _, v, _ in pts})
    for label, pts in sorted(series.items()):
        pts.sort()
        ax.plot([p[0] for p in pts], [p[2] for p in pts], "-o", ms=4, label=label)
    ax.set_xlabel("electrode length from the clamp (mm)")
    ax.set_ylabel("blocking force (mN)" if y == "blocking_force_N" else "tip deflection u_z (mm)")
    ax.set_xlim(left=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(f"at {', '.join(f'{v / 1000:g}' for v in volts)} kV", fontsize="medium")
    return sum(len(p) for p in series.values())


def _tensile_overlay(ax, o: CaseOutcome, stretch_max: float, color) -> bool:
    try:
        from frde.solver.homogeneous import uniaxial, uniaxial_eq47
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


def _mesh_outputs(outcomes: list[CaseOutcome]) -> list[str]:
    """The step outputs of mesh cases: each point's u_z, then each reaction (file order)."""
    keys: list[str] = []
    for o in outcomes:
        for s in (o.result or {}).get("steps", [])[:1]:
            keys += [k for k in s if (k.endswith("_uz_mm") or k.endswith("_N")) and k not in keys]
    return keys


def _load_key(outcomes: list[CaseOutcome]) -> str:
    volt = any(s.get("voltage_V") for o in outcomes for s in (o.result or {}).get("steps", []))
    return "voltage_V" if volt else "load_factor"


def _mesh_plots(outcomes: list[CaseOutcome], out_dir: Path, name: str) -> list[Path]:
    """Mesh cases: every output against the load, one line per case; and, for each swept
    number, every output at the full load against it, one line per value of the others."""
    keys = _mesh_outputs(outcomes)
    if not outcomes or not keys:
        return []
    load = _load_key(outcomes)
    xlabel, xscale = ("voltage (kV)", 1e-3) if load == "voltage_V" else ("load factor", 1.0)
    written = []
    fig, axes = _figure(len(keys))
    for ax, key in zip(axes, keys, strict=True):
        for o in outcomes:
            xs, ys = _series(o, load, key)
            if len(xs):
                xs, ys = np.concatenate([[0.0], xs]), np.concatenate([[0.0], ys])
                ax.plot(xs * xscale, ys, "-o", ms=3, label=o.label)
        ax.set(xlabel=xlabel, ylabel=key)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle(f"{name}: outputs against the load" if name else "outputs against the load")
    fig.savefig(out_dir / "outputs-vs-load.png", dpi=120)
    written.append(out_dir / "outputs-vs-load.png")
    varying = _varying(outcomes)
    for p in varying:
        have = [o for o in outcomes if o.params.get(p) is not None]
        if len(have) < 2 or not all(isinstance(o.params[p], int | float) for o in have):
            continue
        others = [q for q in varying if q != p]
        groups: dict[str, list[CaseOutcome]] = {}
        for o in have:
            label = ", ".join(f"{q.rsplit('.', 1)[-1]}={_fmt_param(o.params.get(q))}"
                              for q in others)  # fmt: skip
            groups.setdefault(label or "cases", []).append(o)
        fig, axes = _figure(len(keys))
        for ax, key in zip(axes, keys, strict=True):
            for label, group in groups.items():
                pts = sorted((float(o.params[p]), o.result["steps"][-1][key]) for o in group
                             if o.result.get("steps") and o.result["steps"][-1].get(key)
                             is not None)  # fmt: skip
                if pts:
                    ax.plot(*zip(*pts, strict=True), "-o", ms=4, label=label)
            ax.set(xlabel=p.rsplit(".", 1)[-1], ylabel=f"{key} at full load")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize="small")
        short = p.rsplit(".", 1)[-1].replace("_", "-")
        fig.suptitle(f"{name}: outputs against {p}" if name else f"outputs against {p}")
        fig.savefig(out_dir / f"outputs-vs-{short}.png", dpi=120)
        written.append(out_dir / f"outputs-vs-{short}.png")
    return written


def _fmt_param(v: Any) -> str:
    return "none" if v is None else f"{v:g}" if isinstance(v, float) else str(v)


def _prestretch(o: CaseOutcome) -> float:
    return float(o.case.prestretch.biaxial)


def _film_curves(ax, outcomes: list[CaseOutcome]) -> int:
    """Nominal field (kV/mm) against the in-plane stretch: FE steps, limit points, and the
    homogeneous curve of each case (``solver.homogeneous.biaxial_field``)."""
    if not outcomes:
        return 0
    from frde.solver.homogeneous import biaxial_field

    varying = _varying(outcomes)
    n = 0
    for o in _sorted_by_angle(outcomes):
        xs, ys = _series(o, "stretch_in_plane", "field_V_per_mm", 1e-3)
        if not len(xs):
            continue
        order = np.argsort(xs)
        label = _legend(o, varying)
        if "prestretch.biaxial" not in varying:
            label = f"{label}, pre-stretch {_prestretch(o):g}"
        (line,) = ax.plot(xs[order], ys[order], "o", ms=3, label=label)
        grid = np.linspace(_prestretch(o), float(xs.max()), 120)[1:]
        e_hom = biaxial_field(o.case.material.build(), grid, _prestretch(o))[0] * 1e-3
        ax.plot(grid, e_hom, "-", lw=0.8, color=line.get_color())
        for lp in (o.result or {}).get("limit_points", []):
            ax.plot(
                lp["stretch_in_plane"],
                lp["field_V_per_mm"] * 1e-3,
                "*",
                ms=12,
                color=line.get_color(),
                mec="k",
            )
        n += 1
    if n:
        ax.set(xlabel="in-plane stretch λ", ylabel="nominal field V / T (kV/mm)")
        ax.set_xlim(right=min(ax.get_xlim()[1], 4.0))
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small", ncols=2 if n > 8 else 1)
        ax.set_title(
            "points: FE film; lines: homogeneous film; stars: limit points", fontsize="small"
        )
    return n


def _pull_in_map(ax_e, ax_s, outcomes: list[CaseOutcome]) -> int:
    """The critical nominal field and stretch against the fibre angle, per pre-stretch."""
    if not outcomes:
        return 0
    from frde.solver.homogeneous import pull_in
    from matplotlib import rcParams

    colours = rcParams["axes.prop_cycle"].by_key()["color"]
    pres = sorted({_prestretch(o) for o in outcomes})
    n = 0
    for i, ps in enumerate(pres):
        c = colours[i % len(colours)]
        group = [o for o in outcomes if _prestretch(o) == ps]
        fibered = sorted(
            (
                o
                for o in group
                if fiber_angle(o.case) is not None and o.case.material.k1_MPa is None
            ),
            key=lambda o: fiber_angle(o.case),
        )
        ang = np.array([fiber_angle(o.case) for o in fibered])
        hom = [
            pull_in(o.case.material.build(), prestretch=ps, stretch_max=max(4.0, 3 * ps))
            for o in fibered
        ]
        if len(ang) and any(np.isfinite(h.field_V_per_mm) for h in hom):
            e_hom = [h.field_V_per_mm * 1e-3 for h in hom]
            ax_e.plot(ang, e_hom, "-", color=c, lw=1, label=f"homogeneous, pre-stretch {ps:g}")
            ax_s.plot(ang, [h.stretch for h in hom], "-", color=c, lw=1)
        for o in group:
            lps = [lp for lp in (o.result or {}).get("limit_points", []) if lp["kind"] == "maximum"]
            a = fiber_angle(o.case)
            if a is None or o.case.material.k1_MPa is not None:  # the references: lines
                if lps:
                    ls = "--" if a is None else ":"
                    what = "no fibres" if a is None else o.label
                    h = pull_in(
                        o.case.material.build(), prestretch=ps, stretch_max=max(4.0, 3 * ps)
                    )
                    for ax, v in ((ax_e, h.field_V_per_mm * 1e-3), (ax_s, h.stretch)):
                        ax.axhline(v, ls="-", color=c, lw=3, alpha=0.25)
                    ax_e.axhline(
                        lps[0]["field_V_per_mm"] * 1e-3,
                        ls=ls,
                        color=c,
                        lw=1,
                        label=f"FE {what}, pre-stretch {ps:g}",
                    )
                    ax_s.axhline(lps[0]["stretch_in_plane"], ls=ls, color=c, lw=1)
                    n += 1
                continue
            if lps:
                ax_e.plot(a, lps[0]["field_V_per_mm"] * 1e-3, "o", color=c, mec="k")
                ax_s.plot(a, lps[0]["stretch_in_plane"], "o", color=c, mec="k")
            elif o.status == "completed":
                ax_e.plot(a, 0.0, "x", color=c, ms=8, mew=2, clip_on=False)
                ax_s.plot(a, 1.0, "x", color=c, ms=8, mew=2, clip_on=False)
            n += 1
    if n:
        ax_e.set(xlabel="fibre angle θ (deg)", ylabel="critical nominal field (kV/mm)")
        ax_s.set(xlabel="fibre angle θ (deg)", ylabel="critical in-plane stretch")
        for ax in (ax_e, ax_s):
            ax.set_xticks(np.arange(0, 91, 15))
            ax.grid(alpha=0.3)
        ax_e.set_ylim(bottom=0.0)
        ax_s.set_ylim(bottom=1.0)
        ax_e.legend(fontsize="x-small")
        ax_e.set_title(
            "markers, thin lines: FE limit points; wide pale lines: homogeneous;\n"
            "x: no pull-in (the field rises monotonically)",
            fontsize="small",
        )
    return n


def _frequencies(ax, outcomes: list[CaseOutcome]) -> int:
    """[modes]: each case's natural frequencies against the voltage, one colour per case and
    one line per mode (solid: the first), from the case's last step at its lowest voltage
    (the steps of a pre-stretch stage before it are all at 0 V)."""
    n = 0
    for o in outcomes:
        steps = (o.result or {}).get("steps", [])
        count = max((int(k.split("_")[1]) for s in steps[:1] for k in s
                     if re.fullmatch(r"frequency_\d+_Hz", k)), default=0)  # fmt: skip
        if not count or not any(s.get("voltage_V") is not None for s in steps):
            continue
        colour = f"C{n % 10}"
        for j in range(1, count + 1):
            xs, ys = _series(o, "voltage_V", f"frequency_{j}_Hz")
            if len(xs):  # from the last step at the lowest voltage (after a pre-stretch stage)
                start = len(xs) - 1 - int(np.argmin(xs[::-1]))
                xs, ys = xs[start:], ys[start:]
            ax.plot(xs * 1e-3, ys, "-o" if j == 1 else ":.", ms=3, color=colour,
                    label=o.label if j == 1 else None)  # fmt: skip
        n += 1
    if n:
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set(xlabel="voltage (kV)", ylabel="natural frequency (Hz; < 0: unstable)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    return n


def drive_frequency_Hz(case: Any) -> float | None:
    """The frequency of a case's sine drive (loading.waveform = {kind = "sine", ...})."""
    sine = getattr(getattr(case, "loading", None), "sine", None)
    return None if sine is None else float(sine.frequency_Hz)


def _amplitudes(ax, outcomes: list[CaseOutcome]) -> int:
    """[dynamics] under a sine drive: each case's last-period amplitudes (``amplitude_KEY``
    of its last step) against its drive frequency, one line per amplitude key and group of
    the other parameters (a frequency-response curve); a case that did not complete is left
    out (its amplitude is None)."""
    groups: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for o in outcomes:
        f = drive_frequency_Hz(o.case)
        steps = (o.result or {}).get("steps", [])
        if f is None or not steps:
            continue
        rest = ", ".join(
            f"{p.rsplit('.', 1)[-1]}={_fmt_param(v)}"
            for p, v in o.params.items()
            if p != "loading.waveform.frequency_Hz"
        )
        for k, v in steps[-1].items():
            if k.startswith("amplitude_") and isinstance(v, int | float):
                groups.setdefault((k.removeprefix("amplitude_"), rest), []).append((f, float(v)))
    for (key, rest), pts in sorted(groups.items()):
        pts.sort()
        xs, ys = np.array(pts).T
        ax.plot(xs, ys, "-o", ms=4, label=f"{key}{' (' + rest + ')' if rest else ''}")
    if groups:
        ax.set(xlabel="drive frequency (Hz)", ylabel="amplitude over the last period")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    return len(groups)


def write_plots(outcomes: Iterable[CaseOutcome], out_dir: str | Path, name: str = "") -> list[Path]:
    """Write every plot that the outcomes support into ``out_dir``; returns the files."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    outcomes = [o for o in outcomes if o.result is not None]
    of: dict[str, list[CaseOutcome]] = {}  # the outcomes per problem
    for o in outcomes:
        of.setdefault(o.case.problem, []).append(o)
    bilayer = of.get("bilayer", [])
    by = {
        "free": [o for o in bilayer if o.case.loading.tip == "free"],
        "blocked": [o for o in bilayer if o.case.loading.tip == "blocked"],
        "pure_shear": of.get("pure_shear", []),
        "tensile": of.get("tensile", []),
        "film": of.get("film", []),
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

    def timed(group: list[CaseOutcome]) -> list[CaseOutcome]:
        """The cases whose steps carry time_s (time loading, viscoelastic)."""
        return [o for o in group if any("time_s" in s for s in o.result.get("steps", []))]

    def against_time(group, y, label, yscale=1.0):
        def draw(ax) -> int:
            ax.set(xlabel="time (s)", ylabel=label)
            return _curves(ax, timed(group), "time_s", y, yscale=yscale)

        return draw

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
        (
            "tip-deflection-vs-electrode-length",
            "free bilayer: tip deflection",
            lambda ax: _vs_electrode(ax, free, "tip_uz_mm", 1.0),
        ),
        (
            "blocking-force-vs-electrode-length",
            "blocked bilayer: blocking force",
            lambda ax: _vs_electrode(ax, blocked, "blocking_force_N", 1e3),
        ),
        ("pure-shear-stretch-vs-voltage", "VHB 4905 pure shear under a dead load", stretch),
        ("tensile-stress-vs-stretch", "tensile tests of the fibre specimens", tensile),
        (
            "film-field-vs-stretch",
            "equal-biaxial film: voltage-controlled curves",
            lambda ax: _film_curves(ax, by["film"]),
        ),
        (
            "pull-in-vs-fibre-angle",
            "equal-biaxial film: pull-in against fibre angle and pre-stretch",
            lambda ax_e, ax_s: _pull_in_map(ax_e, ax_s, by["film"]),
        ),
        (
            "frequencies-vs-voltage",
            "natural frequencies about the loaded state ([modes])",
            lambda ax: _frequencies(ax, outcomes),
        ),
        (
            "amplitude-vs-frequency",
            "frequency response (sine drive)",
            lambda ax: _amplitudes(ax, outcomes),
        ),
    ]
    plots += [
        ("tip-deflection-vs-time", "free bilayer: creep of the tip",
         against_time(free, "tip_uz_mm", "tip deflection u_z (mm)")),
        ("blocking-force-vs-time", "blocked bilayer: relaxation of the blocking force",
         against_time(blocked, "blocking_force_N", "blocking force (mN)", 1e3)),
        ("film-stretch-vs-time", "equal-biaxial film: creep of the in-plane stretch",
         against_time(by["film"], "stretch_in_plane", "in-plane stretch")),
    ]  # fmt: skip
    written: list[Path] = []
    for stem, title, draw in plots:
        ncols = len(by["tensile"]) if draw is tensile else draw.__code__.co_argcount
        fig, axes = _figure(max(ncols, 1))
        if draw(*axes):
            fig.suptitle(f"{name}: {title}" if name else title)
            fig.savefig(out_dir / f"{stem}.png", dpi=120)
            written.append(out_dir / f"{stem}.png")
    written += _mesh_plots(of.get("mesh", []), out_dir, name)
    return written
