"""The Newton solve and the arc-length continuation against independent truths: quadratic
convergence, the analytic load derivative, the constraint's roots, and the homogeneous
equal-biaxial film (``solver.homogeneous``) through and past its pull-in peak."""

import numpy as np
import pytest
from frde.solver.case import CaseError, parse_case
from frde.solver.fem.constraints import Dirichlet, ramp
from frde.solver.fem.stage import NewtonOptions, Stage
from frde.solver.fem.stepping.arc_length import ArcLengthSphere
from frde.solver.fem.system import SolveContext as _Context
from frde.solver.fem.system import StageSystem
from frde.solver.homogeneous import biaxial_field, pull_in
from frde.solver.material import FiberDE, preset
from frde.solver.run import solve_case

from tests.solver.small_meshes import homogeneous_block


def block(mat, field=(0.0, 0.0, 0.0)):
    return homogeneous_block(mat, field, n=(2, 2, 1))


def stretch_system(opt, stretch=1.6):
    mat = FiberDE(c10=0.2, c01=0.05, bulk_modulus=20.0)
    mesh, asm, bcs = block(mat)
    right = mesh.nodes_where(lambda x, y, z: np.isclose(x, 1))
    stage = Stage("pull", 1, bcs + [Dirichlet(right, 0, ramp(0.0, stretch - 1.0))])
    system = StageSystem(_Context(asm, opt), stage)
    q0 = system.dirichlet_predictor(np.zeros(system.dm.n_red), 0.0, 1.0)
    return system, q0


def test_newton_result_converges_quadratically():
    system, q0 = stretch_system(NewtonOptions(max_chord_steps=0, rtol=1e-12))
    res = system.newton(q0, 1.0)
    assert res.converged and res.reason == "" and res.lam == 1.0
    assert res.iterations == len(res.residual_norms) - 1 >= 3
    e = np.array(res.residual_norms) / res.reference
    tail = [(a, b) for a, b in zip(e[:-1], e[1:], strict=True) if a < 1e-2 and b > 1e-14]
    assert tail, e
    assert all(b <= 10.0 * a**2 for a, b in tail), e
    assert e[-1] <= 1e-12


def test_newton_result_reports_non_convergence_with_its_reason():
    system, q0 = stretch_system(NewtonOptions(max_chord_steps=0, max_iterations=2), 2.5)
    res = system.newton(q0, 1.0)
    assert not res.converged
    assert res.reason == "no convergence in 2 iterations"
    assert res.iterations == 2 and len(res.residual_norms) == 2
    assert res.residual_norms[-1] > 1e-8 * res.reference


def test_newton_carries_on_while_a_slow_tail_still_falls_steadily():
    """A linearly converging tail (here: chord steps on the first factorization, kept
    whatever they contract) is not cut off at max_iterations while its residual keeps
    halving within max_iterations_steady; it converges to the quadratic solve's answer."""
    exact, q0 = stretch_system(NewtonOptions(max_chord_steps=0, rtol=1e-10))
    ref = exact.newton(q0, 1.0)
    assert ref.converged
    slow = dict(max_chord_steps=1000, chord_contraction=1.0, rtol=1e-13, max_iterations=8)
    system, q0 = stretch_system(NewtonOptions(**slow, max_iterations_steady=8))
    cut = system.newton(q0, 1.0)
    assert not cut.converged and cut.reason == "no convergence in 8 iterations"
    system, q0 = stretch_system(NewtonOptions(**slow, max_iterations_steady=200))
    res = system.newton(q0, 1.0)
    assert res.converged and 8 < res.iterations <= 200
    e = np.array(res.residual_norms) / res.reference
    assert e[7] <= 1e-5 and e[-1] <= 1e-13  # in its tail when max_iterations was reached
    assert np.allclose(res.q, ref.q, rtol=0, atol=1e-8 * np.abs(ref.q).max())


def test_load_derivative_is_the_electric_internal_force(rng):
    """dR/dlam by the central difference equals 2 lam f_e(u), with f_e the electric part of
    the internal force at unit field scale (f_int(u, 1) - f_int(u, 0): exactly quadratic)."""
    mat = preset("silicone")
    mesh, asm, bcs = block(mat, (0.0, 0.0, 30000.0))
    stage = Stage("field", 1, bcs, field_scale=lambda lam: lam)
    system = StageSystem(_Context(asm, NewtonOptions()), stage)
    q = 0.02 * rng.standard_normal(system.dm.n_red)
    u = system.state(q, 0.0)
    f1 = system.dm.reduce(asm.assemble(u.reshape(-1, 3), 1.0, tangent=False)[0])
    f0 = system.dm.reduce(asm.assemble(u.reshape(-1, 3), 0.0, tangent=False)[0])
    for lam in (0.3, 0.8):
        fd = system.load_derivative(q, lam)
        exact = 2.0 * lam * (f1 - f0)
        assert np.allclose(fd, exact, rtol=1e-7, atol=1e-9 * np.abs(exact).max())


def test_arc_length_root_lies_on_the_sphere_and_follows_the_increment(rng):
    n = 5
    q0, w, ds = rng.standard_normal(n), 2.0, 0.3
    d = rng.standard_normal(n)
    d /= np.sqrt(w * d @ d + 1.0)
    sph = ArcLengthSphere(q0, 0.1, w, ds, (d, 1.0 / np.sqrt(w * d @ d + 1.0)))
    q, lam = q0 + 0.9 * ds * d, 0.1 + 0.9 * ds * sph.direction[1]  # an iterate near the sphere
    dq_r, dq_t = 0.01 * rng.standard_normal(n), rng.standard_normal(n)
    dl = sph.correct(q, lam, dq_r, dq_t)
    assert sph.violation(q + dq_r + dl * dq_t, lam + dl) < 1e-12
    # the other root is also on the sphere, but points back: its increment has the larger angle
    a0, dl0 = q - q0 + dq_r, lam - 0.1
    a = w * dq_t @ dq_t + 1
    b = 2 * (w * dq_t @ a0 + dl0)
    c = w * a0 @ a0 + dl0**2 - ds**2
    other = [r for r in np.roots([a, b, c]) if not np.isclose(r, dl)][0]
    assert sph.violation(q + dq_r + other * dq_t, lam + other) < 1e-12

    def cos(r):
        nq, nl = a0 + r * dq_t, dl0 + r
        return (w * nq @ (q - q0) + nl * dl0) / np.sqrt(w * nq @ nq + nl**2)

    assert cos(dl) > cos(other)


NEO_HOOKE = {"material": "silicone", "c01_MPa": 0.0}


def film_case(material=NEO_HOOKE, volt=40000.0, inc=8, continuation="arc_length", **kw):
    return {
        "problem": "film",
        "material": material,
        "loading": {"voltage_V": volt, "increments": inc},
        "solver": {"continuation": continuation, "max_steps": 120},
        **kw,
    }


def test_free_film_traced_through_and_past_pull_in_matches_the_homogeneous_curve():
    r = solve_case(film_case())
    assert r["status"] == "completed"
    mat = parse_case(film_case()).material.build()
    p = pull_in(mat)
    steps = r["steps"]
    lam = np.array([s["stretch_in_plane"] for s in steps])
    E = np.array([s["field_V_per_mm"] for s in steps])
    E_hom, l3 = biaxial_field(mat, lam)
    assert np.allclose(E, E_hom, rtol=1e-6)
    assert np.allclose([s["stretch_thickness"] for s in steps], l3, rtol=1e-6)
    assert np.allclose(E, [s["voltage_V"] / 0.5 for s in steps])  # nominal: V / T
    # through and past the peak: steps on both sides, the voltage falling beyond it
    assert lam.min() < p.stretch < lam.max()
    past = lam > p.stretch
    assert past.sum() >= 3 and np.all(np.diff(E[past]) < 0)
    (lp,) = r["limit_points"]
    assert lp["kind"] == "maximum"
    assert lp["stretch_in_plane"] == pytest.approx(p.stretch, rel=1e-6)
    assert lp["field_V_per_mm"] == pytest.approx(p.field_V_per_mm, rel=1e-6)
    assert lp["stretch_thickness"] == pytest.approx(p.thickness_stretch, rel=1e-6)
    assert lp["true_field_V_per_mm"] == pytest.approx(
        p.field_V_per_mm / p.thickness_stretch, rel=1e-6
    )
    assert p.normalized_field(mat) == pytest.approx(0.687, abs=2e-3)  # Zhao & Suo


def test_adaptive_film_stops_at_the_limit_point_as_before():
    r = solve_case(film_case(continuation="adaptive"))
    assert r["status"] == "limit_point" and r["limit_points"] == []
    p = pull_in(parse_case(film_case()).material.build())
    assert all(s["field_V_per_mm"] < p.field_V_per_mm for s in r["steps"])


def test_prestretched_film_matches_the_homogeneous_dead_load_film():
    case = film_case(volt=20000.0, inc=6, prestretch={"biaxial": 1.5})
    r = solve_case(case)
    assert r["status"] == "completed"
    mat = parse_case(case).material.build()
    p = pull_in(mat, prestretch=1.5, stretch_max=5.0)
    lam = np.array([s["stretch_in_plane"] for s in r["steps"]])
    E = np.array([s["field_V_per_mm"] for s in r["steps"]])
    assert np.allclose(E, biaxial_field(mat, lam, prestretch=1.5)[0], rtol=1e-6)
    (lp,) = r["limit_points"]
    assert lp["stretch_in_plane"] == pytest.approx(p.stretch, rel=1e-6)
    assert lp["field_V_per_mm"] == pytest.approx(p.field_V_per_mm, rel=1e-6)
    # the dead load lowers the critical nominal field of the free film
    assert p.field_V_per_mm < pull_in(mat).field_V_per_mm


@pytest.mark.parametrize("angle", [45.0, 75.0])
def test_film_with_a_fibre_pair_matches_the_homogeneous_equal_biaxial_film(angle):
    material = {"material": "cotton-silicone", "fiber_angle_deg": angle}
    case = film_case(material, volt=30000.0, inc=4)
    r = solve_case(case)
    assert r["status"] == "completed"
    mat = parse_case(case).material.build()
    lam = np.array([s["stretch_in_plane"] for s in r["steps"]])
    E = np.array([s["field_V_per_mm"] for s in r["steps"]])
    assert np.all(lam > 1.0)
    assert np.allclose(E, biaxial_field(mat, lam)[0], rtol=1e-6)


def test_solver_fields_are_validated():
    with pytest.raises(CaseError, match="solver.continuation"):
        parse_case(film_case(continuation="riks"))
    with pytest.raises(CaseError, match="solver.max_steps"):
        parse_case({"solver": {"max_steps": 0}})
    with pytest.raises(CaseError, match="prestretch.biaxial"):
        parse_case({"problem": "film", "prestretch": {"biaxial": 0.5}})
    assert parse_case({}).solver.continuation == "adaptive"
    assert parse_case({}).solver.max_steps == 200


def test_frde_solve_prints_the_limit_points(tmp_path, capsys):
    from frde.service.cli import main as frde

    path = tmp_path / "film.toml"
    path.write_text(
        'problem = "film"\n[material]\nmaterial = "silicone"\nc01_MPa = 0.0\n'
        "[loading]\nvoltage_V = 40000.0\nincrements = 4\n"
        '[solver]\ncontinuation = "arc_length"\nmax_steps = 30\n'
    )
    assert frde(["solve", str(path), "--json", str(tmp_path / "out.json")]) == 0
    out = capsys.readouterr().out
    line = [ln for ln in out.splitlines() if ln.startswith("limit point (maximum)")]
    assert line and "stretch_in_plane 1.26054" in line[0]


def test_arc_length_with_one_increment_and_without_a_field():
    """One report level: the first (fixed-load) step ends the stage; no field: the path is
    pure load and the film stays unstretched."""
    r = solve_case(film_case(volt=20000.0, inc=1))
    assert r["status"] == "completed" and len(r["steps"]) == 1
    assert r["steps"][0]["voltage_V"] == 20000.0 and r["limit_points"] == []
    r0 = solve_case(film_case(volt=0.0, inc=3))
    assert r0["status"] == "completed" and len(r0["steps"]) == 3
    assert all(abs(s["stretch_in_plane"] - 1.0) < 1e-12 for s in r0["steps"])
