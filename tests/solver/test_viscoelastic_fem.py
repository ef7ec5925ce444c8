"""Viscoelastic history in the FE core: the assembler's internal variables per (element,
quadrature point), their update against the material point, the algorithmic tangent of the
assembled system against finite differences, and commit / restore semantics."""

from __future__ import annotations

import numpy as np
from frde.solver.material import FiberDE
from frde.solver.material_terms import Kinematics

from tests.solver.small_meshes import homogeneous_block

VISCO = FiberDE(c10=0.05, c01=0.01, eps_r=4.0, branches=((0.08, 0.5), (0.03, 4.0)))
F_HOM = np.array([[1.2, 0.05, 0.0], [0.0, 0.95, 0.02], [0.0, 0.0, 0.9]])


def _homogeneous_u(mesh, F):
    return mesh.points @ (F - np.eye(3)).T


def test_history_update_is_the_material_points_and_commit_is_consistent():
    mesh, asm, _ = homogeneous_block(VISCO, field=(0.0, 0.0, 2000.0))
    assert asm.has_history
    H0 = asm.blocks[0].history["body"]
    # two branches' Cv and the committed Cbar (the exponential update)
    assert H0.shape == (mesh.n_elements, 27, 3, 3, 3) and np.all(H0 == np.eye(3))
    u = _homogeneous_u(mesh, F_HOM)
    asm.dt_s = 0.3
    r_step, _, _ = asm.assemble(u, 1.0, tangent=False)
    new = asm.updated_history(u)[0]["body"]
    k = Kinematics.of(F_HOM, None)
    for b, term in enumerate(VISCO.branch_terms):
        expect = term.update(k, np.eye(3), 0.3, Cbar_n=np.eye(3))
        assert np.abs(new[:, :, b] - expect).max() <= 1e-13
    assert np.abs(new[:, :, 2] - np.linalg.det(F_HOM) ** (-2 / 3) * k.C).max() <= 1e-13
    asm.commit(u)
    assert asm.dt_s == 0.0 and np.array_equal(asm.blocks[0].history["body"], new)
    # the stress of the step equals the stress at the committed history (dt = 0)
    r_after, _, _ = asm.assemble(u, 1.0, tangent=False)
    assert np.abs(r_after - r_step).max() <= 1e-12 * np.abs(r_step).max()
    # a snapshot restores exactly; the element averages at a snapshot use it
    snap = asm.history_snapshot()
    asm.dt_s = 1.0
    asm.commit(u)
    assert not np.array_equal(asm.blocks[0].history["body"], snap[0]["body"])
    avg_now = asm.element_averages(u, 1.0)
    avg_then = asm.element_averages(u, 1.0, history=snap)
    assert not np.allclose(avg_now["cauchy_MPa"], avg_then["cauchy_MPa"])
    asm.restore_history(snap)
    assert np.array_equal(asm.blocks[0].history["body"], snap[0]["body"])
    assert np.allclose(asm.element_averages(u, 1.0)["cauchy_MPa"], avg_then["cauchy_MPa"])
    # the viscous stretch field: sqrt of the largest eigenvalue of Cv, per branch
    lam_v = np.sqrt(np.linalg.eigvalsh(snap[0]["body"][0, 0, :2])[:, -1])
    assert np.allclose(avg_then["viscous_stretch"][0], lam_v, rtol=1e-12)


def test_assembled_algorithmic_tangent_is_the_derivative_of_the_forces():
    mesh, asm, _ = homogeneous_block(VISCO, field=(0.0, 0.0, 2000.0), n=(1, 1, 1))
    rng = np.random.default_rng(3)
    u = _homogeneous_u(mesh, F_HOM) + 0.01 * rng.standard_normal(mesh.points.shape)
    asm.dt_s = 0.2
    asm.commit(u)  # a non-trivial committed history
    asm.dt_s = 0.7
    u2 = u + 0.02 * rng.standard_normal(u.shape)
    _, _, Ke = asm.assemble(u2, 1.0)
    K = Ke[0][0]
    dofs = asm.edof[0][0]
    h = 1e-6
    for col in rng.choice(len(dofs), 6, replace=False):
        d = np.zeros(asm.ndof)
        d[dofs[col]] = h
        rp = asm.assemble((u2.ravel() + d).reshape(u.shape), 1.0, tangent=False)[0]
        rm = asm.assemble((u2.ravel() - d).reshape(u.shape), 1.0, tangent=False)[0]
        fd = (rp - rm)[dofs] / (2 * h)
        assert np.abs(fd - K[:, col]).max() <= 1e-6 * np.abs(K).max()
    # assembling never touches the committed history
    before = asm.history_snapshot()[0]["body"]
    asm.assemble(u2, 1.0)
    assert np.array_equal(asm.blocks[0].history["body"], before)


def test_elastic_assembler_carries_no_history():
    elastic = FiberDE(c10=0.05, c01=0.01, eps_r=4.0)
    mesh, asm, _ = homogeneous_block(elastic)
    assert not asm.has_history and asm.history_snapshot() == [{}]
    u = _homogeneous_u(mesh, F_HOM)
    r0 = asm.assemble(u, 0.0, tangent=False)[0]
    asm.dt_s = 5.0
    asm.commit(u)
    assert np.array_equal(asm.assemble(u, 0.0, tangent=False)[0], r0)
    assert "viscous_stretch" not in asm.element_averages(u, 0.0)


# ---------------------------------------------------------------------- time stepping
MU_A = 0.01536  # MPa
RATIO = 26.06 / 15.36  # the issue's mu_B / mu_A
EPS = 4.8 * 8.854187e-12  # MPa mm^2/V^2
THICK_MM = 0.5
ISSUE = {0.0: 1.0169401, 1.0: 1.0267960, 5.0: 1.0468926, 10.0: 1.0538690}


def _film_case(e_norm, hold_s, bulk_ratio=1e5, branches=True, **loading):
    mat = {"material": "vhb4905", "c10_MPa": MU_A / 2, "c01_MPa": 0.0, "eps_r": 4.8,
           "bulk_modulus_MPa": bulk_ratio * MU_A}  # fmt: skip
    if branches:
        mat["branches"] = [{"mu_MPa": RATIO * MU_A, "tau_s": 1.0}]
    V = e_norm * np.sqrt(MU_A / EPS) * THICK_MM
    ld = {"voltage_V": V, "increments": 10, **loading}
    if hold_s is not None:
        ld.update(ramp_s=0.0, hold_s=hold_s)
    return {"problem": "film", "geometry": {"thickness_mm": THICK_MM}, "material": mat,
            "loading": ld}  # fmt: skip


def test_film_at_default_settings_meets_the_issue_numbers():
    from frde.solver.run import solve_case

    res = solve_case(_film_case(0.5, 10.0))
    assert res["status"] == "completed"
    got = {round(s["time_s"], 9): s["stretch_in_plane"] for s in res["steps"]}
    assert sorted(got) == [float(t) for t in range(11)]
    for t, ref in ISSUE.items():  # within 0.1 % of the stroke (stretch - 1)
        assert abs(got[t] - ref) <= 1e-3 * (ref - 1.0), (t, got[t], ref)
    assert res["provenance"]["work"]["time_steps"] < 60  # 38 with the exponential update


def test_film_at_default_settings_meets_the_issue_numbers_up_to_tau():
    """The fast representative of the test above: 0+ and t = tau."""
    from frde.solver.run import solve_case

    case = _film_case(0.5, 1.0)
    case["loading"]["increments"] = 1
    res = solve_case(case)
    got = {round(s["time_s"], 9): s["stretch_in_plane"] for s in res["steps"]}
    assert sorted(got) == [0.0, 1.0]
    for t in (0.0, 1.0):
        assert abs(got[t] - ISSUE[t]) <= 1e-3 * (ISSUE[t] - 1.0), (t, got[t])


def _ramped_film_stroke_errors(t_end_s, n_reports):
    """The film's field ramped linearly to E = 0.5 sqrt(mu_A/eps) over tau (waveform up to
    t_end_s) at default settings: (report times, stroke errors relative to the ODE's
    stroke, from solve_ivp on dw/dt with the field of the time)."""
    from frde.solver.run import solve_case
    from scipy.integrate import solve_ivp

    from tests.solver.test_viscoelastic import _film_stretch

    case = _film_case(0.5, None, increments=n_reports, waveform=[[0, 0], [t_end_s, t_end_s]])
    res = solve_case(case)
    assert res["status"] == "completed"
    t = np.array([s["time_s"] for s in res["steps"]])
    assert np.allclose(t, t_end_s * np.arange(1, n_reports + 1) / n_reports, rtol=0, atol=1e-12)

    def rhs(t_s, y):
        lam = _film_stretch(y[0], 0.5 * t_s, RATIO)
        return [(lam**2 - y[0] ** 3 / lam**4) / 3.0]

    sol = solve_ivp(rhs, (0, t_end_s), [1.0], t_eval=t, rtol=1e-11, atol=1e-13, max_step=0.01)
    ref = np.array([_film_stretch(w, 0.5 * ti, RATIO) for w, ti in zip(sol.y[0], t, strict=True)])
    got = np.array([s["stretch_in_plane"] for s in res["steps"]])
    return t, (got - ref) / (ref - 1.0)


def test_ramped_film_at_default_settings_is_within_0p1_percent_of_the_ode():
    """The load changes while the branch relaxes: at default settings the stroke at every
    report of a ramp over tau is within 0.1 % of the ODE's (the absolute estimate on Cv that
    preceded the relative one was 0.45 % off at t = 0.2 tau)."""
    _t, err = _ramped_film_stroke_errors(1.0, 5)
    assert np.all(np.abs(err) <= 1e-3), err


def test_ramped_film_at_default_settings_is_within_0p1_percent_of_the_ode_early():
    """The fast representative of the test above: the first 0.4 tau of the ramp."""
    _t, err = _ramped_film_stroke_errors(0.4, 2)
    assert np.all(np.abs(err) <= 1e-3), err


def test_predictor_choice_takes_the_cheapest_order_and_reprobes():
    """The time predictor's order: each order is tried once, then the one of least work
    (an exponential average), another one every PREDICTOR_REPROBE steps; a change of cost
    changes the choice."""
    from frde.solver.fem.stepping import time as tstep

    choice = tstep._PredictorChoice()
    assert choice.points(2) == 2  # only two points: linear
    choice.record(2, 3.0)
    assert choice.points(4) == 3  # untried orders first
    choice.record(3, 2.0)
    assert choice.points(4) == 4
    choice.record(4, 1.5)
    picks = [choice.points(4) for _ in range(2 * tstep.PREDICTOR_REPROBE)]
    assert picks.count(4) == len(picks) - 2 and set(picks) == {2, 3, 4}  # two reprobes
    for _ in range(10):  # the cubic becomes expensive: the cheapest other one takes over
        choice.record(4, 5.0)
    assert choice.points(4) == 3
    # with points since the last breakpoint the creep-variable ones join (tried first)
    assert choice.points(4, 4) == ("log", 3)
    choice.record(("log", 3), 1.0)
    assert choice.points(4, 4) == ("log", 4)
    choice.record(("log", 4), 4.0)
    assert choice.points(4, 4) == ("log", 3) and choice.points(4, 2) == 3


def test_fe_film_is_the_material_point_of_the_same_update():
    """Uniform steps of 0.1 s: the FE film (one hex20, mirror planes) and the material point
    (solver.homogeneous_time) take the same discrete update: the same states to 1e-8."""
    from dataclasses import replace

    from frde.solver.fem.solve import solve
    from frde.solver.fem.stage import DeferredStage
    from frde.solver.homogeneous_time import film_history
    from frde.solver.problems import film
    from frde.solver.run import resolve_case

    case = resolve_case({**_film_case(0.6, 3.0, bulk_ratio=100.0), "solver": {"rtol": 1e-11}})
    case.loading.increments = 3
    setup = film.build(case)
    (planned,) = setup.stages

    def build(reports, planned=planned):
        stage = planned.build(reports)
        return replace(stage, time=replace(stage.time, fixed_step_s=0.1))

    res = solve(setup.assembler(), [DeferredStage(planned.name, 4, build)], setup.options)
    assert res.status == "completed"
    rows = [setup.step_values(r) for r in res.reports]
    times = [r.values["time_s"] for r in res.reports]
    assert np.allclose(times, [0.0, 1.0, 2.0, 3.0], rtol=0, atol=1e-12)
    mat = case.material.build()
    E = 0.6 * np.sqrt(MU_A / EPS)
    mp = film_history(mat, np.linspace(0.0, 3.0, 31), E, tol_rel=1e-13)
    for t, row in zip(times, rows, strict=True):
        i = int(round(t * 10))
        assert abs(row["stretch_in_plane"] - mp.stretch[i]) <= 1e-8
        assert abs(row["stretch_thickness"] - mp.thickness_stretch[i]) <= 1e-8
    assert mp.stretch[-1] > mp.stretch[0] + 0.01  # it did creep


def test_hyperelastic_case_with_ramp_s_equals_load_stepping():
    from frde.solver.run import solve_case

    base = _film_case(0.6, None, bulk_ratio=100.0, branches=False)
    plain = solve_case(base)
    timed = solve_case({**base, "loading": {**base["loading"], "ramp_s": 2.0}})
    assert plain["status"] == timed["status"] == "completed"
    a = [s["stretch_in_plane"] for s in plain["steps"]]
    b = [s["stretch_in_plane"] for s in timed["steps"]]
    assert len(a) == len(b) == 10 and np.allclose(a, b, rtol=0, atol=1e-9)
    assert np.allclose([s["time_s"] for s in timed["steps"]], 0.2 * np.arange(1, 11))
    assert "time_s" not in plain["steps"][0]


def test_delayed_pull_in_ends_with_a_limit_point_in_time():
    """E = 0.8 sqrt(mu_A/eps) held: the film creeps to its fold; the stepper stops there with
    the time, keeps the reports before it, and the failed steps left the history as it was
    at the last converged state."""
    from frde.solver.run import solve_case

    from tests.solver.test_viscoelastic import _fold_time_ode

    t_fold, lam_star = _fold_time_ode(0.8)
    case = {**_film_case(0.8, 8.0), "solver": {"time_rtol": 3e-3}}
    res = solve_case(case)
    assert res["status"] == "limit_point" and "fold reached in time" in res["message"]
    (lp,) = res["limit_points"]
    assert lp["kind"] == "fold_in_time"
    assert abs(lp["time_s"] - t_fold) <= 5e-3 * t_fold
    assert abs(lp["stretch_in_plane"] - lam_star) <= 0.05
    assert res["steps"][-1]["time_s"] < lp["time_s"]  # the reports before it are kept


def test_failed_time_steps_leave_the_history_alone():
    from frde.solver.fem.solve import solve
    from frde.solver.problems import film
    from frde.solver.run import resolve_case

    case = resolve_case({**_film_case(0.8, 8.0), "solver": {"time_rtol": 1e-2}})
    setup = film.build(case)
    asm = setup.assembler()
    res = solve(asm, setup.stages, setup.options)
    assert res.status == "limit_point" and res.counts["time_steps_failed"] >= 1
    (lp,) = res.limit_points
    assert np.array_equal(asm.blocks[0].history["film"], lp.history[0]["film"])
    assert asm.dt_s == 0.0
    # and that history is the one of the last converged state's update chain: the viscous
    # stretch grew monotonically over the reports
    lam_v = [np.sqrt(r.history[0]["film"][0, 0, 0, 0, 0]) for r in res.reports]
    assert np.all(np.diff(lam_v) > 0)


def _block_case(tmp_path, film):
    """The film's conditions on a 2 x 2 x 1 hex20 block as a mesh case (without loading)."""
    from frde.solver.fem.mesh import layered_box

    from tests.solver.mesh_files import faces_on, write_gmsh

    xs = np.linspace(0.0, 1.0, 3)
    mesh = layered_box(xs, xs, [("film", np.array([0.0, THICK_MM]))], "hexahedron20")
    surfaces = {
        name: faces_on(mesh, lambda x, y, z, c=c: np.isclose((x, y, z)[c], 0.0))
        for c, name in enumerate(("x0", "y0", "z0"))
    }
    path = write_gmsh(tmp_path / "block.msh", mesh, surfaces)
    region = {**film["material"], "electrode_gap_mm": THICK_MM}
    return {
        "problem": "mesh", "geometry": {"mesh_file": str(path)}, "regions": {"film": region},
        "boundary": [{"set": "x0", "fix": ["x"]}, {"set": "y0", "fix": ["y"]},
                     {"set": "z0", "fix": ["z"]}],
        "point": [{"name": "corner", "at_mm": [1.0, 1.0, THICK_MM]}],
        "solver": film.get("solver", {}),
    }  # fmt: skip


def test_mesh_case_stages_with_duration_carry_the_history(tmp_path):
    """[[stage]] "step" (duration_s = 0: the voltage at once) then "hold" (the same voltage
    for 1 s): the same states as one ramp_s = 0, hold_s = 1 loading, the history carried
    from stage to stage."""
    from frde.solver.run import solve_case

    film = {**_film_case(0.5, 1.0), "solver": {"time_rtol": 1e-2}}
    film["loading"]["increments"] = 2
    V = film["loading"]["voltage_V"]
    one = {**_block_case(tmp_path, film), "loading": film["loading"]}
    staged = {**_block_case(tmp_path, film), "stage": [
        {"name": "step", "voltage_V": V, "duration_s": 0.0, "increments": 1},
        {"name": "hold", "voltage_V": V, "duration_s": 1.0, "increments": 2},
    ]}  # fmt: skip
    a, b = solve_case(one), solve_case(staged)
    assert a["status"] == b["status"] == "completed"
    assert [s["time_s"] for s in b["steps"]] == [0.0, 0.5, 1.0]
    assert [s["stage"] for s in b["steps"]] == [1, 2, 2]
    ua = [s["corner_ux_mm"] for s in a["steps"]]
    ub = [s["corner_ux_mm"] for s in b["steps"]]
    assert np.allclose(ua, ub, rtol=0, atol=1e-9) and ub[-1] > ub[0] * 1.2


def test_mesh_case_block_with_the_films_conditions_is_the_film(tmp_path):
    """A 2 x 2 x 1 hex20 block of the film (mirror planes X, Y, Z = 0, free elsewhere, the
    nominal field through the thickness) as a mesh case: the film problem's answer with the
    same (coarse here, time_rtol 1e-2) steps to 1e-8, and the issue's number at 0+ (the
    default settings' accuracy in time is the film tests')."""
    from frde.solver.run import solve_case

    film = {**_film_case(0.5, 1.0), "solver": {"time_rtol": 1e-2}}
    film["loading"]["increments"] = 1
    case = {**_block_case(tmp_path, film), "loading": film["loading"]}
    res = solve_case(case)
    ref = solve_case(film)
    assert res["status"] == ref["status"] == "completed"
    got = [1.0 + s["corner_ux_mm"] for s in res["steps"]]
    assert [s["time_s"] for s in res["steps"]] == [0.0, 1.0]
    assert np.allclose(got, [s["stretch_in_plane"] for s in ref["steps"]], rtol=0, atol=1e-8)
    assert abs(got[0] - ISSUE[0.0]) <= 1e-3 * (ISSUE[0.0] - 1.0)
    assert abs(got[1] - ISSUE[1.0]) <= 1e-2 * (ISSUE[1.0] - 1.0)  # coarse steps: 1 %
    uy = [s["corner_uy_mm"] for s in res["steps"]]
    assert np.allclose(uy, np.array(got) - 1.0, rtol=0, atol=1e-9)  # equal-biaxial


def test_bilayer_in_time_goes_from_the_instantaneous_to_the_relaxed_elastic_answer():
    """A coarse free bilayer with one branch mu_B in both layers, 2 kV stepped and held 40
    tau: at 0+ it is the elastic bilayer of C10 + mu_B/2 (the branch at Cv = I is a
    neo-Hookean mu_B), at the end the elastic bilayer without the branch (relaxed)."""
    from frde.solver.run import solve_case

    mu_b, c10_act, c10_pas = 0.06, 0.12780, 0.12780
    mesh = {"elements_length": 6, "elements_width": 1, "elements_per_layer": 1}
    base = {"problem": "bilayer", "mesh": mesh, "loading": {"voltage_V": 2000.0,
            "increments": 1}}  # fmt: skip
    branch = [{"mu_MPa": mu_b, "tau_s": 0.05}]
    visco = {
        **base, "active": {"branches": branch}, "passive": {"branches": branch},
        "loading": {**base["loading"], "ramp_s": 0.0, "hold_s": 2.0},
        "solver": {"time_rtol": 1e-2},
    }  # fmt: skip
    K = 100 * 2 * (0.12780 + 0.00139)  # the layers' default bulk modulus, kept
    unrelaxed = {**base, "active": {"c10_MPa": c10_act + mu_b / 2, "bulk_modulus_MPa": K},
                 "passive": {"c10_MPa": c10_pas + mu_b / 2, "bulk_modulus_MPa": K}}  # fmt: skip
    res, inst, relaxed = solve_case(visco), solve_case(unrelaxed), solve_case(base)
    assert res["status"] == "completed"
    tips = [s["tip_uz_mm"] for s in res["steps"]]
    assert [s["time_s"] for s in res["steps"]] == [0.0, 2.0]
    scale = abs(relaxed["steps"][-1]["tip_uz_mm"])
    assert abs(tips[0] - inst["steps"][-1]["tip_uz_mm"]) <= 1e-6 * scale
    assert abs(tips[-1] - relaxed["steps"][-1]["tip_uz_mm"]) <= 1e-6 * scale
    assert abs(tips[-1]) > abs(tips[0]) * 1.05  # it crept
    # the tension margin (1 + sigma_min / mu) sees the branches' stress: sigma_min at 0+ is
    # the unrelaxed elastic bilayer's, at the end the relaxed one's
    mu = 2 * (0.12780 + 0.00139)

    def smin(step, mu_norm):
        return (step["tension_margin"] - 1.0) * mu_norm

    s0, s_inst = smin(res["steps"][0], mu), smin(inst["steps"][-1], mu + mu_b)
    s1, s_rel = smin(res["steps"][-1], mu), smin(relaxed["steps"][-1], mu)
    assert abs(s0 - s_inst) <= 1e-5 * abs(s_inst) and abs(s1 - s_rel) <= 1e-5 * abs(s_rel)
    assert abs(s0 - s_rel) > 1e-2 * abs(s_rel)


def test_charge_control_in_time_creeps_where_voltage_control_folds():
    """The potential model at E = 0.8 sqrt(mu_A/eps): held voltage -> the fold in time;
    held charge (the voltage case's charge at 0+) -> the same 0+ state, then a stable creep
    with the voltage falling (no fold under charge control)."""
    from frde.solver.run import solve_case

    case = {**_film_case(0.8, 8.0, bulk_ratio=100.0), "electric": {"model": "potential"},
            "solver": {"time_rtol": 3e-2}}  # fmt: skip
    volt = solve_case(case)
    assert volt["status"] == "limit_point" and volt["limit_points"][0]["kind"] == "fold_in_time"
    first = volt["steps"][0]
    loading = {"charge_C": first["charge_C"], "ramp_s": 0.0, "hold_s": 8.0, "increments": 8}
    charge = solve_case({**case, "loading": loading})
    assert charge["status"] == "completed"
    steps = charge["steps"]
    assert abs(steps[0]["stretch_in_plane"] - first["stretch_in_plane"]) <= 1e-8
    lam = [s["stretch_in_plane"] for s in steps]
    volts = [s["voltage_V"] for s in steps]
    assert np.all(np.diff(lam) > 0) and np.all(np.diff(volts) < 0)
    assert lam[-1] < volt["limit_points"][0]["stretch_in_plane"]


def test_frde_solve_shows_time_and_writes_the_viscous_stretch(tmp_path, capsys):
    import json

    from frde.service.cli import main as frde
    from frde.solver.fem.io import read_results

    case = _film_case(0.6, 0.5, bulk_ratio=100.0)
    case["loading"]["increments"] = 2
    case["solver"] = {"time_rtol": 3e-2}
    path = tmp_path / "case.json"
    path.write_text(json.dumps(case))
    out, h5 = tmp_path / "out.json", tmp_path / "f.h5"
    capsys.readouterr()
    assert frde(["solve", str(path), "--json", str(out), "--h5", str(h5)]) == 0
    err = capsys.readouterr().err
    assert "time_s 0.25" in err and "time_s 0.5" in err
    r = json.loads(out.read_text())
    assert [s["time_s"] for s in r["steps"]] == [0.0, 0.25, 0.5]
    f = read_results(h5)
    lam_v = np.asarray(f["fields"]["viscous_stretch"])[:, 0, 0]
    assert abs(lam_v[0] - 1.0) < 1e-12 and np.all(np.diff(lam_v) > 1e-6)
    assert np.all(lam_v < np.array([s["stretch_in_plane"] for s in r["steps"]]))
    assert np.allclose(np.asarray(f["steps"]["time_s"]), [0.0, 0.25, 0.5])


def test_waveform_up_and_down_on_an_elastic_film():
    """waveform [[0, 0], [1, 1], [2, 0.5]] on an elastic film: the reports at 0.5, 1, 1.5 and
    2 s carry the factors 0.5, 1, 0.75 and 0.5 of the voltage, and each stretch is the
    homogeneous film's at that field (solver.homogeneous.biaxial_field)."""
    from frde.solver.homogeneous import biaxial_field
    from frde.solver.run import parse_case, solve_case

    case = _film_case(0.6, None, bulk_ratio=100.0, branches=False)
    case["loading"].update(increments=4, waveform=[[0.0, 0.0], [1.0, 1.0], [2.0, 0.5]])
    res = solve_case(case)
    assert res["status"] == "completed"
    V = case["loading"]["voltage_V"]
    assert np.allclose([s["time_s"] for s in res["steps"]], [0.5, 1.0, 1.5, 2.0])
    assert np.allclose([s["voltage_V"] / V for s in res["steps"]], [0.5, 1.0, 0.75, 0.5])
    mat = parse_case(case).material.build()
    lam = np.array([s["stretch_in_plane"] for s in res["steps"]])
    E = biaxial_field(mat, lam)[0]
    assert np.allclose(E, [s["voltage_V"] / THICK_MM for s in res["steps"]], rtol=1e-6)
    assert abs(lam[0] - lam[3]) < 1e-9  # elastic: the same field, the same state
