"""The modes at shift 0 reuse the Newton's factorization of the converged tangent (PARDISO
hands over its inertia too): the same frequencies and Sturm count as the modes' own
assembly and factorization, with no factorization of their own."""

from __future__ import annotations

import frde.solver.fem.modes as fem_modes
import numpy as np
import pytest
from frde.solver.fem.solve import solve
from frde.solver.modes import modes_for
from frde.solver.problems.registry import problem_of
from frde.solver.run import resolve_case


def _modes_of_a_bilayer(reuse: bool, monkeypatch):
    monkeypatch.setattr(fem_modes, "REUSE_NEWTON_FACTORIZATION", reuse)
    case = resolve_case({
        "loading": {"voltage_V": 3000.0, "increments": 2},
        "mesh": {"elements_length": 16, "elements_width": 2, "elements_per_layer": 1},
        "modes": {"count": 4},
    })  # fmt: skip
    setup = problem_of(case).build(case)
    asm = setup.assembler()
    modes = modes_for(case, setup, asm)
    rows = []
    res = solve(asm, setup.stages, setup.options, lambda rep: rows.append(modes.evaluate(rep)))
    assert res.status == "completed"
    return rows, modes.solver.reused, res.linear_solver


def test_modes_reuse_the_newton_factorization_with_the_same_answer(monkeypatch):
    pytest.importorskip("pypardiso")
    monkeypatch.setenv("FRDE_LINEAR_SOLVER", "pardiso")
    own, n_own, _ = _modes_of_a_bilayer(False, monkeypatch)
    reused, n_reused, lin = _modes_of_a_bilayer(True, monkeypatch)
    assert lin == "pardiso" and n_own == 0
    assert n_reused == len(reused) == 2  # every report
    for a, b in zip(own, reused, strict=True):
        fa = np.array([a[f"frequency_{j}_Hz"] for j in range(1, 5)])
        fb = np.array([b[f"frequency_{j}_Hz"] for j in range(1, 5)])
        assert np.abs(fa - fb).max() <= 1e-6 * np.abs(fa).max()
        assert a["unstable_modes"] == b["unstable_modes"] == 0


def test_superlu_keeps_the_modes_own_factorization(monkeypatch):
    """SuperLU's unsymmetric LU tells no inertia: the modes factorize on their own (and keep
    their Sturm count)."""
    monkeypatch.setenv("FRDE_LINEAR_SOLVER", "scipy")
    rows, n_reused, lin = _modes_of_a_bilayer(True, monkeypatch)
    assert lin == "scipy" and n_reused == 0
    assert all(r["unstable_modes"] == 0 for r in rows)


def test_arpack_needs_no_product_with_k():
    """The reuse hands ARPACK an operator for K that fails if used: shift-invert never does."""
    with pytest.raises(AssertionError):
        fem_modes._not_needed(np.ones(3))
