"""Implicit time integration with inertia of one stage whose load follows time.

The stage (``Stage.time`` a ``TimeLoading``, ``Stage.dynamics`` a ``DynamicSettings``) solves
the semi-discrete equation of motion on its reduced unknowns q (free dofs, tie columns)

    M a_{n+1-am} + C v_{n+1-af} + R(q_{n+1-af}, lam(t_{n+1-af})) = 0,
    x_{n+1-a} = (1 - a) x_{n+1} + a x_n,

R the static residual of the stage (internal force less dead loads, prescribed values and
field at lam), M the consistent mass (``solver.fem.mass``; potentials carry none), C the
Rayleigh damping alpha M + beta K0 (K0 the mechanical block of the tangent at the state the
stage starts from before its load acts, lam = 0: a constant matrix). Newmark's updates tie
u, v and a:

    u_{n+1} = u_n + dt v_n + dt^2 ((1/2 - beta) a_n + beta a_{n+1}),
    v_{n+1} = v_n + dt ((1 - gamma) a_n + gamma a_{n+1}).

``generalized_alpha`` (Chung & Hulbert 1993): am = (2 rho - 1)/(rho + 1), af = rho/(rho + 1),
gamma = 1/2 - am + af, beta = (1 - am + af)^2 / 4, rho = rho_inf the spectral radius as
dt -> inf (second order, unconditionally stable, high modes damped); ``newmark``: am = af =
0, gamma = 1/2, beta = 1/4 (average acceleration: no numerical damping, the period elongated
by Omega^2/12 at Omega = omega dt).

Newton's unknowns are the alpha-level values w = q_{n+1-af}; the effective tangent is
K(w) + c_m M + c_c C with c_m = (1 - am) / ((1 - af) beta dt^2), c_c = gamma / (beta dt), on
the stage's sparse pattern and linear solver; its factorization is kept across iterations and
steps of the same dt while a step with it cuts the residual by ``CHORD_CONTRACTION``. The
potential unknowns carry no mass: their rows are the plain equilibrium (Gauss's law) at the
alpha level, and with af > 0 they are solved again at t_{n+1} (u_{n+1} held) so that every
step's state satisfies Gauss's law. Viscoelastic branches are evaluated with dt_s =
(1 - af) dt at the alpha level and their history is committed at the accepted state with dt.

Start: the state the stage starts from, at rest (or a given velocity), its load lam(0) applied
at once (a step), and the acceleration that balances it, M a_0 = -R(q_0, lam(0)) - C v_0.
Steps: the nominal dt (``time_step_s``, else the shorter of the period of the lowest mode at
the start state before the load, lam = 0, and of a sine drive, over ``steps_per_period``),
equal within each interval between report times and breakpoints (steps land on both). A
step whose Newton solve fails is retried from the state at t (no predictor), then cut
(``NewtonOptions.cut``) and grown back (x2); below ``MIN_STEP_OF_NOMINAL`` of the nominal
step the stage ends with status ``failed`` (what converged is kept, the last state reported).

Every accepted step is handed to ``SolveRun.on_step`` (when set) as a ``Report`` with
``time_s``, the velocity and the support reactions including inertia (internal force +
M a + C v); the report times are emitted as usual.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from frde.solver.fem.assembly import NonPositiveJacobian
from frde.solver.fem.stage import Cancelled, Report, StageOutcome
from frde.solver.fem.stepping.run import SolveRun
from frde.solver.fem.system import StageSystem

log = logging.getLogger("frde.dynamics")

SCHEMES = ("generalized_alpha", "newmark")
GROW = 2.0
MIN_STEP_OF_NOMINAL = 1e-3
"""A step cut below this fraction of the nominal step ends the stage (status failed)."""
CHORD_CONTRACTION = 0.25
"""A step with an older factorization of the effective tangent is kept when it cuts the
residual at least by this factor; else the tangent is refreshed."""
MAX_CHORDS = 10
STEP_SLACK = 1e-6
"""An interval between stops takes ceil(length / dt - this) equal steps (a step may exceed
the nominal one by this fraction rather than add a sliver step)."""
"""Chord steps per time step before the tangent is refreshed."""


def scheme_parameters(scheme: str, rho_inf: float = 0.8) -> tuple[float, float, float, float]:
    """(alpha_m, alpha_f, gamma, beta) of a scheme (see the module doc)."""
    if scheme == "newmark":
        return 0.0, 0.0, 0.5, 0.25
    if scheme == "generalized_alpha":
        if not 0.0 <= rho_inf <= 1.0:
            raise ValueError(f"rho_inf (= {rho_inf}) must lie in [0, 1]")
        am = (2.0 * rho_inf - 1.0) / (rho_inf + 1.0)
        af = rho_inf / (rho_inf + 1.0)
        return am, af, 0.5 - am + af, 0.25 * (1.0 - am + af) ** 2
    raise ValueError(f"scheme must be one of {SCHEMES}, not {scheme!r}")


@dataclass
class DynamicSettings:
    """Inertia of a stage: the element masses (one (ne, n_edof, n_edof) array per cell block,
    t), the scheme, Rayleigh damping C = alpha_per_s M + beta_s K0 (s^-1, s), the nominal time
    step (s; None: the lowest period and a sine's over ``steps_per_period``), whether reports
    carry velocities. The stepper fills ``info`` (the step it took, the lowest frequency it
    found, steps, failures)."""

    element_mass: list[np.ndarray]
    scheme: str = "generalized_alpha"
    rho_inf: float = 0.8
    alpha_per_s: float = 0.0
    beta_s: float = 0.0
    time_step_s: float | None = None
    steps_per_period: int = 30
    velocities: bool = True  # the reports carry the nodal velocities (Report.velocity)
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        scheme_parameters(self.scheme, self.rho_inf)
        if self.alpha_per_s < 0 or self.beta_s < 0:
            raise ValueError("alpha_per_s and beta_s must be >= 0")
        if self.time_step_s is not None and not self.time_step_s > 0:
            raise ValueError("time_step_s must be > 0")


def step(system: StageSystem, q: np.ndarray, run: SolveRun) -> StageOutcome:
    """The stepper (``solver.fem.solve``): the stage from rest at q over its duration."""
    return integrate(system, q, run)


def integrate(
    system: StageSystem, q0: np.ndarray, run: SolveRun, v0: np.ndarray | None = None
) -> StageOutcome:
    """Integrate the stage in time from q0 with velocity v0 (reduced, mm/s; None: at rest)."""
    return _Integrator(system, run).run(q0, v0)


class _Integrator:
    def __init__(self, system: StageSystem, run: SolveRun):
        self.system, self.run_ = system, run
        self.ctx, self.stage = system.ctx, system.stage
        self.dyn: DynamicSettings = self.stage.dynamics
        self.tl = self.stage.time
        self.asm, self.opt, self.dm = self.ctx.assembler, self.ctx.opt, system.dm
        self.am, self.af, self.gamma, self.beta = scheme_parameters(
            self.dyn.scheme, self.dyn.rho_inf
        )
        self.Me = self.dyn.element_mass
        self.M = system.pattern.matrix(self.Me).tocsr()
        self.massive = self.M.diagonal() > 0
        self.massless = np.flatnonzero(~self.massive)
        self.Ce: list[np.ndarray] | None = None
        self.C = None
        self.lu = None  # the effective tangent's factorization, and the dt it is for
        self.lu_dt = None

    # ------------------------------------------------------------------ pieces
    def _damping(self, q: np.ndarray, lam: float) -> None:
        """C = alpha M + beta K0 (K0: the tangent at (q, lam), its potential rows and
        columns left out), element-wise and reduced."""
        a, b = self.dyn.alpha_per_s, self.dyn.beta_s
        if a == 0.0 and b == 0.0:
            return
        Ce = [a * Me for Me in self.Me]
        if b:
            _, _, K0 = self.ctx.assemble(
                self.system.state(q, lam), self.stage.field_scale(lam), forces=False
            )
            for blk, K, C in zip(self.asm.blocks, K0, Ce, strict=True):
                Km = K.copy()
                Km[:, 3 * blk.nn :, :] = 0.0  # potentials: no damping
                Km[:, :, 3 * blk.nn :] = 0.0
                C += b * Km
        self.Ce = Ce
        self.C = self.system.pattern.matrix(Ce).tocsr()

    def _full_product(self, Xe: list[np.ndarray], x_full: np.ndarray) -> np.ndarray:
        """sum_e X_e x_e over the blocks, on every dof (ndof,)."""
        out = np.zeros(self.ctx.ndof)
        for blk, X in zip(self.asm.blocks, Xe, strict=True):
            e = blk.edof
            out += np.bincount(
                e.ravel(), np.einsum("eij,ej->ei", X, x_full[e]).ravel(), minlength=self.ctx.ndof
            )
        return out

    def _settle_massless(self, q: np.ndarray, lam: float) -> tuple[np.ndarray, bool]:
        """The massless unknowns (potentials) of q solved from their rows of R(q, lam) = 0,
        the others held: Newton on that block (Gauss's law: linear in the potential)."""
        if not len(self.massless):
            return q, True
        ml, q = self.massless, q.copy()
        scale = self.stage.field_scale(lam)
        f_ext = self.dm.external_force(lam)
        for _ in range(self.opt.max_iterations):
            uf = self.system.state(q, lam)
            r, r_abs, _ = self.ctx.assemble(uf, scale, tangent=False)
            R = self.dm.reduce(r) - f_ext
            fref = max(float(np.linalg.norm(self.dm.reduce(r_abs))), float(np.linalg.norm(f_ext)))
            if np.linalg.norm(R[ml]) <= self.opt.rtol * fref:
                return q, True
            _, _, Ke = self.ctx.assemble(uf, scale, forces=False)
            K = self.system.pattern.matrix(Ke).tocsr()[ml][:, ml].tocsc()
            import scipy.sparse.linalg as spla  # (~0.1 s: only where a transient runs)

            dphi = spla.spsolve(K, -R[ml])
            if not np.all(np.isfinite(dphi)):
                return q, False
            q[ml] += dphi
        return q, False

    def _kinematics(self, w, q, v, a, dt):
        """u, v, a at t_{n+1} and a, v at the alpha levels, from the alpha-level w."""
        am, af, g, b = self.am, self.af, self.gamma, self.beta
        u1 = (w - af * q) / (1.0 - af)
        a1 = (u1 - q - dt * v - dt * dt * (0.5 - b) * a) / (b * dt * dt)
        a1[self.massless] = 0.0
        v1 = v + dt * ((1.0 - g) * a + g * a1)
        return u1, v1, a1, (1.0 - am) * a1 + am * a, (1.0 - af) * v1 + af * v

    def _inertia(self, aa, va) -> np.ndarray:
        f = self.M @ aa
        if self.C is not None:
            f = f + self.C @ va
        return f

    def _residual(self, w, lam, kin):
        """(R_dyn (n_red,), r (ndof,), r_abs (ndof,), u_full, inertia (n_red,))."""
        uf = self.system.state(w, lam)
        r, r_abs, _ = self.ctx.assemble(uf, self.stage.field_scale(lam), tangent=False)
        f_in = self._inertia(kin[3], kin[4])
        return self.dm.reduce(r) - self.dm.external_force(lam) + f_in, r, r_abs, uf, f_in

    def _factor(self, uf, lam, dt):
        cm = (1.0 - self.am) / ((1.0 - self.af) * self.beta * dt * dt)
        cc = self.gamma / (self.beta * dt)
        _, _, Ke = self.ctx.assemble(uf, self.stage.field_scale(lam), forces=False)
        for i, (K, Me) in enumerate(zip(Ke, self.Me, strict=True)):
            K += cm * Me
            if self.Ce is not None:
                K += cc * self.Ce[i]
        self.lu, self.lu_dt = self.system.factor(Ke), dt

    # ------------------------------------------------------------------ one step
    def _newton(self, q, v, a, t: float, dt: float, predict: bool = True):
        """One time step from t: (ok, w, kinematics, r at w, iterations, reason). The guess
        is the constant-acceleration one (``predict``) or the state at t."""
        ctx, opt, dm = self.ctx, self.opt, self.dm
        lam_a = self.tl.factor(t + (1.0 - self.af) * dt)
        f_ext = dm.external_force(lam_a)
        w = q + (1.0 - self.af) * (dt * v + 0.5 * dt * dt * a) if predict else q.copy()
        if self.lu_dt is None or abs(self.lu_dt - dt) > 1e-9 * dt:  # c_m, c_c changed
            self.lu = None
        if self.asm.has_history:
            self.asm.dt_s = (1.0 - self.af) * dt
        kin = self._kinematics(w, q, v, a, dt)
        try:
            rr, r, r_abs, uf, f_in = self._residual(w, lam_a, kin)
        except NonPositiveJacobian as exc:
            return False, w, kin, None, 0, str(exc)
        chords, fresh, dw_inf = 0, False, np.inf
        for it in range(opt.max_iterations + 1):
            if ctx.should_stop is not None and ctx.should_stop():
                raise Cancelled("stopped on request")
            nr = float(np.linalg.norm(rr))
            fref = max(
                float(np.linalg.norm(dm.reduce(r_abs))),
                float(np.linalg.norm(f_ext)),
                float(np.linalg.norm(f_in)),
            )
            ctx.history.append(dict(stage=self.stage.name, lam=lam_a, iteration=it,
                                    residual_norm=nr, reference=fref))  # fmt: skip
            if not np.isfinite(nr):
                return False, w, kin, r, it, "non-finite residual"
            # converged: a residual within rtol and a correction within utol; or a correction
            # at round-off (the nearly incompressible stress has a noise floor of ~1e-8)
            umax = max(float(np.abs(uf).max(initial=0.0)), 1e-9 * ctx.length)
            small = dw_inf <= opt.utol * umax
            stalled = dw_inf <= max(1e-3 * opt.utol * umax, 1e-12 * ctx.length)
            if (nr <= opt.rtol * fref and (small or nr <= 1e-3 * opt.rtol * fref)) or (
                stalled and nr <= 1e-5 * fref
            ):
                return True, w, kin, r, it, ""
            if it == opt.max_iterations:
                break
            if it > 8 and nr > 0.1 * fref:
                return False, w, kin, r, it, f"residual still {nr / fref:.1e} of the force scale"
            if self.lu is None or chords >= MAX_CHORDS:
                try:
                    self._factor(uf, lam_a, dt)
                except NonPositiveJacobian as exc:
                    return False, w, kin, r, it, str(exc)
                chords, fresh = 0, True
            dw = self.system.back_substitute(self.lu, -rr)
            if not np.all(np.isfinite(dw)):
                return False, w, kin, r, it, "singular effective tangent"
            alpha, trial = 1.0, None
            for _ls in range(opt.line_search_steps + 1):
                w_t = w + alpha * dw
                kin_t = self._kinematics(w_t, q, v, a, dt)
                try:
                    trial = (w_t, kin_t, *self._residual(w_t, lam_a, kin_t))
                    if np.all(np.isfinite(trial[2])):
                        break
                except NonPositiveJacobian:
                    pass
                trial = None
                alpha *= 0.5
                if not fresh:  # an older tangent: refresh it before damping the step
                    break
            floor = max(1e-3 * opt.utol * umax, 1e-12 * ctx.length)
            tiny = float(np.abs(dw).max(initial=0.0)) <= floor
            if trial is None or (
                not fresh and not tiny and np.linalg.norm(trial[2]) > CHORD_CONTRACTION * nr
            ):
                if fresh:
                    return False, w, kin, r, it, "no admissible Newton step (det F <= 0)"
                self.lu = None  # the old tangent did not contract: a fresh one, same state
                continue
            w, kin, rr, r, r_abs, uf, f_in = trial
            dw_inf = float(np.abs(alpha * dw).max(initial=0.0))
            chords += 0 if fresh else 1
            # the next iterate's tangent is an older one: kept for a chord step only where
            # Newton contracts well already (else a rejected chord costs a residual)
            if alpha < 1.0 or (fresh and np.linalg.norm(rr) > 0.1 * nr):
                self.lu = None
            fresh = False
        why = f"no convergence in {opt.max_iterations} iterations"
        return False, w, kin, r, opt.max_iterations, why

    def _report(self, q1, v1, a1, lam1, lam0, dt, t_abs, r_full, its, incs) -> Report:
        """The state at t_{n+1} as a ``Report``: reactions with inertia, velocities."""
        system, asm = self.system, self.asm
        uf = system.state(q1, lam1)
        scale = self.stage.field_scale(lam1)
        if r_full is None:
            r_full, _, _ = self.ctx.assemble(uf, scale, tangent=False)
        a_full = self.dm.expand(a1)
        v_full = self.dm.expand(v1)
        if dt > 0:  # prescribed values moving in time: their velocity (their inertia is left out)
            zero = np.zeros_like(q1)
            m = self.dm.red < 0
            v_full[m] = ((system.state(zero, lam1) - system.state(zero, lam0)) / dt)[m]
        f_in = self._full_product(self.Me, a_full)
        if self.Ce is not None:
            f_in += self._full_product(self.Ce, v_full)
        disp, phi = asm.split(uf)
        n = asm.mesh.n_nodes
        return Report(
            stage=self.stage.name,
            lam=lam1,
            values={**self.stage.values(lam1), "time_s": t_abs},
            u=disp.copy(),
            potential_V=None if phi is None else phi.copy(),
            state=uf.copy(),
            internal_force=r_full + f_in,
            field_scale=scale,
            newton_iterations=its,
            increments=incs,
            system=system,
            velocity=v_full[: 3 * n].reshape(n, 3).copy() if self.dyn.velocities else None,
        )

    def _nominal_step(self, q, lam0) -> tuple[float | None, str]:
        """The nominal dt (s) and '' or why there is none."""
        dyn, info = self.dyn, self.dyn.info
        if dyn.time_step_s is not None:
            return dyn.time_step_s, ""
        import scipy.sparse.linalg as spla
        from frde.solver.fem.modes import ModeSolver

        periods = []
        try:
            rep = self.system.report(q, lam0, 0, 0)
            f1 = float(ModeSolver(self.asm, self.Me, count=1).solve(rep).frequencies_Hz[0])
            info["lowest_frequency_Hz"] = f1
            if f1 > 0:
                periods.append(1.0 / f1)
        except (ValueError, RuntimeError, ArithmeticError, spla.ArpackError) as exc:
            log.info("%s: no lowest mode at the start (%s)", self.stage.name, exc)
        if self.tl.period_s is not None:
            periods.append(self.tl.period_s)
        if not periods:
            return None, (
                f"stage {self.stage.name!r}: the start state has no positive lowest frequency "
                "(a free or unstable body) to choose the time step from: give "
                "dynamics.time_step_s"
            )
        return min(periods) / dyn.steps_per_period, ""

    # ------------------------------------------------------------------ the stage
    def run(self, q0, v0) -> StageOutcome:
        system, run, opt, tl, asm = self.system, self.run_, self.opt, self.tl, self.asm
        ctx, info = self.ctx, self.dyn.info
        t0 = run.time_s
        T = tl.duration_s
        lam = tl.factor(0.0)
        asm.dt_s = 0.0
        q = q0.copy()
        v = np.zeros_like(q) if v0 is None else np.asarray(v0, float).copy()
        v[self.massless] = 0.0
        q, ok = self._settle_massless(q, lam)
        if not ok:
            return StageOutcome("failed", "dynamics: no potential field at t = 0", q, lam)
        # the state before the stage's load acts (lam = 0): the damping's K0 and the lowest
        # mode (a step load applied at once may leave the start state itself unstable)
        self._damping(q, 0.0)
        dt_nom, why = self._nominal_step(q, 0.0)
        if dt_nom is None:
            return StageOutcome("failed", why, q, lam)
        info.update(time_step_s=dt_nom, steps=0, steps_failed=0, scheme=self.dyn.scheme)
        if asm.has_history:  # dt = 0: Cv stay, Cbar_n of the exponential update is this state's
            asm.commit(system.state(q, lam))
        # the acceleration that balances the load at t = 0 (a step load acts at once)
        R0 = system.residual(q, lam) + (0.0 if self.C is None else self.C @ v)
        a = np.zeros_like(q)
        mv = self.massive
        if mv.any():
            import scipy.sparse.linalg as spla

            a[mv] = spla.spsolve(self.M[mv][:, mv].tocsc(), -R0[mv])
        reports = [r for r in tl.report_times_s]
        stops = sorted({*(s for s in tl.times_s[1:]), *(r for r in reports if r > 0), T})
        planned = sum(
            math.ceil((b - a_) / dt_nom - STEP_SLACK)
            for a_, b in zip([0.0, *stops], stops, strict=False)
        )
        if run.substeps + planned > opt.max_substeps:
            msg = (
                f"dynamics: stage {self.stage.name!r} needs {planned} time steps of "
                f"{dt_nom:.4g} s, more than solver.max_substeps = {opt.max_substeps}: raise it "
                "or give a larger dynamics.time_step_s"
            )
            return StageOutcome("failed", msg, q, lam)
        its = incs = 0
        on_step = run.on_step
        at_zero = bool(reports) and reports[0] <= 0.0
        if at_zero or on_step is not None:  # the start: traced, and reported if asked
            rep = self._report(q, v, a, lam, lam, 0.0, t0, None, 0, 0)
            rep.history = asm.history_snapshot() if asm.has_history else None
            if on_step is not None:
                on_step(rep)
            if at_zero:
                run.emit(rep)
                reports.pop(0)
        t, k, cut_dt, last_emitted = 0.0, 0, None, 0.0
        eps_t = 1e-12 * max(T, 1e-300)
        while k < len(stops):
            s_next = stops[k]
            remaining = s_next - t
            if remaining <= eps_t:
                t, k = s_next, k + 1
                continue
            if cut_dt is None:
                dt = remaining / math.ceil(remaining / dt_nom - STEP_SLACK)
            else:
                dt = min(cut_dt, remaining)
                if remaining - dt < 1e-9 * remaining:
                    dt = remaining
            run.substeps += 1
            ok, w, kin, r_w, n_it, why = self._newton(q, v, a, t, dt)
            if not ok:  # the guess from the state at t (a step load's first acceleration
                its += n_it  # is large and concentrated: its guess may invert elements)
                self.lu = None
                ok, w, kin, r_w, n_it, why = self._newton(q, v, a, t, dt, predict=False)
            its += n_it
            if not ok:
                asm.dt_s = 0.0
                info["steps_failed"] += 1
                ctx.counts["time_steps_failed"] = ctx.counts.get("time_steps_failed", 0) + 1
                cut_dt = dt * opt.cut
                self.lu = None
                log.info("%s: t %.6g failed (%s); dt cut to %.3g", self.stage.name,
                         t0 + t + dt, why, cut_dt)  # fmt: skip
                if cut_dt < MIN_STEP_OF_NOMINAL * dt_nom:
                    if t > last_emitted:  # the last converged state, reported
                        rep = self._report(q, v, a, lam, lam, 0.0, t0 + t, None, its, incs)
                        rep.history = asm.history_snapshot() if asm.has_history else None
                        run.emit(rep)
                    run.time_s = t0 + t
                    msg = (
                        f"dynamics: no converged time step beyond t = {t0 + t:.6g} s in stage "
                        f"{self.stage.name!r} (the step fell below {MIN_STEP_OF_NOMINAL:g} of "
                        f"{dt_nom:.4g} s: {why})"
                    )
                    return StageOutcome("failed", msg, q, lam)
                continue
            u1, v1, a1 = kin[0], kin[1], kin[2]
            t_new = s_next if s_next - (t + dt) <= eps_t else t + dt
            lam1 = tl.factor(t_new)
            q1 = u1
            r_full = r_w if self.af == 0.0 else None
            if self.af != 0.0 and len(self.massless):
                q1 = u1.copy()
                q1[self.massless] = w[self.massless]
                asm.dt_s = dt if asm.has_history else 0.0
                q1, ok = self._settle_massless(q1, lam1)
            if asm.has_history:
                asm.dt_s = dt
            is_report = bool(reports) and abs(t_new - reports[0]) <= 1e-9 * max(reports[0], 1e-300)
            rep = None
            if is_report or on_step is not None:
                rep = self._report(q1, v1, a1, lam1, lam, dt, t0 + t_new, r_full, its, incs + 1)
            if asm.has_history:
                asm.restore_history(asm.updated_history(system.state(q1, lam1), dt_s=dt))
            asm.dt_s = 0.0
            if rep is not None:
                rep.history = asm.history_snapshot() if asm.has_history else None
            ctx.counts["time_steps"] = ctx.counts.get("time_steps", 0) + 1
            info["steps"] += 1
            q, v, a, lam, t = q1, v1, a1, lam1, t_new
            incs += 1
            if cut_dt is not None:
                cut_dt *= GROW
                if cut_dt >= dt_nom:
                    cut_dt = None
            if on_step is not None:
                on_step(rep)
            if is_report:
                run.emit(rep)
                last_emitted = t
                its = incs = 0
                reports.pop(0)
            if t >= s_next - eps_t:
                k += 1
        run.time_s = t0 + T
        return StageOutcome("completed", "", q, lam)
