"""Accuracy of the time step control (not a test): the three cases docs/viscoelasticity.md
calibrates the default ``time_rtol`` on, each against an independent or a much finer answer.

    python benchmarks/visco_accuracy.py film   [--runs exponential:1e-3,shutov:4e-4,...]
    python benchmarks/visco_accuracy.py ramp   [--runs ...]
    python benchmarks/visco_accuracy.py b3a    [--runs ...] [--reference exponential:2e-6]
    python benchmarks/visco_accuracy.py fold   [--runs ...]

- film: the issue's free film (one branch mu_B = 26.06/15.36 mu_A, K = 1e5 mu_A), a step field
  E = 0.5 sqrt(mu_A/eps) held 10 tau, reports every tau: the stroke (stretch - 1) against the
  issue's ODE numbers at tau, 5 tau and 10 tau.
- ramp: the same film with the field ramped over tau and held 2 tau (reports every 0.2 tau):
  the stroke against solve_ivp on the film's ODE with the field of the time.
- b3a: the B3a-size case of benchmarks/visco_speed.py: the tip deflection at every report
  against a run at a tight tolerance (``--reference``).
- fold: the film at E = 0.8 sqrt(mu_A/eps): the time of the fold in time (delayed pull-in)
  against the ODE's.

A run is ``update:time_rtol``. The film cases and their ODE references are the helpers of
tests/solver/test_viscoelastic*.py (imported from there). Prints one line per run: time steps
(rejected, failed), tangents, residuals and the errors.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

DEFAULT_RUNS = ",".join(
    [*(f"exponential:{r}" for r in ("1e-2", "3e-3", "2e-3", "1e-3", "4e-4")), "shutov:4e-4"]
)


def _solve(case: dict, update: str, rtol: float) -> dict:
    from frde.solver.run import solve_case

    for m in ("material", "active", "passive"):
        if m in case:
            case[m]["branch_update"] = update
    case["solver"] = {**case.get("solver", {}), "time_rtol": rtol}
    return solve_case(case)


def _work(res: dict) -> str:
    w = res["provenance"]["work"]
    return (
        f"{w.get('time_steps', 0)} steps ({w.get('time_steps_rejected', 0)} rejected, "
        f"{w.get('time_steps_failed', 0)} failed), {w['tangent_assemblies']} tangents, "
        f"{w['residual_assemblies']} residuals"
    )


def film(update: str, rtol: float) -> str:
    from tests.solver.test_viscoelastic_fem import ISSUE, _film_case

    res = _solve(_film_case(0.5, 10.0), update, rtol)
    got = {round(s["time_s"], 9): s["stretch_in_plane"] for s in res["steps"]}
    errs = "  ".join(
        f"{t:g} tau {100 * (got[t] - ref) / (ref - 1):+.4f} %" for t, ref in ISSUE.items()
    )
    return f"{_work(res)}; stroke error {errs}"


def ramp(update: str, rtol: float) -> str:
    from scipy.integrate import solve_ivp

    from tests.solver.test_viscoelastic import _film_stretch
    from tests.solver.test_viscoelastic_fem import RATIO, _film_case

    case = _film_case(0.5, None, increments=15, waveform=[[0, 0], [1, 1], [3, 1]])
    res = _solve(case, update, rtol)
    t = np.array([s["time_s"] for s in res["steps"]])

    def rhs(ts, y):
        lam = _film_stretch(y[0], 0.5 * min(ts, 1.0), RATIO)
        return [(lam**2 - y[0] ** 3 / lam**4) / 3.0]

    sol = solve_ivp(rhs, (0, 3), [1.0], t_eval=t, rtol=1e-11, atol=1e-13, max_step=0.01)
    ref = np.array(
        [_film_stretch(w, 0.5 * min(ti, 1.0), RATIO) for w, ti in zip(sol.y[0], t, strict=True)]
    )
    err = 100 * (np.array([s["stretch_in_plane"] for s in res["steps"]]) - ref) / (ref - 1)
    i = int(np.argmax(np.abs(err)))
    return f"{_work(res)}; largest stroke error {err[i]:+.4f} % at {t[i]:.2f} tau"


def _b3a_tips(update: str, rtol: float) -> tuple[dict, dict]:
    from visco_speed import case

    res = _solve(case("visco"), update, rtol)
    return res, {round(s["time_s"], 9): s["tip_uz_mm"] for s in res["steps"]}


def fold(update: str, rtol: float) -> str:
    from tests.solver.test_viscoelastic import _fold_time_ode
    from tests.solver.test_viscoelastic_fem import _film_case

    t_fold, _lam = _fold_time_ode(0.8)
    res = _solve(_film_case(0.8, 8.0), update, rtol)
    t = res["limit_points"][0]["time_s"] if res["limit_points"] else float("nan")
    return (
        f"{_work(res)}; {res['status']} at {t:.4f} tau (ODE {t_fold:.4f}: "
        f"{100 * (t - t_fold) / t_fold:+.3f} %)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", choices=["film", "ramp", "b3a", "fold"])
    ap.add_argument("--runs", default=DEFAULT_RUNS)
    ap.add_argument("--reference", default="exponential:2e-6", help="b3a: the tight run")
    args = ap.parse_args()
    runs = [(u, float(r)) for u, r in (x.split(":") for x in args.runs.split(","))]
    if args.case == "b3a":
        u, r = args.reference.split(":")
        res, ref = _b3a_tips(u, float(r))
        print(f"reference {args.reference}: {_work(res)}", flush=True)
    for update, rtol in runs:
        if args.case == "b3a":
            res, tips = _b3a_tips(update, rtol)
            err = {t: 100 * (v - ref[t]) / abs(ref[t]) for t, v in tips.items() if t > 0}
            worst = max(err, key=lambda t: abs(err[t]))
            line = (
                f"{_work(res)}; largest tip error {err[worst]:+.4f} % at {worst:.3g} s, "
                f"{err[max(err)]:+.4f} % at {max(err):g} s"
            )
        else:
            line = {"film": film, "ramp": ramp, "fold": fold}[args.case](update, rtol)
        print(f"{update} {rtol:g}: {line}", flush=True)


if __name__ == "__main__":
    main()
