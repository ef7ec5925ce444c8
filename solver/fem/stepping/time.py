"""Time stepping of one stage whose load follows time (``Stage.time``, a ``TimeLoading``).

The stage's load factor is lam(t) of its ``TimeLoading``; every step solves the equilibrium at
t_{n+1} with the viscoelastic branches' algorithmic stress from the committed history Cv_n
and dt = t_{n+1} - t_n (the assembler's ``dt_s``), and commits the updated history only when
the step is accepted: a failed or rejected step leaves the history as it was.

Step control: a local error delta of the branches' update per entry of every quadrature
point, weighted by the branch's share w_B = mu_B / mu_0 of its region's initial shear
modulus (the stress error it makes) and measured against the strain it acts on:

    err = max(w_B delta) / (ds + CREEP_SHARE s),   accepted when err <= rtol,

with s = max |Cbar - I| and ds = max |Cbar_{n+1} - Cbar_n| over the points of the regions
with branches. Under a changing load (a ramp) ds dominates and rtol bounds the error relative
to the step's change of the state (the lag of the update, which accumulates over the ramp);
under a held load (creep, relaxation) the term in s does.

- The exponential update (``FiberDE.branch_update``, the default; second order) is exact for
  a Cbar linear in time over the step in the small-strain limit: its error is that of the
  linear interpolation of Cbar, delta = dt^3 g(dt/tau_B) |c2| / tau_B, with c2 the second
  divided difference of Cbar over t_{n-1}, t_n, t_{n+1} and g of
  ``material_terms.interpolation_weight`` (1/6 for dt << tau, ~ (tau/dt)^2 beyond, where
  delta grows only like dt tau: a branch that relaxes within the step hardly limits it); the
  order of err in dt is
  p = 3 - ds/(ds + CREEP_SHARE s).
- The first-order Shutov-Landgraf-Ihlemann update has the local error dt^2/2 |d2Cv/dt2|,
  estimated from this step's and the previous step's rates of Cv,
  delta = dt^2/(dt + dt_prev) |dCv_{n+1}/dt - dCv_n/dt_prev|; p = 2 - ds/(ds + CREEP_SHARE s).

A rejected step is retried with a smaller dt; the next dt is dt (rtol/err)^(1/p) (x 0.9, at
most doubled). The default rtol is the update's (``time_loading.DEFAULT_TIME_RTOL``). A step
lands on every breakpoint of the waveform (the estimate restarts after one, where the rate
jumps) and on every report time (a step that would leave a sliver before one is split in two
halves instead). Without branches err = 0: the steps are the report intervals (time changes
nothing).

The predictor extrapolates the converged path in time with 2, 3 or 4 points (linear to
cubic), or with 3 or 4 points in the creep variable log(t - t_b + tau_min) (t_b the last
breakpoint, tau_min the shortest relaxation time: a creep through relaxation times spread
over decades is close to linear in log time; on the B3a-size bilayer the cubic in it misses
the step's increment by 0.5 % where the cubic in t misses it by 3 %); the one used is picked
by the Newton work it has cost so far (``_PredictorChoice``): a bending structure converges
in fewer tangents from a cubic predictor, a near-incompressible film (whose force scale is
its first residual) from a linear one.

A step whose Newton solve fails is cut (``NewtonOptions.cut``); when dt falls below
``min_increment`` of the stage's duration the stage ends with status ``limit_point`` at that
time (a fold reached in time, e.g. delayed pull-in under a held voltage): the last converged
state is added to the run's limit points with ``time_s`` and ``limit_kind = "fold_in_time"``.

A step load (lam(0) != 0) is applied at t = 0 with dt = 0 (the instantaneous response, the
branches undeformed) by the adaptive cut-back in lam, and reported at t = 0 (0+). The state
the stage starts from (0+, or the end of an untimed stage before) is committed at dt = 0: the
branches' Cv stay as they are, and the exponential update's Cbar_n becomes that state's.
"""

from __future__ import annotations

import logging

import numpy as np
from frde.solver.fem.stage import Report, StageOutcome
from frde.solver.fem.stepping.adaptive import _even_odd_predictor, extrapolate
from frde.solver.fem.stepping.run import SolveRun
from frde.solver.fem.system import StageSystem
from frde.solver.fem.time_loading import DEFAULT_TIME_RTOL

log = logging.getLogger("frde.time")

GROW_MAX = 2.0
SAFETY = 0.9
TIME_PREDICTOR_POINTS = (2, 3, 4)
"""Converged states (t, q) the predictor may extrapolate in time (2: linear ... 4: cubic)."""
LOG_PREDICTOR_POINTS = (3, 4)
"""Points the predictor in the creep variable s = log(t - t_b + tau_min) may extrapolate in
(t_b the last breakpoint of the waveform, tau_min the shortest relaxation time): a creep
through a spectrum of relaxation times is close to linear in log time."""
PREDICTOR_REPROBE = 25
"""Every this many steps an order other than the cheapest is tried again."""
FIRST_STEP_OF_TAU = 0.02
"""The first step, as a fraction of the shortest relaxation time of the mesh's branches."""
CREEP_SHARE = 0.02
"""Step control: the share of the strain s that stands beside its change ds in the error's
reference, ds + CREEP_SHARE s (see the module doc; with the default rtol it keeps the film's
creep stroke within 0.1 %, docs/viscoelasticity.md)."""
STRAIN_FLOOR = 0.1
"""The strain s of the reference is at least this fraction of the largest one of the stage
(a structure unloaded while its branches recover)."""


def _flat(snap) -> np.ndarray:
    """A history snapshot (dict per region, or a list of them per part) as one flat array."""
    if isinstance(snap, list):
        parts = [_flat(s) for s in snap]
        return np.concatenate(parts) if parts else np.zeros(0)
    return np.concatenate([v.ravel() for v in snap.values()]) if snap else np.zeros(0)


def _share(mat) -> np.ndarray:
    """The branches' shares mu_B / mu_0 of the initial shear modulus
    mu_0 = 2 (c10 + c01) + sum mu_B of a material."""
    mu0 = mat.shear_modulus + sum(mu for mu, _tau in mat.branches)
    return np.array([mu / mu0 for mu, _tau in mat.branches])


def _branch_weights(asm) -> np.ndarray:
    """Per entry of the flat history (``_flat`` order): the branch's share mu_B / mu_0 of
    its region's initial shear modulus (0 for the Cbar_n slot of the exponential update)."""
    out = []
    for b in asm.blocks:
        for name, H in b.history.items():
            w = np.zeros(H.shape[2])
            w[: len(asm.regions[name].material.branches)] = _share(asm.regions[name].material)
            out.append(np.broadcast_to(w[None, None, :, None, None], H.shape).ravel())
    return np.concatenate(out) if out else np.zeros(0)


def _strain(asm, u, owners: bool = False):
    """Cbar - I = J^-2/3 C - I at every quadrature point of the regions with branches, flat;
    u the full state. With ``owners``: (that, the region name of each chunk and its number
    of entries)."""
    from frde.solver.material_terms import Kinematics

    disp, _ = asm.split(u)
    out, own = [], []
    for b in asm.blocks:
        for name, _reg, _sl, els in b.chunks_at():
            if name in b.history:
                k = Kinematics.of(b.deformation_gradient(disp, els), None)
                out.append((k.C * k.expand(k.J ** (-2 / 3)) - np.eye(3)).ravel())
                own.append((name, out[-1].size))
    flat = np.concatenate(out) if out else np.zeros(0)
    return (flat, own) if owners else flat


def _interpolation_factor(asm, owners, dt: float) -> np.ndarray:
    """Per entry of ``_strain``: max_B w_B g(dt/tau_B) / tau_B (1/s), the local error of the
    exponential update per unit dt^3 |d2 Cbar/dt2| (``material_terms.interpolation_weight``)."""
    from frde.solver.material_terms import interpolation_weight

    out = []
    for name, n in owners:
        mat = asm.regions[name].material
        taus = np.array([tau for _mu, tau in mat.branches])
        f = float(np.max(_share(mat) * interpolation_weight(dt / taus) / taus, initial=0.0))
        out.append(np.full(n, f))
    return np.concatenate(out) if out else np.zeros(0)


def _update(asm) -> str:
    """The branch update of the mesh: "exponential" when every region with branches uses it
    (second order), else "shutov" (also without branches)."""
    ups = {reg.material.branch_update for reg in asm.regions.values() if reg.material.branches}
    return "exponential" if ups == {"exponential"} else "shutov"


def _second_order(asm) -> bool:
    """True when every region with branches uses the exponential (second-order) update."""
    return _update(asm) == "exponential"


class _PredictorChoice:
    """The predictor (an extrapolation order in time, points of ``TIME_PREDICTOR_POINTS``,
    or one in the creep variable, ``("log", points)``) that has cost the least Newton work
    per step (tangents + residuals / 4, an exponential average); an untried one is tried
    first, and another one every ``PREDICTOR_REPROBE`` steps."""

    def __init__(self) -> None:
        self.cost: dict = {}
        self.steps = 0

    def points(self, available: int, available_log: int = 0):
        """The predictor to use with ``available`` path points (``available_log`` of them
        since the last breakpoint)."""
        orders: list = [p for p in TIME_PREDICTOR_POINTS if p <= available]
        orders += [("log", p) for p in LOG_PREDICTOR_POINTS if p <= available_log]
        untried = [p for p in orders if p not in self.cost]
        if untried:
            return untried[0]
        self.steps += 1
        best = min(orders, key=self.cost.__getitem__)
        if self.steps % PREDICTOR_REPROBE == 0 and len(orders) > 1:
            others = [p for p in orders if p != best]
            return others[(self.steps // PREDICTOR_REPROBE) % len(others)]
        return best

    def record(self, points, work: float) -> None:
        c = self.cost.get(points)
        self.cost[points] = work if c is None else 0.7 * c + 0.3 * work


def _taus(asm) -> list[float]:
    return [tau for reg in asm.regions.values() for _mu, tau in reg.material.branches]


def _report(system: StageSystem, q, lam, t_abs: float, its: int, incs: int) -> Report:
    rep = system.report(q, lam, its, incs)
    rep.values = {**rep.values, "time_s": t_abs}
    rep.history = system.ctx.assembler.history_snapshot()
    return rep


def _predict(system: StageSystem, path, q, lam: float, lam_try: float):
    """The adaptive stepper's predictors in lam: the Dirichlet one when prescribed values
    move, else the extrapolated path (in lam**2 when the response is even in lam)."""
    opt, stage = system.ctx.opt, system.stage
    if system.moving:
        return system.dirichlet_predictor(q, lam, lam_try)
    if len(path) > 1:
        pts = path[-opt.predictor_points :]
        if stage.even_in_lam:
            return _even_odd_predictor(pts, lam_try, system.odd)
        return extrapolate(pts, lam_try)
    if system.potential_moving:
        return system.dirichlet_predictor(q, lam, lam_try)
    return q


def _ramp_at_fixed_time(system: StageSystem, q, lam0: float, lam1: float):
    """lam from lam0 to lam1 at dt = 0 (the instantaneous response, a step load), with the
    adaptive stepper's predictors, growth and cut-backs. Returns (q, iterations, ok)."""
    opt = system.ctx.opt
    lam, its = lam0, 0
    dl = (lam1 - lam0) / max(system.stage.n_reports, 4)
    path = [(lam0, q.copy())]
    while abs(lam1 - lam) > 1e-14 * max(abs(lam1), 1.0):
        lam_try = lam1 if abs(dl) >= abs(lam1 - lam) else lam + dl
        q_pred = _predict(system, path, q, lam, lam_try)
        res = system.newton(q_pred, lam_try)
        if not res.converged and q_pred is not q:
            its += res.iterations
            res = system.newton(q, lam_try)
        its += res.iterations
        if res.converged:
            q, lam = res.q, lam_try
            path.append((lam, q))
            if res.iterations <= opt.easy_iterations:
                dl = dl * opt.grow
        else:
            dl *= opt.cut
            if abs(dl) < opt.min_increment * abs(lam1 - lam0):
                return q, its, False
    return q, its, True


def step(system: StageSystem, q: np.ndarray, run: SolveRun) -> StageOutcome:
    """Step the stage's time from 0 to its duration (see the module doc)."""
    ctx, stage = system.ctx, system.stage
    opt, asm, tl = ctx.opt, ctx.assembler, stage.time
    T = tl.duration_s
    t0 = run.time_s
    asm.dt_s = 0.0
    lam = 0.0
    its = incs = 0
    reports = list(tl.report_times_s)
    lam_start = tl.factor(0.0)
    if lam_start != 0.0:  # a step load: the 0+ state at dt = 0
        q, n_it, ok = _ramp_at_fixed_time(system, q, 0.0, lam_start)
        its += n_it
        if not ok:
            msg = f"no equilibrium at t = {t0:.6g} s (0+) in stage {stage.name!r}"
            return StageOutcome("limit_point", msg, q, lam)
        lam = lam_start
    if asm.has_history:  # dt = 0: the Cv stay, the exponential update's Cbar_n is this state's
        asm.commit(system.state(q, lam))
    if reports and reports[0] <= 0.0:
        run.emit(_report(system, q, lam, t0, its, incs))
        its = incs = 0
        reports.pop(0)
    taus = _taus(asm)
    dt = tl.fixed_step_s or (FIRST_STEP_OF_TAU * min(taus) if taus else T)
    min_dt = opt.min_increment * max(T, 1e-300)
    stops = sorted({*tl.times_s[1:], *reports})
    H = _flat(asm.history_snapshot())
    weights = _branch_weights(asm)
    second = _second_order(asm)
    rtol = tl.rtol if tl.rtol is not None else DEFAULT_TIME_RTOL[_update(asm)]
    strain, owners = _strain(asm, system.state(q, lam), owners=True) if len(H) else (None, [])
    strain_prev = None  # Cbar - I of the state before (the exponential update's estimate)
    s_max = 0.0 if strain is None else float(np.abs(strain).max(initial=0.0))
    rate_prev, dt_prev = None, None
    path: list[tuple[float, np.ndarray]] = [(0.0, q.copy())]
    choice = _PredictorChoice()
    n_path = max(*TIME_PREDICTOR_POINTS, *LOG_PREDICTOR_POINTS)
    t_b, tau_min = 0.0, (min(taus) if taus else 1.0)  # the last breakpoint, for the log
    t = 0.0
    while t < T * (1 - 1e-12) and reports:
        run.substeps += 1
        if run.substeps > opt.max_substeps:
            msg = (
                f"more than {opt.max_substeps} increments in stage {stage.name!r} "
                f"(stopped at t = {t0 + t:.6g} s)"
            )
            return StageOutcome("failed", msg, q, lam)
        nxt = next(s for s in stops if s > t * (1 + 1e-12) + 1e-300)
        dt_try = min(dt, nxt - t)
        if nxt - (t + dt_try) < 1e-9 * max(nxt, 1e-300):
            dt_try = nxt - t
        elif tl.fixed_step_s is None and nxt - t < 2.0 * dt:  # no sliver before a stop
            dt_try = 0.5 * (nxt - t)
        t_try = nxt if dt_try == nxt - t else t + dt_try
        lam_try = tl.factor(t_try)
        asm.dt_s = dt_try
        points = 0
        if system.moving:  # prescribed values move: the linear Dirichlet predictor
            q_pred = system.dirichlet_predictor(q, lam, lam_try)
        elif len(path) > 1:  # extrapolation of the converged path in time
            since = [(np.log(ti - t_b + tau_min), qi) for ti, qi in path if ti >= t_b]
            points = choice.points(len(path), len(since) if taus else 0)
            if isinstance(points, tuple):  # in the creep variable
                q_pred = extrapolate(since[-points[1] :], np.log(t_try - t_b + tau_min))
            else:
                q_pred = extrapolate(path[-points:], t_try)
        else:
            q_pred = q
        work0 = ctx.counts["tangent_assemblies"] + ctx.counts["residual_assemblies"] / 4
        res = system.newton(q_pred, lam_try)
        if not res.converged and len(path) > 1:
            res = system.newton(q, lam_try)
        its += res.iterations
        if points and res.converged:
            work = ctx.counts["tangent_assemblies"] + ctx.counts["residual_assemblies"] / 4
            choice.record(points, work - work0)
        if not res.converged:
            asm.dt_s = 0.0
            ctx.counts["time_steps_failed"] = ctx.counts.get("time_steps_failed", 0) + 1
            dt = dt_try * opt.cut
            log.info("%s: t %.6g failed (%s); dt cut to %.3g", stage.name, t0 + t_try,
                     res.reason, dt)  # fmt: skip
            if dt < min_dt:
                rep = _report(system, q, lam, t0 + t, its, incs)
                rep.values = {**rep.values, "limit_kind": "fold_in_time"}
                run.limit_points.append(rep)
                msg = (
                    f"no equilibrium beyond t = {t0 + t:.6g} s in stage {stage.name!r} "
                    f"(the step fell below {min_dt:.3g} s: {res.reason}): a fold reached in "
                    "time (e.g. delayed pull-in)"
                )
                run.time_s = t0 + t
                return StageOutcome("limit_point", msg, q, lam)
            continue
        snap = asm.updated_history(system.state(res.q, lam_try))
        H_new = _flat(snap)
        rate = (H_new - H) / dt_try
        err, order = 0.0, 2.0
        if len(H):
            strain_new = _strain(asm, system.state(res.q, lam_try))
        if rate_prev is not None and len(H):
            ds = float(np.abs(strain_new - strain).max(initial=0.0))
            s_now = float(np.abs(strain_new).max(initial=0.0))
            ref = ds + CREEP_SHARE * max(s_now, STRAIN_FLOOR * s_max)
            if second and strain_prev is not None:
                # the exponential update interpolates Cbar linearly over the step: its local
                # error is the quadratic part's, dt^3 g(dt/tau) |c2| w_B / tau with c2 the
                # second divided difference of Cbar over t_{n-1}, t_n, t_{n+1}
                c2 = ((strain_new - strain) / dt_try - (strain - strain_prev) / dt_prev) / (
                    dt_try + dt_prev
                )
                f = _interpolation_factor(asm, owners, dt_try)
                num = float((f * np.abs(c2)).max(initial=0.0)) * dt_try**3
                order = 3.0 - ds / ref if ref > 0.0 else 3.0
            elif second:  # the step after a start or a breakpoint: no estimate
                num = 0.0
            else:
                delta = dt_try**2 / (dt_try + dt_prev) * np.abs(rate - rate_prev)
                num = float((weights * delta).max(initial=0.0))
                order = 2.0 - ds / ref if ref > 0.0 else 2.0
            err = num / ref if ref > 0.0 else (np.inf if num > 0.0 else 0.0)
        if tl.fixed_step_s is None and err > rtol and dt_try > 4 * min_dt:
            ctx.counts["time_steps_rejected"] = ctx.counts.get("time_steps_rejected", 0) + 1
            asm.dt_s = 0.0
            dt = dt_try * max(0.2, SAFETY * (rtol / err) ** (1.0 / order))
            continue
        asm.restore_history(snap)
        asm.dt_s = 0.0
        ctx.counts["time_steps"] = ctx.counts.get("time_steps", 0) + 1
        H, rate_prev, dt_prev = H_new, rate, dt_try
        if len(H):
            strain_prev, strain = strain, strain_new
            s_max = max(s_max, float(np.abs(strain).max(initial=0.0)))
        q, lam, t = res.q, lam_try, t_try
        path = [*path[-(n_path - 1) :], (t, q.copy())]
        incs += 1
        log.debug("%s: t %.6g dt %.3g err %.3g, %d iterations", stage.name, t0 + t, dt_try,
                  err, res.iterations)  # fmt: skip
        if tl.fixed_step_s is None:  # the error-optimal size, at most doubled
            base = max(dt, dt_try)  # a step cut short by a stop grows from the planned one
            shrink = SAFETY * (rtol / err) ** (1.0 / order) if err > 0.0 else np.inf
            dt_opt = dt_try * max(shrink, 0.2)
            dt = float(min(dt_opt, GROW_MAX * base))
        if t in tl.times_s:  # a breakpoint: the rate may jump, restart the estimate
            rate_prev = strain_prev = None
            t_b = t
            path = path[-1:]  # and the extrapolation: the path's slope jumps there too
        if reports and abs(t - reports[0]) <= 1e-9 * max(reports[0], 1e-300):
            run.emit(_report(system, q, lam, t0 + t, its, incs))
            its = incs = 0
            reports.pop(0)
    run.time_s = t0 + T
    return StageOutcome("completed", "", q, lam)
