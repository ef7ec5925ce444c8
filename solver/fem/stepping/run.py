"""What a solve's stages share while they step: the reports so far, the limit points passed,
the report callback (and, for dynamics, a callback of every time step: the last period's
amplitude) and the increment count (for ``max_substeps``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from frde.solver.fem.stage import Report


@dataclass
class SolveRun:
    reports: list[Report] = field(default_factory=list)
    limit_points: list[Report] = field(default_factory=list)  # arc length: each one passed
    on_report: Callable[[Report], None] | None = None
    on_step: Callable[[Report], None] | None = None  # dynamics: every accepted time step
    substeps: int = 0  # increments tried so far, over all stages
    time_s: float = 0.0  # the time the stages with time loading have passed, s

    def emit(self, rep: Report) -> None:
        """Keep a converged report and tell the caller."""
        self.reports.append(rep)
        if self.on_report is not None:
            self.on_report(rep)
