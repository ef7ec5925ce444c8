"""Arc-length continuation of a load-driven stage: the load factor lam becomes an unknown.

Each step solves R(q, lam) = 0 together with the constraint that the step from the last
converged state (q_c, lam_c) has the length ds in the scaled norm

    w ||q - q_c||^2 + (lam - lam_c)^2 = ds^2,   w = 1 / u_ref^2

(Crisfield's arc length; ``u_ref`` = ||dq|| / dlam of the first step, so the displacement and
load parts of that step weigh the same; once the structure softens the displacement part
dominates and the constraint acts like Crisfield's cylindrical one). The predictor is the
oriented tangent of the path (K t = -dR/dlam) times ds; each Newton iteration
(``solver.fem.system.StageSystem.newton`` with this constraint) takes the two back-substitutions
dq_r = -K^-1 R, dq_t = -K^-1 dR/dlam and the root dlam of the quadratic constraint whose new
increment makes the smaller angle with the increment so far. A failed step is cut
(``NewtonOptions.cut``), as is one whose increment points against the predictor (the
corrector went back along the path); an easy one grows (``grow``, up to 100 times the first
step), and the load change of a step stays within one report interval.

Load factor: the stage's own lam, for a field stage the voltage scale V / V_max. The field
enters the energy squared, so the path is even in lam: q(lam) = q0 + a lam^2 + ..., smooth
through lam = 0 (the field reversed is the same state). Its square, the natural "load" of
the energy, would give a path with a non-zero slope at 0 but no meaning below 0 (an imaginary
voltage); in lam the path stays physical on both sides and the reported voltage is the
unknown itself.

Limit points: the oriented tangent's load component g = dlam/ds changes sign at each limit
point (a maximum or a minimum of the load along the path). A sign change between two
converged states is refined by Brent's method on the length of a step from the first of
them (each trial is one arc-length step and one tangent), to where g = 0.

Reports: the stage reports at the equally spaced levels k / n_reports that the path passes
through, in either direction; each is landed on exactly by a fixed-lam Newton solve from the
interpolated step, so a monotonic path gives the same reports as the adaptive stepping. The
stage ends when lam reaches 1, returns to 0, or after ``max_steps`` steps (or when the path
comes back to a limit point it passed: a closed branch, seen where bifurcations lie close to
a fold).
"""

from __future__ import annotations

import logging

import numpy as np
from frde.solver.fem.assembly import NonPositiveJacobian
from frde.solver.fem.stage import StageOutcome
from frde.solver.fem.stepping.run import SolveRun
from frde.solver.fem.system import StageSystem

log = logging.getLogger("frde.continuation")

DS_GROWTH_MAX = 100.0  # a step may grow to this many times the first one


class ArcLengthSphere:
    """The constraint w ||q - q0||^2 + (lam - lam0)^2 = ds^2 for ``StageSystem.newton``."""

    def __init__(self, q0: np.ndarray, lam0: float, w: float, ds: float, direction):
        self.q0, self.lam0, self.w, self.ds = q0, lam0, w, ds
        self.direction = direction  # (dq, dlam): the predictor's direction

    def violation(self, q, lam) -> float:
        """|w ||q - q0||^2 + (lam - lam0)^2 - ds^2| / ds^2 (-)."""
        d = q - self.q0
        return abs(self.w * (d @ d) + (lam - self.lam0) ** 2 - self.ds**2) / self.ds**2

    def correct(self, q, lam, dq_r, dq_t) -> float | None:
        """The load correction dlam putting q + dq_r + dlam dq_t, lam + dlam on the sphere:
        of the two roots, the one whose new increment is closest in direction to the
        increment before this correction (or to the predictor). Without a real root, the
        correction that brings the iterate closest to the sphere. None: not finite."""
        w = self.w
        a0 = q - self.q0 + dq_r
        dl = lam - self.lam0
        a = w * (dq_t @ dq_t) + 1.0
        b = 2.0 * (w * (dq_t @ a0) + dl)
        c = w * (a0 @ a0) + dl * dl - self.ds**2
        disc = b * b - 4.0 * a * c
        if not np.isfinite(disc):
            return None
        if disc < 0.0:  # no real root: the point of the line closest to the sphere; the
            return -b / (2 * a)  # next iterations (and the convergence test) restore it
        sq = np.sqrt(disc)
        roots = ((-b + sq) / (2 * a), (-b - sq) / (2 * a))
        ref_q, ref_l = q - self.q0, dl
        if w * (ref_q @ ref_q) + ref_l**2 <= 1e-24 * self.ds**2:
            ref_q, ref_l = self.direction

        def cosine(r):
            nq, nl = a0 + r * dq_t, dl + r
            return w * (nq @ ref_q) + nl * ref_l

        return max(roots, key=cosine)


def _tangent(system: StageSystem, q, lam, w, orient):
    """The unit tangent (dq, dlam) of the path at a converged state (scaled norm), oriented
    along ``orient`` = (dq, dlam); None if the tangent cannot be formed."""
    ctx = system.ctx
    try:
        _, _, Ke = ctx.assemble(system.state(q, lam), system.stage.field_scale(lam), forces=False)
        lu = system.factor(Ke)
        t = system.back_substitute(lu, -system.load_derivative(q, lam))
    except NonPositiveJacobian:
        return None
    if not np.all(np.isfinite(t)):
        return None
    norm = np.sqrt(w * (t @ t) + 1.0)
    tq, tl = t / norm, 1.0 / norm
    if w * (tq @ orient[0]) + tl * orient[1] < 0.0:
        tq, tl = -tq, -tl
    return tq, tl


def step(system: StageSystem, q: np.ndarray, run: SolveRun) -> StageOutcome:
    """Trace one load-driven stage by arc length (see the module docstring)."""
    opt, stage = system.ctx.opt, system.stage
    n = stage.n_reports
    base = 1.0 / n
    attempts = 0
    its_since = 0
    incs_since = 0

    def emit(q_, lam_):
        nonlocal its_since, incs_since
        run.emit(system.report(q_, lam_, its_since, incs_since))
        its_since = incs_since = 0

    # the first step: at fixed lam (the tangent at lam = 0 of a field stage is pure load)
    lam_c, q_c = 0.0, q
    dl = base
    while True:
        attempts += 1
        res = system.newton(q_c, dl)
        its_since += res.iterations
        if res.converged:
            break
        dl *= opt.cut
        if dl < opt.min_increment or attempts > opt.max_substeps:
            msg = f"stage {stage.name!r}: no first step converged ({res.reason})"
            return StageOutcome("failed", msg, q_c, lam_c)
    incs_since += 1
    dq0 = res.q - q_c
    u_ref = max(float(np.linalg.norm(dq0)) / dl, 1e-12 * system.ctx.length)
    w = 1.0 / u_ref**2
    ds0 = float(np.sqrt(w * (dq0 @ dq0) + dl * dl))
    ds, ds_max, ds_min = ds0, DS_GROWTH_MAX * ds0, opt.min_increment * ds0
    prev = (dq0, dl)
    q_c, lam_c = res.q, dl
    if abs(lam_c - base) < 1e-12:
        emit(q_c, lam_c)
        if lam_c >= 1.0 - 1e-12:  # one report interval: the first step reached the end
            return StageOutcome("completed", "", q_c, lam_c)
    tau = _tangent(system, q_c, lam_c, w, prev)
    if tau is None:
        return StageOutcome("failed", "no tangent after the first step", q_c, lam_c)
    steps = 1
    passed: list[tuple[np.ndarray, float]] = []  # the limit points of this stage

    while True:
        if abs(tau[1]) * ds > base:  # a step changes the load by one report interval at most
            ds = base / abs(tau[1])
        attempts += 1
        if attempts > opt.max_substeps:
            msg = f"more than {opt.max_substeps} arc-length attempts in stage {stage.name!r}"
            return StageOutcome("failed", msg, q_c, lam_c)
        q_p, lam_p = q_c + ds * tau[0], lam_c + ds * tau[1]
        res = system.newton(q_p, lam_p, ArcLengthSphere(q_c, lam_c, w, ds, tau))
        its_since += res.iterations
        tau_new = None
        if res.converged:
            inc = (res.q - q_c, res.lam - lam_c)
            if w * (inc[0] @ tau[0]) + inc[1] * tau[1] <= 0.0:  # went back along the path
                res.reason = "the corrector turned back along the path"
            else:
                tau_new = _tangent(system, res.q, res.lam, w, inc)
        if tau_new is None:
            ds *= opt.cut
            log.info("%s: arc-length step failed (%s); cut to %.3g", stage.name, res.reason, ds)
            if ds < ds_min:
                msg = (
                    f"arc length stopped at load factor {lam_c:.6g} of stage {stage.name!r}: "
                    f"the step fell below {opt.min_increment:g} of the first ({res.reason})"
                )
                return StageOutcome("failed", msg, q_c, lam_c)
            continue
        steps += 1
        incs_since += 1
        q_n, lam_n = res.q, res.lam
        log.info("%s: arc step %d to lam %.6g (%d its)", stage.name, steps, lam_n, res.iterations)
        # a limit point between the two states: refine where dlam/ds = 0
        if tau[1] * tau_new[1] < 0.0:
            lp = _refine_limit(system, q_c, lam_c, w, tau, ds, tau_new[1])
            if lp is None:  # the extremum of the cubic Hermite lam(s), q interpolated
                lp = _hermite_limit(q_c, lam_c, tau[1], q_n, lam_n, tau_new[1], ds)
            if lp is not None and any(
                abs(lp[1] - old[1]) <= 1e-9
                and np.sqrt(w) * np.linalg.norm(lp[0] - old[0]) <= 1e-6 * ds0
                for old in passed
            ):
                msg = (
                    f"the path came back to a limit point it had passed (load factor {lp[1]:.6g}"
                    f" of stage {stage.name!r}): a closed branch between bifurcations; stopped"
                )
                return StageOutcome("completed", msg, q_n, lam_n, stop=True)
            if lp is not None:
                passed.append(lp)
                rep = system.report(lp[0], lp[1], 0, 0)
                run.limit_points.append(rep)
                kind = "maximum" if tau[1] > 0 else "minimum"
                rep.values = {**rep.values, "limit_kind": kind}
                log.info("%s: limit point (%s) at lam %.9g", stage.name, kind, lp[1])
        # the report levels this step passed through, in path order
        all_levels = [k * base for k in range(1, n + 1)]
        if lam_n > lam_c:
            levels = [v for v in all_levels if lam_c + 1e-12 < v <= lam_n + 1e-12]
        else:
            levels = [v for v in reversed(all_levels) if lam_n - 1e-12 <= v < lam_c - 1e-12]
        for lev in levels:
            s = (lev - lam_c) / (lam_n - lam_c)
            q_i = q_c + s * (q_n - q_c)
            near = q_n if abs(lev - lam_n) < abs(lev - lam_c) else q_c
            for q_start in (q_i, near):  # the interpolated step, else its nearer end
                land = system.newton(q_start, lev)
                its_since += land.iterations
                on_step = np.sqrt(w) * np.linalg.norm(land.q - q_i) <= ds
                if land.converged and on_step:
                    break
            if land.converged and on_step:
                emit(land.q, lev)
                if lev >= 1.0 - 1e-12:
                    return StageOutcome("completed", "", land.q, lev)
            else:
                log.warning("%s: could not land on load factor %.6g", stage.name, lev)
        if lam_n >= 1.0:  # passed 1 but could not land on it
            return StageOutcome("completed", "", q_n, lam_n)
        if lam_n <= 0.0:
            msg = (
                f"the path returned to zero load after {len(run.limit_points)} limit point(s) "
                f"in stage {stage.name!r}"
            )
            return StageOutcome("completed", msg, q_n, lam_n, stop=True)
        if steps >= opt.max_steps:
            msg = (
                f"stopped after max_steps = {opt.max_steps} arc-length steps at load factor "
                f"{lam_n:.6g} of stage {stage.name!r}"
            )
            return StageOutcome("completed", msg, q_n, lam_n, stop=True)
        if res.iterations <= opt.easy_iterations:
            ds = min(ds * opt.grow, ds_max)
        q_c, lam_c, tau = q_n, lam_n, tau_new


def _hermite_limit(q0, lam0, g0, q1, lam1, g1, ds):
    """The extremum of the cubic Hermite interpolant of lam(s) on [0, ds] with end slopes
    g0, g1 (of opposite signs); q linear in s. Returns (q, lam)."""
    # lam(s) = lam0 + g0 s + c2 s^2 + c3 s^3
    c2 = (3 * (lam1 - lam0) / ds - 2 * g0 - g1) / ds
    c3 = (g0 + g1 - 2 * (lam1 - lam0) / ds) / ds**2
    roots = np.roots([3 * c3, 2 * c2, g0]) if abs(c3) > 0 else np.array([-g0 / (2 * c2)])
    roots = [r.real for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and 0 <= r.real <= ds]
    if not roots:
        return None
    s = roots[0]
    return q0 + (s / ds) * (q1 - q0), lam0 + g0 * s + c2 * s**2 + c3 * s**3


def _refine_limit(system, q_c, lam_c, w, tau, ds, g_end):
    """The state where the oriented tangent's load component vanishes, between (q_c, lam_c)
    (component tau[1]) and the end of a step of length ds (component g_end): Brent's method
    on the step length. Returns (q, lam) or None if a trial step fails."""
    found: dict[float, tuple[np.ndarray, float]] = {}

    def g(s: float) -> float:
        if s == 0.0:
            return tau[1]
        if s == ds:
            return g_end
        res = system.newton(
            q_c + s * tau[0], lam_c + s * tau[1], ArcLengthSphere(q_c, lam_c, w, s, tau)
        )
        if not res.converged:
            raise ArithmeticError(res.reason)
        t = _tangent(system, res.q, res.lam, w, (res.q - q_c, res.lam - lam_c))
        if t is None:
            raise ArithmeticError("no tangent")
        found[s] = (res.q, res.lam)
        return t[1]

    from scipy.optimize import brentq  # here only: scipy.optimize costs ~0.1 s to import

    try:
        s_star = brentq(g, 0.0, ds, xtol=1e-13 * ds, rtol=4 * np.finfo(float).eps, maxiter=60)
        if s_star not in found and 0.0 < s_star < ds:
            g(s_star)
        if s_star in found:
            return found[s_star]
    except (ArithmeticError, ValueError, RuntimeError) as exc:
        log.warning("limit point not refined (%s): interpolated", exc)
    return None
