"""The registry of problems: every caller asks ``problem_of(case)`` (or ``PROBLEMS``)."""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from dataclasses import replace
from typing import Any

from frde.solver.problems.problem import Problem, dynamics_keys, mode_keys

_MODULES = {
    "bilayer": "bilayer",
    "pure_shear": "pure_shear",
    "tensile": "tensile",
    "film": "film",
    "mesh": "mesh_case",
}
"""Problem name -> its module in ``frde.solver.problems`` (each defines ``PROBLEM``)."""


def _with_mode_keys(p: Problem) -> Problem:
    """The problem whose step keys include its case's ``[modes]`` keys (solver.modes) and
    ``[dynamics]`` keys (solver.dynamics)."""

    def step_keys(case, keys=p.step_keys) -> set[str]:
        base = keys(case)
        return base | mode_keys(case) | dynamics_keys(case, base)

    return replace(p, step_keys=step_keys)


class _Problems(Mapping):
    """Problem name -> ``Problem``, each problem's module imported at its first look-up (a
    solve of one problem loads only its own: the mesh problem's gmsh front, for one, stays
    out of a bilayer's start-up)."""

    def __init__(self) -> None:
        self._loaded: dict[str, Problem] = {}

    def __getitem__(self, name: str) -> Problem:
        p = self._loaded.get(name)
        if p is None:
            module = importlib.import_module(f"frde.solver.problems.{_MODULES[name]}")
            p = self._loaded[name] = _with_mode_keys(module.PROBLEM)
            assert p.name == name, (p.name, name)
        return p

    def __iter__(self) -> Iterator[str]:
        return iter(_MODULES)

    def __len__(self) -> int:
        return len(_MODULES)


PROBLEMS: Mapping[str, Problem] = _Problems()


def problem_of(case: Any) -> Problem:
    """The registered problem of a parsed case (or of a problem name)."""
    name = case if isinstance(case, str) else case.problem
    try:
        return PROBLEMS[name]
    except KeyError:
        raise ValueError(f"problem: {name!r} is not one of {', '.join(PROBLEMS)}") from None


__all__ = ["PROBLEMS", "Problem", "problem_of"]
