"""The solve front: run a list of stages, each with the stepper the options choose.

``solve(assembler, stages, options, on_report, should_stop) -> SolveResult``: stages in
order, each starting from where the previous one ended; ``continuation = "adaptive"``
(default) steps every stage adaptively, ``"arc_length"`` traces the load-driven ones (no
moving prescribed displacement) past their limit points. A ``DeferredStage`` is built from
the reports so far when its turn comes. A stage with time loading (``Stage.time``) is
stepped in time (``solver.fem.stepping.time``), whatever the continuation; one that also has
inertia (``Stage.dynamics``) is integrated in time (``solver.fem.stepping.dynamic``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from frde.solver.fem.assembly import Assembler
from frde.solver.fem.memory import keep_freed_memory
from frde.solver.fem.stage import DeferredStage, NewtonOptions, Report, SolveResult, Stage
from frde.solver.fem.stepping import adaptive, arc_length, dynamic
from frde.solver.fem.stepping import time as time_stepping
from frde.solver.fem.stepping.run import SolveRun
from frde.solver.fem.system import SolveContext, StageSystem

STEPPERS = {"adaptive": adaptive.step, "arc_length": arc_length.step}
"""continuation -> the stepper of a load-driven stage (stages with moving prescribed
displacements are always stepped adaptively)."""


def solve(*args, **kwargs) -> SolveResult:
    """Run the stages in order (see ``_solve``). Trial states far from equilibrium may
    overflow; the iteration detects non-finite residuals itself, so no warnings are raised."""
    with np.errstate(over="ignore", invalid="ignore"):
        return _solve(*args, **kwargs)


def _solve(
    assembler: Assembler,
    stages: list[Stage | DeferredStage],
    options: NewtonOptions | None = None,
    on_report: Callable[[Report], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_step: Callable[[Report], None] | None = None,
) -> SolveResult:
    """Run the stages in order; a ``DeferredStage`` is built from the reports so far.
    ``on_step``: called with every accepted time step of a stage with inertia."""
    opt = options or NewtonOptions()
    if opt.continuation not in STEPPERS:
        raise ValueError(
            f"continuation must be one of {', '.join(map(repr, STEPPERS))}, "
            f"not {opt.continuation!r}"
        )
    keep_freed_memory()  # the iterations' large temporaries are reused, not re-faulted
    ctx = SolveContext(assembler, opt, should_stop)
    u = np.zeros(ctx.ndof)
    run = SolveRun(on_report=on_report, on_step=on_step)
    for planned in stages:
        stage = planned.build(run.reports) if isinstance(planned, DeferredStage) else planned
        system = StageSystem(ctx, stage)
        if stage.time is not None and stage.dynamics is not None:  # inertia
            stepper = dynamic.step
        elif stage.time is not None:  # time loading: the time stepper (any continuation)
            stepper = time_stepping.step
        else:
            stepper = STEPPERS["adaptive" if system.moving else opt.continuation]
        out = stepper(system, system.reduce_from(u), run)
        if out.status != "completed":
            return ctx.result(out.status, out.message, run.reports, run.limit_points)
        u = system.state(out.q, out.lam)
        if out.message and out.stop:  # arc length ended the path before lam = 1
            return ctx.result("completed", out.message, run.reports, run.limit_points)
    return ctx.result("completed", "", run.reports, run.limit_points)
