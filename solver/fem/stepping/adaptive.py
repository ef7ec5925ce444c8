"""Adaptive load stepping of one stage: increments grow on easy steps and are cut on failures.

An increment that fails (no convergence, a non-finite residual, or det F <= 0 anywhere) is
cut back by ``NewtonOptions.cut``; one that converges in at most ``easy_iterations`` grows by
``grow`` (up to one report interval). When the increment falls below ``min_increment`` the
stage stops with status ``limit_point`` and keeps every converged report. Predictors: the
linear Dirichlet predictor when prescribed values move, else a Lagrange extrapolation of the
converged path (in lam**2 when the response is even in lam).
"""

from __future__ import annotations

import logging

import numpy as np
from frde.solver.fem.stage import StageOutcome
from frde.solver.fem.stepping.run import SolveRun
from frde.solver.fem.system import StageSystem

log = logging.getLogger("frde.newton")


def extrapolate(points: list[tuple[float, np.ndarray]], lam: float) -> np.ndarray:
    """Lagrange extrapolation of the converged path (lam_i, q_i) to lam, of degree
    len(points) - 1."""
    out = np.zeros_like(points[-1][1])
    for i, (li, qi) in enumerate(points):
        w = 1.0
        for j, (lj, _) in enumerate(points):
            if j != i:
                w *= (lam - lj) / (li - lj)
        out += w * qi
    return out


def _even_odd_predictor(pts: list[tuple[float, np.ndarray]], lam: float, odd: np.ndarray):
    """Extrapolate a path whose displacements are even in lam (they depend on lam**2) and whose
    potentials (``odd``, a mask of the unknowns) are odd: the even part in lam**2, the odd
    part as lam times an even function (q / lam over the points with lam > 0)."""
    q = extrapolate([(lv**2, qv) for lv, qv in pts], lam**2)
    if odd.any():
        pos = [(lv**2, qv[odd] / lv) for lv, qv in pts if lv > 0]
        q[odd] = lam * extrapolate(pos, lam**2)
    return q


def hermite(points: list[tuple[float, np.ndarray, np.ndarray | None]], x: float) -> np.ndarray:
    """The polynomial through the path points (x_i, q_i, dq/dx at x_i or None) that matches
    every value and every slope given (its degree: their number less one), at x."""
    x0 = points[-1][0]
    scale = max(abs(xi - x0) for xi, _, _ in points) or 1.0
    n = sum(1 + (d is not None) for _, _, d in points)
    k = np.arange(n)
    rows, data = [], []
    for xi, qi, di in points:
        t = (xi - x0) / scale
        rows.append(t**k)
        data.append(qi)
        if di is not None:  # d/dx of t**k
            rows.append(k * t ** np.maximum(k - 1, 0) / scale)
            data.append(di)
    # p(x) = sum_k c_k t(x)**k with V c = data, so p(x) = (V^-T e) . data, e = t(x)**k
    w = np.linalg.solve(np.array(rows).T, ((x - x0) / scale) ** k)
    out = np.zeros_like(points[-1][1])
    for wi, di in zip(w, data, strict=True):
        out += wi * di
    return out


def path_slope(system: StageSystem, q: np.ndarray, lam: float, factor) -> np.ndarray | None:
    """dq/dlam along the equilibrium path at the converged (q, lam): -K^-1 dR/dlam, with
    ``factor`` the factorized tangent there (None without one, or if it is not finite)."""
    if factor is None:
        return None
    d = system.back_substitute(factor, -system.load_derivative(q, lam))
    return d if np.all(np.isfinite(d)) else None


SLOPE_POINTS = (1, 2, 3)
"""The slope predictor's candidate sizes: the last 1 (the linear Taylor step), 2 (cubic
Hermite) or 3 (quintic) converged points. Each increment uses the one that would have predicted
the last converged state best: on a smooth path of large rotations (a bending bilayer) the
higher orders cut the Newton iterations by half, across a kink of the response (tension-only
fibres switching on) the linear step is the safe one."""


def _hindcast(path, lam: float, q: np.ndarray, even: bool) -> int:
    """The candidate of ``SLOPE_POINTS`` whose prediction from ``path`` (the points before
    the new converged (lam, q)) is nearest q (max norm); the largest when none applies."""
    best, best_err = SLOPE_POINTS[-1], np.inf
    if len(path) < 2:  # only the start: nothing to tell the candidates apart
        return best
    for n in SLOPE_POINTS:
        if len(path) < n:
            continue
        err = float(np.abs(_slope_predictor(path[-n:], lam, even) - q).max(initial=0.0))
        if err < best_err:
            best, best_err = n, err
    return best


def _slope_predictor(pts, lam: float, even: bool) -> np.ndarray:
    """The Hermite extrapolation of converged (lam_i, q_i, dq/dlam_i or None) to lam; in
    lam**2 when the response is even in lam (dq/d(lam**2) = dq/dlam / (2 lam))."""
    if not even:
        return hermite(pts, lam)
    return hermite(
        [(lv**2, qv, None if dv is None or lv <= 0 else dv / (2.0 * lv)) for lv, qv, dv in pts],
        lam**2,
    )


def step(system: StageSystem, q: np.ndarray, run: SolveRun) -> StageOutcome:
    """Adaptive load stepping of one stage: increments grow on easy steps and are cut on
    failures; predictors extrapolate the converged path (with its slopes where every unknown
    is a displacement), or take the linear Dirichlet predictor where prescribed values move
    and no slope is known yet."""
    opt, stage = system.ctx.opt, system.stage
    lam = 0.0
    base = 1.0 / stage.n_reports
    dlam = base
    # the converged (lam, q, dq/dlam or None) of this stage. Slopes where every unknown is a
    # displacement (potentials, odd in lam, keep the value extrapolation): Newton then checks
    # convergence with the tangent at its last iterate, whose factorization gives the slope
    path: list[tuple[float, np.ndarray, np.ndarray | None]] = [(0.0, q.copy(), None)]
    slopes = opt.path_slopes and not system.odd.any()
    points = SLOPE_POINTS[-1]  # how many path points the slope predictor uses (hindcast)
    its_since_report = 0
    incs_since_report = 0
    tangent = None  # (solve, negative eigenvalues) at the last converged state, or None
    for k in range(1, stage.n_reports + 1):
        target = k / stage.n_reports
        while lam < target - 1e-12:
            run.substeps += 1
            if run.substeps > opt.max_substeps:
                msg = (
                    f"more than {opt.max_substeps} increments in stage {stage.name!r} "
                    f"(stopped at load factor {lam:.4g})"
                )
                return StageOutcome("failed", msg, q, lam)
            lam_try = min(lam + dlam, target)
            if target - lam_try < 1e-3 * base:
                lam_try = target
            # the converged path's Hermite extrapolation (in lam**2 when the response is even
            # in lam) where slopes are known; prescribed displacements that move and no slope
            # yet: the linear (Dirichlet) predictor from the converged state; else the
            # Lagrange extrapolation of the converged values
            if slopes and len(path) > 1:
                q_pred = _slope_predictor(path[-points:], lam_try, stage.even_in_lam)
            elif system.moving:
                q_pred = system.dirichlet_predictor(q, lam, lam_try)
            elif len(path) > 1:
                pts = [(lv, qv) for lv, qv, _ in path[-opt.predictor_points :]]
                if stage.even_in_lam:
                    q_pred = _even_odd_predictor(pts, lam_try, system.odd)
                else:
                    q_pred = extrapolate(pts, lam_try)
            elif system.potential_moving:
                # the first increment of a prescribed potential: the linear (Dirichlet)
                # predictor gives the potential field of the undeformed body
                q_pred = system.dirichlet_predictor(q, lam, lam_try)
            else:
                q_pred = q
            tangent = None  # a new factorization follows
            res = system.newton(q_pred, lam_try, exact_check=slopes)
            its = res.iterations
            its_since_report += its
            if not res.converged and q_pred is not q:  # retry without the predictor first
                q_start = q
                if slopes and points > 1 and path[-1][2] is not None:
                    # the path's higher-order extrapolation overshot: its linear step
                    q_start = _slope_predictor(path[-1:], lam_try, stage.even_in_lam)
                elif system.potential_moving and lam > 0:
                    # the free potentials scaled with the electrodes': from the converged
                    # ones, the first iterate would put the whole jump of the prescribed
                    # potential into the elements next to the electrodes
                    q_start = q.copy()
                    q_start[system.odd] *= lam_try / lam
                res = system.newton(q_start, lam_try, exact_check=slopes)
                its_since_report += res.iterations
                its += res.iterations
            if res.converged:
                log.info("%s: lam %.6g converged in %d iterations", stage.name, lam_try, its)
                q, lam = res.q, lam_try
                if slopes:
                    points = _hindcast(path, lam, q, stage.even_in_lam)
                    path.append((lam, q, path_slope(system, q, lam, res.factor)))
                    if res.factor is not None:  # the tangent there, for the report's modes
                        tangent = (res.factor, system.ctx.negative_eigenvalues())
                else:
                    path.append((lam, q, None))
                incs_since_report += 1
                if its <= opt.easy_iterations:
                    dlam = min(dlam * opt.grow, base)
            else:
                dlam *= opt.cut
                log.info(
                    "%s: lam %.6g failed (%s); increment cut to %.3g",
                    stage.name,
                    lam_try,
                    res.reason,
                    dlam,
                )
                if dlam < opt.min_increment:
                    vals = stage.values(lam)
                    where = ", ".join(f"{k_}={v:.6g}" for k_, v in vals.items())
                    msg = (
                        f"no equilibrium beyond load factor {lam:.6g} of stage {stage.name!r}"
                        f" ({where}): the increment fell below {opt.min_increment:g}"
                        f" ({res.reason})"
                    )
                    return StageOutcome("limit_point", msg, q, lam)
        rep = system.report(q, lam, its_since_report, incs_since_report)
        rep.tangent = tangent  # (no factorization since: still the linear solver's)
        run.emit(rep)
        its_since_report = incs_since_report = 0
    return StageOutcome("completed", "", q, lam)
