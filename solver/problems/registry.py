"""The registry of problems: every caller asks ``problem_of(case)`` (or ``PROBLEMS``)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from frde.solver.problems import bilayer, film, mesh_case, pure_shear, tensile
from frde.solver.problems.problem import Problem, dynamics_keys, mode_keys

PROBLEMS: dict[str, Problem] = {
    p.name: p
    for p in (bilayer.PROBLEM, pure_shear.PROBLEM, tensile.PROBLEM, film.PROBLEM, mesh_case.PROBLEM)
}


def _with_mode_keys(p: Problem) -> Problem:
    """The problem whose step keys include its case's ``[modes]`` keys (solver.modes) and
    ``[dynamics]`` keys (solver.dynamics)."""

    def step_keys(case, keys=p.step_keys) -> set[str]:
        base = keys(case)
        return base | mode_keys(case) | dynamics_keys(case, base)

    return replace(p, step_keys=step_keys)


PROBLEMS = {name: _with_mode_keys(p) for name, p in PROBLEMS.items()}


def problem_of(case: Any) -> Problem:
    """The registered problem of a parsed case (or of a problem name)."""
    name = case if isinstance(case, str) else case.problem
    try:
        return PROBLEMS[name]
    except KeyError:
        raise ValueError(f"problem: {name!r} is not one of {', '.join(PROBLEMS)}") from None


__all__ = ["PROBLEMS", "Problem", "problem_of"]
