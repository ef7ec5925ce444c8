"""The discrete system of one stage and its Newton solve.

``SolveContext`` holds what every stage of a solve shares (assembler, options, linear solver,
work counters, the Newton history). ``StageSystem`` is one stage's equilibrium
R(q, lam) = 0 in its reduced unknowns; ``StageSystem.newton`` solves it at a fixed load factor,
or with lam as an extra unknown tied by a ``constraint`` (the arc-length corrector), and returns
a ``NewtonResult``. The steppers (``solver.fem.stepping``) call it; it knows nothing of them.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from frde.solver.fem.assembly import Assembler, NonPositiveJacobian, SparsePattern
from frde.solver.fem.constraints import DofMap
from frde.solver.fem.linear import make_linear_solver, reduce_modes, rigid_body_modes
from frde.solver.fem.stage import (
    Cancelled,
    NewtonOptions,
    NewtonResult,
    Report,
    SolveResult,
    Stage,
)

log = logging.getLogger("frde.newton")

STEADY_EXTENSION = 5
"""Newton iterations added at a time beyond ``NewtonOptions.max_iterations`` while the
residual still falls steadily (``_steady``), up to ``NewtonOptions.max_iterations_steady``."""


def _steady(norms: list[float], fref: float) -> bool:
    """True when the residual is already small (<= 1e-5 of the force scale) and has at least
    halved over the last ``STEADY_EXTENSION`` iterations: a slowly converging tail, as where
    tension-only fibres sit at their switch (I_f = 1) in an unloaded part of the body and
    points change branch from one iteration to the next. Cutting the increment back there
    would only repeat the same tail at a smaller load (docs/mesh-cases.md)."""
    k = STEADY_EXTENSION
    return len(norms) > k and norms[-1] <= 1e-5 * fref and norms[-1] <= 0.5 * norms[-1 - k]


class SolveContext:
    """What every stage of one solve shares: the assembler, the options, the linear solver and
    the work counters (timings, assembly and factorization counts, the Newton history)."""

    def __init__(self, assembler: Assembler, opt: NewtonOptions, should_stop=None):
        self.assembler = assembler
        self.opt = opt
        self.should_stop = should_stop
        self.lin_name, self.lin_factor = make_linear_solver(
            opt.linear_solver, assembler.potential, opt.linear, assembler.ndof
        )
        self.upper = bool(getattr(self.lin_factor, "takes_upper_triangle", False))
        self.ndof = assembler.ndof
        pts = assembler.mesh.points
        self.length = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))  # mm
        self.history: list[dict] = []
        self.timings = {"assembly_s": 0.0, "linear_solve_s": 0.0, "pattern_s": 0.0}
        self.counts = {"tangent_assemblies": 0, "residual_assemblies": 0, "factorizations": 0}

    def assemble(self, u_flat, scale, tangent=True, forces=True):
        t = time.perf_counter()
        self.counts["tangent_assemblies" if tangent else "residual_assemblies"] += 1
        try:
            return self.assembler.assemble(u_flat, scale, tangent, forces)
        finally:
            self.timings["assembly_s"] += time.perf_counter() - t

    def negative_eigenvalues(self) -> int | None:
        """The inertia of the last matrix the linear solver factorized (None: not known,
        e.g. SuperLU's unsymmetric LU or the iterative solver)."""
        fn = getattr(self.lin_factor, "negative_eigenvalues", None)
        return None if fn is None else fn()

    def result(self, status, message, reports, limit_points=None) -> SolveResult:
        if hasattr(self.lin_factor, "iterations"):  # the iterative solver's Krylov iterations
            self.counts["krylov_iterations"] = int(self.lin_factor.iterations)
        return SolveResult(
            status,
            message,
            reports,
            self.history,
            self.lin_name,
            self.timings,
            self.counts,
            list(limit_points or []),
        )


class StageSystem:
    """The discrete equilibrium of one stage in its reduced unknowns q (free dofs and tie
    columns): R(q, lam) = T^T f_int(u(q, lam), s(lam)) - f_ext(lam), N, with u(q, lam) the full
    displacement (prescribed values at lam), s the stage's field scale."""

    def __init__(self, ctx: SolveContext, stage: Stage):
        self.ctx, self.stage = ctx, stage
        t0 = time.perf_counter()
        self.dm = DofMap.build(
            ctx.ndof, stage.dirichlet, stage.ties, stage.forces, ctx.assembler.mesh.n_nodes
        )
        self.pattern = SparsePattern(ctx.assembler.edof, self.dm.red, self.dm.n_red)
        ctx.timings["pattern_s"] += time.perf_counter() - t0
        zero = np.zeros(self.dm.n_red)
        n3 = 3 * ctx.assembler.mesh.n_nodes
        changes = self.state(zero, 1.0) != self.state(zero, 0.0)
        # moving: prescribed displacements change with lam (a prescribed potential that
        # ramps is a load like a field: the path predictors serve it)
        self.moving = bool(np.any(changes[:n3]))
        self.potential_moving = bool(np.any(changes[n3:]))
        # the reduced unknowns that are potentials: odd in lam where displacements are even
        red_phi = self.dm.red[n3:]
        self.odd = np.zeros(self.dm.n_red, bool)
        self.odd[red_phi[red_phi >= 0]] = True
        if getattr(ctx.lin_factor, "near_null_space", False):  # the iterative solver
            self._tell_near_null_space()

    def _tell_near_null_space(self) -> None:
        """The rigid-body modes of this stage's reduced unknowns, for the multigrid
        preconditioner."""
        mesh, red = self.ctx.assembler.mesh, self.dm.red
        B = reduce_modes(rigid_body_modes(mesh.points), red[: 3 * mesh.n_nodes], self.dm.n_red)
        self.ctx.lin_factor.set_near_null_space(B)

    # ------------------------------------------------------------------ pieces
    def state(self, q_, lam_):
        """The full displacement (ndof,) of reduced unknowns q_ at load factor lam_."""
        uf = self.dm.expand(q_)
        self.dm.prescribed_values(uf, lam_)
        return uf

    def reduce_from(self, u_full):
        """The reduced unknowns of a full displacement (ndof,)."""
        m = self.dm.red >= 0
        q = np.zeros(self.dm.n_red)
        q[self.dm.red[m]] = u_full[m]
        return q

    def residual(self, q_, lam_):
        """R(q_, lam_) (n_red,), N (raises NonPositiveJacobian)."""
        r, _, _ = self.ctx.assemble(self.state(q_, lam_), self.stage.field_scale(lam_), False)
        return self.dm.reduce(r) - self.dm.external_force(lam_)

    def load_derivative(self, q_, lam_, h: float = 1e-4):
        """dR/dlam at fixed q (n_red,), N: a central difference in lam, exact (to round-off)
        for every shipped load: a field enters the internal force squared (s(lam) = lam) and
        dead loads and prescribed values are linear in lam. For a field alone it equals
        2 lam times the electric part of the internal force (tests check both)."""
        return (self.residual(q_, lam_ + h) - self.residual(q_, lam_ - h)) / (2.0 * h)

    def factor(self, Ke):
        """The factorized reduced tangent of element matrices Ke: a solve(b) function."""
        ctx = self.ctx
        t = time.perf_counter()
        lu = ctx.lin_factor(self.pattern.csr(Ke, ctx.upper))
        ctx.counts["factorizations"] += 1
        ctx.timings["linear_solve_s"] += time.perf_counter() - t
        return lu

    def back_substitute(self, lu, b):
        t = time.perf_counter()
        try:
            return lu(b)
        finally:
            self.ctx.timings["linear_solve_s"] += time.perf_counter() - t

    def line_search(self, q_, dq, lam_, dlam=0.0):
        """The Newton step (q_ + alpha dq, lam_ + alpha dlam), alpha halved while the step
        inverts an element or gives a non-finite residual. Returns (alpha, q, lam, u_full, r,
        r_abs, rr, f_ext) or None."""
        alpha = 1.0
        for _ls in range(self.ctx.opt.line_search_steps + 1):
            q_try, lam_try = q_ + alpha * dq, lam_ + alpha * dlam
            uf_try = self.state(q_try, lam_try)
            try:
                r_t, ra_t, _ = self.ctx.assemble(
                    uf_try, self.stage.field_scale(lam_try), tangent=False
                )
                f_ext = self.dm.external_force(lam_try)
                rr_t = self.dm.reduce(r_t) - f_ext
                if np.isfinite(rr_t).all():
                    return alpha, q_try, lam_try, uf_try, r_t, ra_t, rr_t, f_ext
            except NonPositiveJacobian:
                pass
            alpha *= 0.5
        return None

    def chord_step(self, q_, dq, lam_, scale, f_ext, nr):
        """A step with an older factorization, kept only if it cuts the residual by
        ``chord_contraction``. Returns (q, u_full, r, r_abs, rr) or None."""
        q_c = q_ + dq
        try:
            uf_c = self.state(q_c, lam_)
            r_c, ra_c, _ = self.ctx.assemble(uf_c, scale, tangent=False)
        except NonPositiveJacobian:
            return None
        rr_c = self.dm.reduce(r_c) - f_ext
        if np.isfinite(rr_c).all() and np.linalg.norm(rr_c) < self.ctx.opt.chord_contraction * nr:
            return q_c, uf_c, r_c, ra_c, rr_c
        return None

    def _polish(self, q_, dq, lam_, scale, f_ext, nr, uf, r):
        """A converged iterate plus its last (small) Newton correction with the tangent at
        that iterate, kept if its residual is not larger: the answer then no longer depends
        on how close the path's predictor happened to start (the error left is of the order
        of the correction squared). Returns (q, u_full, r)."""
        q_n = q_ + dq
        uf_n = self.state(q_n, lam_)
        try:
            r_n, _, _ = self.ctx.assemble(uf_n, scale, tangent=False)
        except NonPositiveJacobian:
            return q_, uf, r
        nr_n = float(np.linalg.norm(self.dm.reduce(r_n) - f_ext))
        return (q_n, uf_n, r_n) if nr_n <= nr else (q_, uf, r)

    def dirichlet_predictor(self, q_, lam0, lam1):
        """Linear response of the free unknowns to the change of the prescribed values
        (and loads) from lam0 to lam1: K dq = -(r(u0) - f_ext(lam1) + K_fp du_p). Without
        it, a prescribed jump at the boundary inverts the elements next to it."""
        ctx, dm = self.ctx, self.dm
        u0 = self.state(q_, lam0)
        du_p = self.state(np.zeros_like(q_), lam1) - self.state(np.zeros_like(q_), lam0)
        try:
            r0, _, Ke0 = ctx.assemble(u0, self.stage.field_scale(lam0))
        except NonPositiveJacobian:
            return q_
        Kdu = np.zeros(ctx.ndof)
        for e, K in zip(ctx.assembler.edof, Ke0, strict=True):  # one per cell block
            Kdu += np.bincount(
                e.ravel(), np.einsum("eij,ej->ei", K, du_p[e]).ravel(), minlength=ctx.ndof
            )
        rhs = dm.reduce(r0 + Kdu) - dm.external_force(lam1)
        dq = self.back_substitute(self.factor(Ke0), -rhs)
        return q_ + dq if np.all(np.isfinite(dq)) else q_

    # ------------------------------------------------------------------ the Newton solve
    def newton(self, q_start, lam_, constraint=None, exact_check=False) -> NewtonResult:
        """Newton's method on R(q, lam) = 0 from q_start.

        Without ``constraint`` lam is fixed: modified Newton (chord steps on an older
        factorization while they contract the residual well), a fresh tangent otherwise, a
        halving line search against inverted elements. With a ``constraint`` (an object with
        ``correct(q, lam, dq_r, dq_t) -> dlam | None`` and ``violation(q, lam) -> float``, e.g.
        the arc-length sphere) lam is an
        unknown too: each iteration takes a fresh tangent, the two back-substitutions
        dq_r = -K^-1 R and dq_t = -K^-1 dR/dlam, and the step dq_r + dlam dq_t with the dlam
        the constraint picks. Converged: ||R|| <= rtol of the force scale and the next
        correction <= utol of max |u| (or an increment at round-off).

        ``exact_check``: that correction is measured with the tangent at the final iterate
        itself, not the last (older) factorization: past a soft mode's stiffening the older
        one can miss an error of 1e-4 of the displacements. The result then carries that
        factorization (``NewtonResult.factor``: the tangent at the converged state)."""
        ctx, opt, dm, stage = self.ctx, self.ctx.opt, self.dm, self.stage
        history, length = ctx.history, ctx.length
        norms: list[float] = []
        lu = None  # the factorization in use (of the current or an earlier state)
        fresh = False  # lu is the tangent at the current iterate q_

        def out(ok, q_, its, uf, r, why, lam_out, fref=0.0):
            factor = lu if fresh else None
            return NewtonResult(ok, q_, lam_out, its, uf, r, why, norms, fref, factor)

        scale = stage.field_scale(lam_)
        f_ext = dm.external_force(lam_)
        q_ = q_start.copy()
        uf = self.state(q_, lam_)
        try:
            r, r_abs, _ = ctx.assemble(uf, scale, tangent=False)
        except NonPositiveJacobian as exc:
            return out(False, q_, 0, uf, None, str(exc), lam_)
        rr = dm.reduce(r) - f_ext
        r0 = float(np.linalg.norm(rr))
        dq_inf = np.inf
        chords = 0  # chord steps taken with it
        max_chords = opt.max_chord_steps if constraint is None else 0
        fref = r0
        limit = opt.max_iterations
        it = 0
        while it < limit:
            it += 1
            if ctx.should_stop is not None and ctx.should_stop():
                raise Cancelled("stopped on request")
            # force scale: the absolute internal-force contributions, the dead loads and the
            # first residual of the increment (a free film under a field is stress-free in
            # total, so its internal forces vanish at equilibrium)
            fref = max(float(np.linalg.norm(dm.reduce(r_abs))), float(np.linalg.norm(f_ext)), r0)
            nr = float(np.linalg.norm(rr))
            norms.append(nr)
            history.append(
                dict(stage=stage.name, lam=lam_, iteration=it - 1, residual_norm=nr, reference=fref)
            )
            log.debug("%s lam=%.6g it=%d |r|=%.3e (ref %.3e)", stage.name, lam_, it - 1, nr, fref)
            if not np.isfinite(nr):
                return out(False, q_, it, uf, r, "non-finite residual", lam_, fref)
            if it == limit and limit < opt.max_iterations_steady and _steady(norms, fref):
                limit += STEADY_EXTENSION  # slow but steady (a non-smooth tail): carry on
            # fail fast: an increment still far from equilibrium after many iterations will
            # not converge; cutting it back now is cheaper than using every iteration
            if (it > 8 and nr > 0.1 * fref) or (it > 15 and nr > 1e-4 * fref):
                why = f"residual still {nr / fref:.1e} of the force scale"
                return out(False, q_, it, uf, r, why, lam_, fref)
            # converged on the residual, or on an increment at round-off level
            dq = None
            on_constraint = constraint is None or constraint.violation(q_, lam_) <= 1e-8
            if dq_inf <= 1e-12 * length and nr <= 1e-5 * fref and on_constraint:
                return out(True, q_, it - 1, uf, r, "", lam_, fref)
            if nr <= opt.rtol * fref and on_constraint:
                if exact_check and not fresh:
                    try:
                        _, _, Ke = ctx.assemble(uf, scale, forces=False)
                    except NonPositiveJacobian as exc:
                        return out(False, q_, it, uf, r, str(exc), lam_, fref)
                    lu, fresh, chords = self.factor(Ke), True, 0
                if lu is None:
                    return out(True, q_, it - 1, uf, r, "", lam_, fref)
                # a small residual is not enough where the structure is soft (a free
                # bilayer bends under tiny net moments): the correction the last
                # factorization gives for it must also be small against the displacements
                dq = self.back_substitute(lu, -rr)
                if float(np.abs(dq).max(initial=0.0)) <= opt.utol * max(
                    float(np.abs(uf).max(initial=0.0)), 1e-9 * length
                ):
                    if fresh and it == 1:  # the start was accepted as it came (a path
                        # predictor within the tolerance): take the one correction known, so
                        # that the answer does not depend on how close the predictor came
                        q_, uf, r = self._polish(q_, dq, lam_, scale, f_ext, nr, uf, r)
                        fresh = False  # (the factorization is of the state before it)
                    return out(True, q_, it - 1, uf, r, "", lam_, fref)
            # modified Newton: keep the factorization while chord steps contract the
            # residual well (each costs a residual and a back-substitution); else refresh
            step = None
            if lu is not None and chords < max_chords and not fresh:
                if dq is None:
                    dq = self.back_substitute(lu, -rr)
                if np.all(np.isfinite(dq)):
                    step = self.chord_step(q_, dq, lam_, scale, f_ext, nr)
                chords += 1
            if step is None:
                if not fresh:  # (the exact check's tangent is at this iterate already)
                    try:
                        _, _, Ke = ctx.assemble(uf, scale, forces=False)  # r is known
                    except NonPositiveJacobian as exc:
                        return out(False, q_, it, uf, r, str(exc), lam_, fref)
                    lu = self.factor(Ke)
                    dq = self.back_substitute(lu, -rr)
                chords = 0
                if not np.all(np.isfinite(dq)):
                    return out(False, q_, it, uf, r, "singular tangent", lam_, fref)
                dlam = 0.0
                if constraint is not None:
                    try:
                        dq_t = self.back_substitute(lu, -self.load_derivative(q_, lam_))
                    except NonPositiveJacobian as exc:
                        return out(False, q_, it, uf, r, str(exc), lam_, fref)
                    dlam = constraint.correct(q_, lam_, dq, dq_t)
                    if dlam is None:
                        why = "the arc-length constraint has no real root"
                        return out(False, q_, it, uf, r, why, lam_, fref)
                    dq = dq + dlam * dq_t
                ls = self.line_search(q_, dq, lam_, dlam)
                if ls is None:
                    why = "no admissible Newton step (det F <= 0)"
                    return out(False, q_, it, uf, r, why, lam_, fref)
                alpha, q_new, lam_, uf_n, r_n, ra_n, rr_n, f_ext = ls
                scale = stage.field_scale(lam_)
                step = (q_new, uf_n, r_n, ra_n, rr_n)
                log.debug("step length %.3g", alpha)
                if alpha < 1.0:
                    lu = None  # a damped step: the next one gets a fresh tangent
            q_new = step[0]
            dq_inf = float(np.abs(q_new - q_).max(initial=0.0))
            q_, uf, r, r_abs, rr = step
            fresh = False
        why = f"no convergence in {limit} iterations"
        return out(False, q_, limit, uf, r, why, lam_, fref)

    def report(self, q_, lam_, newton_iterations: int, increments: int) -> Report:
        """The converged state (q_, lam_) as a ``Report`` (one residual assembly)."""
        uf = self.state(q_, lam_)
        r_full, _, _ = self.ctx.assemble(uf, self.stage.field_scale(lam_), tangent=False)
        disp, phi = self.ctx.assembler.split(uf)
        return Report(
            stage=self.stage.name,
            lam=lam_,
            values=self.stage.values(lam_),
            u=disp.copy(),
            potential_V=None if phi is None else phi.copy(),
            state=uf.copy(),
            internal_force=r_full,
            field_scale=self.stage.field_scale(lam_),
            newton_iterations=newton_iterations,
            increments=increments,
            system=self,
        )
