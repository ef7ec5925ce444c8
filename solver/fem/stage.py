"""The types of a solve: stages (and stages built from the reports before them), the Newton
options, a converged report, the outcome of a Newton solve, of a stage and of the whole solve.

A solve runs a list of stages; each ramps its load factor lam from 0 to 1 and reports at
``n_reports`` equally spaced values. A ``DeferredStage`` is a stage that can only be built
once the stages before it have run (it holds a reaction the previous stage ended with).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from frde.solver.fem.constraints import Dirichlet, NodalForces, Tie
from frde.solver.fem.time_loading import TimeLoading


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
    time: TimeLoading | None = None
    """lam as a function of time (viscoelasticity): the time stepper steps the stage in time
    (``solver.fem.stepping.time``); None: load stepping, no time passes."""
    dynamics: Any = None
    """With ``time``: inertia (``solver.fem.stepping.dynamic.DynamicSettings``, the mass, the
    scheme, damping and step): the stage is integrated in time with M a + C v + R = F."""


@dataclass
class NewtonOptions:
    rtol: float = 1e-8  # on ||r|| relative to the scale of the internal forces
    utol: float = 1e-6  # the correction for the last residual, relative to max |u|
    max_iterations: int = 25
    max_iterations_steady: int = 100  # while the residual falls steadily (system._steady)
    min_increment: float = 1e-4  # of a stage's load range
    max_substeps: int = 2000
    grow: float = 1.5
    cut: float = 0.25
    easy_iterations: int = 5
    line_search_steps: int = 4
    predictor_points: int = 4  # converged states the load-driven predictor extrapolates (cubic)
    path_slopes: bool = True  # adaptive: Hermite predictor on the path's slopes (displacements)
    max_chord_steps: int = 3  # steps with an older factorization before a fresh tangent
    chord_contraction: float = 0.5  # a chord step must cut ||r|| by this factor to be kept
    linear_solver: str | None = None  # the direct solver: "scipy" | "pardiso" | None (auto)
    linear: str = "auto"  # "direct" | "iterative" | "auto" (iterative for large cases)
    continuation: str = "adaptive"  # "adaptive" | "arc_length" (load-driven stages)
    max_steps: int = 200  # arc length: converged steps per stage before it stops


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
    potential_V: np.ndarray | None = None  # (n_nodes,) V, the potential formulation only
    state: np.ndarray | None = None  # (ndof,) the flat unknowns (displacements, potentials)
    history: Any = None  # viscoelastic: the committed history (Assembler.history_snapshot)
    system: object | None = None  # the StageSystem it converged in (its constraints: modes)
    velocity: np.ndarray | None = None  # (n_nodes, 3) mm/s, dynamics only
    tangent: Any = None
    """(solve, negative): the factorized reduced tangent at this state and its number of
    negative eigenvalues (None: unknown), or None. Valid only while the solve's linear solver
    holds that factorization: in the report callback (the modes' shift-invert reuses it)."""


@dataclass
class SolveResult:
    status: str  # "completed" | "limit_point" | "failed"
    message: str
    reports: list[Report]
    history: list[dict]
    linear_solver: str
    timings: dict  # seconds in assembly, linear solves, sparsity patterns
    counts: dict = field(default_factory=dict)  # tangent/residual assemblies, factorizations
    limit_points: list[Report] = field(default_factory=list)  # arc length: each one passed


@dataclass
class NewtonResult:
    """The outcome of one Newton solve (``StageSystem.newton``)."""

    converged: bool
    q: np.ndarray  # (n_red,) the last iterate's reduced unknowns, mm
    lam: float  # its load factor (moves only under a constraint)
    iterations: int  # Newton corrections taken
    u: np.ndarray  # (ndof,) the full displacement of the last iterate, mm
    r: np.ndarray | None  # (ndof,) its internal force, N (None if it could not be assembled)
    reason: str  # why not converged ("" when converged)
    residual_norms: list[float] = field(default_factory=list)  # ||R|| per iterate, N
    reference: float = 0.0  # the force scale the residual is measured against, N
    factor: Callable[[np.ndarray], np.ndarray] | None = None
    """The factorized tangent at ``q`` (a solve(b) function; None: not computed there)."""


@dataclass
class DeferredStage:
    """A stage built from the reports so far (``build(reports) -> Stage``), when the stages
    before it have run; ``n_reports`` is the number of reports it will make."""

    name: str
    n_reports: int
    build: Callable[[list[Report]], Stage]


@dataclass
class StageOutcome:
    """How a stepper left a stage: its status and message, the last converged state and
    whether the path ended there (arc length: it returned to lam = 0 or used max_steps)."""

    status: str
    message: str
    q: np.ndarray
    lam: float
    stop: bool = False
