"""The adaptive stepper's slope predictor: Hermite extrapolation of the converged path with
its slopes dq/dlam = -K^-1 dR/dlam (the tangent at each converged state, which the Newton's
exact convergence check factorizes anyway)."""

from __future__ import annotations

import numpy as np
import pytest
from frde.solver.case import parse_case
from frde.solver.fem.assembly import Assembler
from frde.solver.fem.solve import solve
from frde.solver.fem.stepping.adaptive import _hindcast, hermite, path_slope
from frde.solver.fem.system import SolveContext, StageSystem
from frde.solver.problems import bilayer


def test_hermite_reproduces_the_polynomial_of_its_data():
    """Values and slopes at n points fix a polynomial of degree (their number - 1): cubic
    from two points with slopes, quintic from three, quadratic from two values and a slope."""
    p = np.polynomial.Polynomial([0.3, -1.0, 2.0, 0.5, -0.7, 0.2])  # degree 5
    for deg, xs, with_slope in [
        (3, (0.2, 0.5), (True, True)),
        (5, (0.1, 0.3, 0.6), (True, True, True)),
        (2, (0.0, 0.4), (False, True)),
    ]:
        q = np.polynomial.Polynomial(p.coef[: deg + 1])
        dq = q.deriv()
        pts = [(x, np.array([q(x)]), np.array([dq(x)]) if s else None)
               for x, s in zip(xs, with_slope, strict=True)]  # fmt: skip
        for x in (0.7, 1.0, 1.3):
            assert hermite(pts, x)[0] == pytest.approx(q(x), rel=1e-10, abs=1e-12)
    # one degree too few: the data do not fix the degree-4 polynomial
    q4 = np.polynomial.Polynomial(p.coef[:5])
    pts = [(x, np.array([q4(x)]), np.array([q4.deriv()(x)])) for x in (0.2, 0.5)]
    assert abs(hermite(pts, 1.0)[0] - q4(1.0)) > 1e-3


def test_hindcast_picks_the_predictor_that_would_have_hit_the_last_state():
    """On a straight path the linear step is exact (and chosen); on a smooth curved one the
    cubic Hermite beats it."""
    line = [(x, np.array([2.0 * x]), np.array([2.0])) for x in (0.0, 0.25, 0.5)]
    assert _hindcast(line, 0.75, np.array([1.5]), even=False) == 1
    curve = [(x, np.array([np.exp(x)]), np.array([np.exp(x)])) for x in (0.0, 0.25, 0.5)]
    assert _hindcast(curve, 0.75, np.array([np.exp(0.75)]), even=False) > 1


def _small_bilayer(solver=None):
    case = parse_case(
        {
            "loading": {"voltage_V": 3000.0, "increments": 3},
            "mesh": {"elements_length": 20, "elements_width": 2, "elements_per_layer": 1},
            **({"solver": solver} if solver else {}),
        }
    )
    return bilayer.build(case)


def test_path_slope_is_the_derivative_of_the_converged_path():
    s = _small_bilayer()
    asm = Assembler(s.mesh, s.regions, quad_order=s.quad_order)
    system = StageSystem(SolveContext(asm, s.options), s.stages[0])
    q0 = np.zeros(system.dm.n_red)
    lam, h = 0.25, 1e-3
    res = system.newton(q0, lam, exact_check=True)
    assert res.converged and res.factor is not None
    slope = path_slope(system, res.q, lam, res.factor)
    lo, hi = (system.newton(res.q, lam + d, exact_check=True) for d in (-h, h))
    fd = (hi.q - lo.q) / (2 * h)
    assert np.abs(slope - fd).max() <= 1e-3 * np.abs(fd).max()
    # without the exact check the last factorization may be of an older iterate: none given
    assert system.newton(q0, lam).factor is None


def test_slope_predictor_changes_the_work_not_the_answer():
    """The bilayer with and without the slope predictor: the same tip (both within 1e-6 of a
    solve to 1e-12) and fewer tangents with the slopes."""
    out = {}
    for name, slopes, solver in [
        ("tight", True, {"rtol": 1e-12, "utol": 1e-11}),
        ("slopes", True, None),
        ("values", False, None),
    ]:
        s = _small_bilayer(solver)
        s.options.path_slopes = slopes
        res = solve(Assembler(s.mesh, s.regions, quad_order=s.quad_order), s.stages, s.options)
        assert res.status == "completed"
        tips = np.array([s.step_values(r)["tip_uz_mm"] for r in res.reports])
        out[name] = (tips, res.counts["tangent_assemblies"])
    tight = out["tight"][0]
    for name in ("slopes", "values"):  # within the Newton's own tolerance (utol 1e-6 of
        # max |u|): where inside it lands depends on round-off (3.8e-7 seen with PARDISO)
        assert np.abs(out[name][0] - tight).max() <= 1e-6 * np.abs(tight).max(), name
    assert out["slopes"][1] < out["values"][1]
