"""Why a time step of the thin bilayer needs a fresh tangent (not a test; docs/dynamics.md,
"Cost"): the B3 bilayer without fibres under the resonant sine drive of
benchmarks/transient_speed.py (lam = sin(pi f1 t), 400 V), integrated to step ``--step``;
there it prints, for that step from the converged state before it:

- how far the constant-acceleration predictor lies from the converged state (max |w - w*|,
  mm) and its residual against the force scale;
- the correction that the previous step's factorization gives for the predictor's residual
  against the one of a fresh tangent at the predictor (max |dw|, mm);
- pure Newton from the predictor (a fresh tangent every iteration): the residual norms (N).

    python benchmarks/transient_newton.py [--step 40] [--coarse] [--voltage 400]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from transient_speed import case  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=int, default=40)
    ap.add_argument("--coarse", action="store_true")
    ap.add_argument("--voltage", type=float, default=400.0)
    args = ap.parse_args()
    from frde.solver.fem.stepping import dynamic
    from frde.solver.run import solve_case

    modes = case(0.0, 0, args.coarse, None)
    modes.update(modes={"count": 1}, loading={"voltage_V": 0.0, "increments": 1})
    f1 = solve_case(modes)["steps"][-1]["frequency_1_Hz"]
    newton = dynamic._Integrator._newton
    seen = {"n": 0}

    def probe(self, q, v, a, t, dt, predict=True):
        seen["n"] += 1
        if seen["n"] != args.step:
            return newton(self, q, v, a, t, dt, predict)
        lam = self.tl.factor(t + (1.0 - self.af) * dt)
        w = q + (1.0 - self.af) * (dt * v + 0.5 * dt * dt * a)

        def residual(w):
            kin = self._kinematics(w, q, v, a, dt)
            rr, _r, r_abs, uf, f_in = self._residual(w, lam, kin)
            fref = max(np.linalg.norm(self.dm.reduce(r_abs)), np.linalg.norm(f_in))
            return rr, uf, fref

        rr, uf, fref = residual(w)
        # before any new factorization: a solve uses its handle's latest one (PARDISO)
        dw_old = None if self.lu is None else self.system.back_substitute(self.lu, -rr)
        out = newton(self, q, v, a, t, dt, predict)
        w_star = out[1]
        print(f"step {seen['n']} at t = {t:.4g} s, dt = {dt:.4g} s, max |u| = "
              f"{np.abs(uf).max():.4g} mm, converged: {out[0]}")  # fmt: skip
        print(f"predictor: max |w - w*| = {np.abs(w - w_star).max():.3e} mm, "
              f"residual {np.linalg.norm(rr):.3e} N = {np.linalg.norm(rr) / fref:.2f} of the "
              "force scale")  # fmt: skip
        if dw_old is not None:
            print(f"correction with the previous step's factorization: max |dw| = "
                  f"{np.abs(dw_old).max():.3e} mm")  # fmt: skip
        norms = []
        for k in range(5):
            rr, uf, _ = residual(w)
            norms.append(np.linalg.norm(rr))
            self._factor(uf, lam, dt)
            dw = self.system.back_substitute(self.lu, -rr)
            if k == 0:
                print(f"correction with a fresh tangent at the predictor: max |dw| = "
                      f"{np.abs(dw).max():.3e} mm")  # fmt: skip
            w = w + dw
        print("pure Newton from the predictor, residual (N):", " ".join(f"{x:.2e}" for x in norms))
        self.lu = None
        return out

    dynamic._Integrator._newton = probe
    solve_case(case(args.voltage, args.step / 30 + 1, args.coarse, f1, drive="sine"))


if __name__ == "__main__":
    main()
