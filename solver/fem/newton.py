"""Newton-Raphson with load stepping: stages, adaptive increments, limit points.

A solve runs a list of stages; each stage ramps its load factor lam from 0 to 1 and reports at
``n_reports`` equally spaced values, whatever internal increments it needs. An increment that
fails (no convergence, a non-finite residual, or det F <= 0 anywhere) is cut back; easy ones
grow. When the increment falls below ``min_increment`` the solve stops with status
``limit_point`` and keeps every converged report.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from solver.fem.assembly import Assembler, NonPositiveJacobian, SparsePattern
from solver.fem.constraints import Dirichlet, DofMap, NodalForces, Tie
from solver.fem.linear import make_linear_solver
from solver.fem.memory import keep_freed_memory

log = logging.getLogger("frde.newton")


class Cancelled(Exception):
    """The caller asked the solve to stop (``should_stop`` returned True)."""


@dataclass
class Stage:
    """One loading stage: constraints and the field scale as functions of lam in [0, 1]."""

    name: str
    n_reports: int
    dirichlet: list[Dirichlet]
    ties: list[Tie] = field(default_factory=list)
    forces: list[NodalForces] = field(default_factory=list)
    field_scale: Callable[[float], float] = lambda lam: 0.0
    values: Callable[[float], dict] = lambda lam: {}  # reported with each step, e.g. voltage_V
    even_in_lam: bool = False
    """True when the response depends on lam only through lam**2 (the only load that moves is
    a field, which enters the energy squared): predictors then extrapolate in lam**2."""


@dataclass
class NewtonOptions:
    rtol: float = 1e-8  # on ||r|| relative to the scale of the internal forces
    utol: float = 1e-6  # the correction for the last residual, relative to max |u|
    max_iterations: int = 25
    min_increment: float = 1e-4  # of a stage's load range
    max_substeps: int = 2000
    grow: float = 1.5
    cut: float = 0.25
    easy_iterations: int = 5
    line_search_steps: int = 4
    predictor_points: int = 4  # converged states the load-driven predictor extrapolates (cubic)
    max_chord_steps: int = 3  # steps with an older factorization before a fresh tangent
    chord_contraction: float = 0.5  # a chord step must cut ||r|| by this factor to be kept
    linear_solver: str | None = None


@dataclass
class Report:
    """The converged state at one requested load level."""

    stage: str
    lam: float
    values: dict
    u: np.ndarray  # (n_nodes, 3) mm
    internal_force: np.ndarray  # (ndof,) N, = reactions on prescribed dofs
    field_scale: float
    newton_iterations: int  # since the previous report
    increments: int


@dataclass
class SolveResult:
    status: str  # "completed" | "limit_point" | "failed"
    message: str
    reports: list[Report]
    history: list[dict]
    linear_solver: str
    timings: dict  # seconds in assembly, linear solves, sparsity patterns
    counts: dict = field(default_factory=dict)  # tangent/residual assemblies, factorizations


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


def solve(*args, **kwargs) -> SolveResult:
    """Run the stages in order (see ``_solve``). Trial states far from equilibrium may
    overflow; the iteration detects non-finite residuals itself, so no warnings are raised."""
    with np.errstate(over="ignore", invalid="ignore"):
        return _solve(*args, **kwargs)


def _solve(
    assembler: Assembler,
    stages: list[Stage | Callable[[list[Report]], Stage]],
    options: NewtonOptions | None = None,
    on_report: Callable[[Report], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> SolveResult:
    """Run the stages in order. A stage may be given as a function of the reports so far."""
    opt = options or NewtonOptions()
    keep_freed_memory()  # the iterations' large temporaries are reused, not re-faulted
    lin_name, lin_factor = make_linear_solver(opt.linear_solver)
    upper = bool(getattr(lin_factor, "takes_upper_triangle", False))
    ndof = assembler.ndof
    pts = assembler.mesh.points
    length = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))  # mm, for increments
    u = np.zeros(ndof)
    reports: list[Report] = []
    history: list[dict] = []
    timings = {"assembly_s": 0.0, "linear_solve_s": 0.0, "pattern_s": 0.0}
    counts = {"tangent_assemblies": 0, "residual_assemblies": 0, "factorizations": 0}
    substeps = 0

    def assemble(u_flat, scale, tangent=True, forces=True):
        t = time.perf_counter()
        counts["tangent_assemblies" if tangent else "residual_assemblies"] += 1
        try:
            return assembler.assemble(u_flat.reshape(-1, 3), scale, tangent, forces)
        finally:
            timings["assembly_s"] += time.perf_counter() - t

    for stage_or_fn in stages:
        stage = stage_or_fn if isinstance(stage_or_fn, Stage) else stage_or_fn(reports)
        t0 = time.perf_counter()
        dm = DofMap.build(ndof, stage.dirichlet, stage.ties, stage.forces)
        pattern = SparsePattern(assembler.edof, dm.red, dm.n_red)
        timings["pattern_s"] += time.perf_counter() - t0
        m = dm.red >= 0
        q = np.zeros(dm.n_red)
        q[dm.red[m]] = u[m]

        def state(q_, lam_, dm=dm):
            uf = dm.expand(q_)
            dm.prescribed_values(uf, lam_)
            return uf

        def line_search(q_, dq, lam_, scale, f_ext, dm=dm):
            """The Newton step q_ + alpha dq, alpha halved while the step inverts an element or
            gives a non-finite residual. Returns (alpha, q, u_full, r, r_abs, rr) or None."""
            alpha = 1.0
            for _ls in range(opt.line_search_steps + 1):
                q_try = q_ + alpha * dq
                uf_try = state(q_try, lam_)
                try:
                    r_t, ra_t, _ = assemble(uf_try, scale, tangent=False)
                    rr_t = dm.reduce(r_t) - f_ext
                    if np.isfinite(rr_t).all():
                        return alpha, q_try, uf_try, r_t, ra_t, rr_t
                except NonPositiveJacobian:
                    pass
                alpha *= 0.5
            return None

        def chord_step(q_, dq, lam_, scale, f_ext, nr, dm=dm):
            """A step with an older factorization, kept only if it cuts the residual by
            ``chord_contraction``. Returns (q, u_full, r, r_abs, rr) or None."""
            q_c = q_ + dq
            try:
                uf_c = state(q_c, lam_)
                r_c, ra_c, _ = assemble(uf_c, scale, tangent=False)
            except NonPositiveJacobian:
                return None
            rr_c = dm.reduce(r_c) - f_ext
            if np.isfinite(rr_c).all() and np.linalg.norm(rr_c) < opt.chord_contraction * nr:
                return q_c, uf_c, r_c, ra_c, rr_c
            return None

        def dirichlet_predictor(q_, lam0, lam1, stage=stage, dm=dm, pattern=pattern):
            """Linear response of the free unknowns to the change of the prescribed values
            (and loads) from lam0 to lam1: K dq = -(r(u0) - f_ext(lam1) + K_fp du_p). Without
            it, a prescribed jump at the boundary inverts the elements next to it."""
            u0 = state(q_, lam0)
            du_p = state(np.zeros_like(q_), lam1) - state(np.zeros_like(q_), lam0)
            try:
                r0, _, Ke0 = assemble(u0, stage.field_scale(lam0))
            except NonPositiveJacobian:
                return q_
            Kdu = np.einsum("eij,ej->ei", Ke0, du_p[assembler.edof])
            Kdu = np.bincount(assembler.edof.ravel(), Kdu.ravel(), minlength=ndof)
            rhs = dm.reduce(r0 + Kdu) - dm.external_force(lam1)
            t = time.perf_counter()
            dq = lin_factor(pattern.matrix(Ke0, upper))(-rhs)
            counts["factorizations"] += 1
            timings["linear_solve_s"] += time.perf_counter() - t
            return q_ + dq if np.all(np.isfinite(dq)) else q_

        def newton(q_start, lam_, stage=stage, dm=dm, pattern=pattern):
            """Returns (ok, q, iterations, u_full, r_full, reason)."""
            scale = stage.field_scale(lam_)
            f_ext = dm.external_force(lam_)
            q_ = q_start.copy()
            uf = state(q_, lam_)
            try:
                r, r_abs, _ = assemble(uf, scale, tangent=False)
            except NonPositiveJacobian as exc:
                return False, q_, 0, uf, None, str(exc)
            rr = dm.reduce(r) - f_ext
            r0 = float(np.linalg.norm(rr))
            dq_inf = np.inf
            lu = None  # the factorization in use (of the current or an earlier state)
            chords = 0  # chord steps taken with it
            for it in range(1, opt.max_iterations + 1):
                if should_stop is not None and should_stop():
                    raise Cancelled("stopped on request")
                # force scale: the absolute internal-force contributions, the dead loads and the
                # first residual of the increment (a free film under a field is stress-free in
                # total, so its internal forces vanish at equilibrium)
                fref = max(
                    float(np.linalg.norm(dm.reduce(r_abs))), float(np.linalg.norm(f_ext)), r0
                )
                nr = float(np.linalg.norm(rr))
                history.append(
                    dict(
                        stage=stage.name,
                        lam=lam_,
                        iteration=it - 1,
                        residual_norm=nr,
                        reference=fref,
                    )
                )
                log.debug(
                    "%s lam=%.6g it=%d |r|=%.3e (ref %.3e)", stage.name, lam_, it - 1, nr, fref
                )
                if not np.isfinite(nr):
                    return False, q_, it, uf, r, "non-finite residual"
                # fail fast: an increment still far from equilibrium after many iterations will
                # not converge; cutting it back now is cheaper than using every iteration
                if (it > 8 and nr > 0.1 * fref) or (it > 15 and nr > 1e-4 * fref):
                    return (
                        False,
                        q_,
                        it,
                        uf,
                        r,
                        f"residual still {nr / fref:.1e} of the force scale",
                    )
                # converged on the residual, or on an increment at round-off level
                dq = None
                if dq_inf <= 1e-12 * length and nr <= 1e-5 * fref:
                    return True, q_, it - 1, uf, r, ""
                if nr <= opt.rtol * fref:
                    if lu is None:
                        return True, q_, it - 1, uf, r, ""
                    # a small residual is not enough where the structure is soft (a free
                    # bilayer bends under tiny net moments): the correction the last
                    # factorization gives for it must also be small against the displacements
                    t = time.perf_counter()
                    dq = lu(-rr)
                    timings["linear_solve_s"] += time.perf_counter() - t
                    if float(np.abs(dq).max(initial=0.0)) <= opt.utol * max(
                        float(np.abs(uf).max(initial=0.0)), 1e-9 * length
                    ):
                        return True, q_, it - 1, uf, r, ""
                # modified Newton: keep the factorization while chord steps contract the
                # residual well (each costs a residual and a back-substitution); else refresh
                step = None
                if lu is not None and chords < opt.max_chord_steps:
                    if dq is None:
                        t = time.perf_counter()
                        dq = lu(-rr)
                        timings["linear_solve_s"] += time.perf_counter() - t
                    if np.all(np.isfinite(dq)):
                        step = chord_step(q_, dq, lam_, scale, f_ext, nr)
                    chords += 1
                if step is None:
                    try:
                        _, _, Ke = assemble(uf, scale, forces=False)  # r is known
                    except NonPositiveJacobian as exc:
                        return False, q_, it, uf, r, str(exc)
                    t = time.perf_counter()
                    lu = lin_factor(pattern.matrix(Ke, upper))
                    counts["factorizations"] += 1
                    dq = lu(-rr)
                    timings["linear_solve_s"] += time.perf_counter() - t
                    chords = 0
                    if not np.all(np.isfinite(dq)):
                        return False, q_, it, uf, r, "singular tangent"
                    ls = line_search(q_, dq, lam_, scale, f_ext)
                    if ls is None:
                        return False, q_, it, uf, r, "no admissible Newton step (det F <= 0)"
                    alpha, *step = ls
                    log.debug("step length %.3g", alpha)
                    if alpha < 1.0:
                        lu = None  # a damped step: the next one gets a fresh tangent
                q_new = step[0]
                dq_inf = float(np.abs(q_new - q_).max(initial=0.0))
                q_, uf, r, r_abs, rr = step
            return (
                False,
                q_,
                opt.max_iterations,
                uf,
                r,
                f"no convergence in {opt.max_iterations} iterations",
            )

        zero = np.zeros(dm.n_red)
        moving = bool(np.any(state(zero, 1.0) != state(zero, 0.0)))
        lam = 0.0
        base = 1.0 / stage.n_reports
        dlam = base
        path: list[tuple[float, np.ndarray]] = [(0.0, q.copy())]  # converged (lam, q) of this stage
        its_since_report = 0
        incs_since_report = 0
        for k in range(1, stage.n_reports + 1):
            target = k / stage.n_reports
            while lam < target - 1e-12:
                substeps += 1
                if substeps > opt.max_substeps:
                    return SolveResult(
                        "failed",
                        f"more than {opt.max_substeps} increments in stage {stage.name!r} "
                        f"(stopped at load factor {lam:.4g})",
                        reports,
                        history,
                        lin_name,
                        timings,
                        counts,
                    )
                lam_try = min(lam + dlam, target)
                if target - lam_try < 1e-3 * base:
                    lam_try = target
                # prescribed displacements that move: the linear (Dirichlet) predictor from the
                # converged state; loads and fields only: extrapolate the converged path (in
                # lam**2 when the response is even in lam)
                if moving:
                    q_pred = dirichlet_predictor(q, lam, lam_try)
                elif len(path) > 1:
                    pts = path[-opt.predictor_points :]
                    if stage.even_in_lam:
                        q_pred = extrapolate([(lv**2, qv) for lv, qv in pts], lam_try**2)
                    else:
                        q_pred = extrapolate(pts, lam_try)
                else:
                    q_pred = q
                ok, q_new, its, uf, r, why = newton(q_pred, lam_try)
                its_since_report += its
                if not ok and q_pred is not q:  # retry without the predictor before cutting
                    ok, q_new, its2, uf, r, why = newton(q, lam_try)
                    its_since_report += its2
                    its += its2
                if ok:
                    log.info("%s: lam %.6g converged in %d iterations", stage.name, lam_try, its)
                    q, lam = q_new, lam_try
                    path.append((lam, q))
                    incs_since_report += 1
                    if its <= opt.easy_iterations:
                        dlam = min(dlam * opt.grow, base)
                else:
                    dlam *= opt.cut
                    log.info(
                        "%s: lam %.6g failed (%s); increment cut to %.3g",
                        stage.name,
                        lam_try,
                        why,
                        dlam,
                    )
                    if dlam < opt.min_increment:
                        vals = stage.values(lam)
                        where = ", ".join(f"{k_}={v:.6g}" for k_, v in vals.items())
                        return SolveResult(
                            "limit_point",
                            f"no equilibrium beyond load factor {lam:.6g} of stage {stage.name!r}"
                            f" ({where}): the increment fell below {opt.min_increment:g} ({why})",
                            reports,
                            history,
                            lin_name,
                            timings,
                            counts,
                        )
            uf = state(q, lam)
            r_full, _, _ = assemble(uf, stage.field_scale(lam), tangent=False)
            rep = Report(
                stage=stage.name,
                lam=lam,
                values=stage.values(lam),
                u=uf.reshape(-1, 3).copy(),
                internal_force=r_full,
                field_scale=stage.field_scale(lam),
                newton_iterations=its_since_report,
                increments=incs_since_report,
            )
            reports.append(rep)
            its_since_report = incs_since_report = 0
            if on_report is not None:
                on_report(rep)
        u = state(q, lam)
    return SolveResult("completed", "", reports, history, lin_name, timings, counts)
