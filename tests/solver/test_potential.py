"""The potential formulation (``electric.model = "potential"``): the coupled tangent against
finite differences of the coupled residual, the residual against the derivative of the
stored energy, the free film against the nominal-field model and the homogeneous charge, the
charge of a bilayer and of an internal electrode against eps A V / d, and its bad input."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from frde.solver.case import CaseError, parse_case
from frde.solver.fem.assembly import Assembler, MaterialRegion, SparsePattern
from frde.solver.fem.mesh import layered_box
from frde.solver.homogeneous import biaxial_field
from frde.solver.material import preset
from frde.solver.run import solve_case

sys.path.insert(0, str(Path(__file__).parent))
from mesh_files import faces_on, write_gmsh  # noqa: E402
from small_meshes import box_mesh  # noqa: E402

SCALE_V = 1.0e5  # the potential unknown's scale (V per unit)


def _charged_state():
    """A two-element hex20 block of a fibre composite, deformed and charged: (assembler, u)."""
    mesh = layered_box(
        np.linspace(0, 2, 3), np.linspace(0, 1, 2), [("a", np.linspace(0, 0.5, 2))], "hexahedron20"
    )
    mat = preset("cotton-silicone", fiber_angle_deg=30.0)
    asm = Assembler(
        mesh,
        {"a": MaterialRegion(mesh.regions["a"], mat, np.zeros(3))},
        3,
        potential_scale_V=SCALE_V,
    )
    rng = np.random.default_rng(1)
    n, P = mesh.n_nodes, mesh.points
    u = np.zeros(asm.ndof)
    u[: 3 * n] = (0.02 * rng.standard_normal((n, 3)) + 0.2 * P[:, [0]] * [1, 0.3, -0.2]).ravel()
    u[3 * n :] = (8000.0 * P[:, 2] + 100 * rng.standard_normal(n)) / SCALE_V  # ~4 kV / 0.5 mm
    return asm, u


def test_coupled_tangent_equals_finite_differences_of_the_coupled_residual():
    asm, u = _charged_state()
    _r, _ra, Ke = asm.assemble(u, 0.0)
    K = SparsePattern(asm.edof, np.arange(asm.ndof), asm.ndof).matrix(Ke).toarray()
    assert np.abs(K - K.T).max() <= 1e-14 * np.abs(K).max()  # symmetric
    h = 1e-6
    Kfd = np.empty_like(K)
    for j in range(asm.ndof):
        e = np.zeros(asm.ndof)
        e[j] = h
        Kfd[:, j] = (asm.assemble(u + e, 0.0, False)[0] - asm.assemble(u - e, 0.0, False)[0]) / (
            2 * h
        )
    m = 3 * asm.mesh.n_nodes
    blocks = {"uu": np.s_[:m, :m], "u-phi": np.s_[:m, m:], "phi-u": np.s_[m:, :m],
              "phi-phi": np.s_[m:, m:]}  # fmt: skip
    for name, b in blocks.items():
        assert np.abs(Kfd[b]).max() > 0, name  # the state couples every block
        err = np.abs(K[b] - Kfd[b]).max() / np.abs(Kfd[b]).max()
        assert err < 1e-6, (name, err)
    # the potential block is negative semidefinite (the energy is a maximum in the potential)
    # with one null vector, the constants (no potential is grounded here: a uniform potential
    # changes no field); grounding one node makes it negative definite
    Kpp = K[m:, m:]
    ev, vecs = np.linalg.eigh(Kpp)
    scale = np.abs(ev).max()
    assert ev[-1] <= 1e-10 * scale and ev[-2] < -1e-6 * scale  # one zero eigenvalue, the rest < 0
    ones = np.ones(len(Kpp)) / np.sqrt(len(Kpp))
    assert abs(ones @ vecs[:, -1]) > 1 - 1e-8  # its null vector is the constant potential
    assert np.abs(Kpp @ ones).max() <= 1e-10 * scale
    grounded = np.linalg.eigvalsh(Kpp[1:, 1:])
    assert grounded.max() < -1e-6 * scale


def test_residual_is_the_derivative_of_the_stored_energy():
    asm, u = _charged_state()
    r = asm.assemble(u, 0.0, tangent=False)[0]
    m = 3 * asm.mesh.n_nodes
    for j, h in [(7, 1e-6), (m + 5, 1e-6), (m + 20, 1e-6)]:
        e = np.zeros(asm.ndof)
        e[j] = h
        dPi = (asm.energy(u + e, 0.0) - asm.energy(u - e, 0.0)) / (2 * h)
        assert dPi == pytest.approx(r[j], rel=1e-6)


def _film(
    model: str, voltage: float, prestretch: float = 1.0, increments: int = 6, solver=None
) -> dict:
    return solve_case({
        "problem": "film", "electric": {"model": model},
        "prestretch": {"biaxial": prestretch},
        "loading": {"voltage_V": voltage, "increments": increments},
        **({"solver": solver} if solver else {}),
    })  # fmt: skip


@pytest.mark.parametrize("prestretch", [1.0, 2.0])
def test_free_film_potential_model_equals_the_nominal_field_model(prestretch):
    V = 12000.0 if prestretch == 1.0 else 5000.0  # free: near pull-in (12.7 kV)
    # 1e-9 is below what the default tolerances promise (the potential model's stretch at
    # 5 kV, prestretch 2, is 1.6e-9 from its converged value): both solved to 1e-11
    tight = {"rtol": 1e-11, "utol": 1e-10}
    a, b = (
        _film("nominal_field", V, prestretch, solver=tight),
        _film("potential", V, prestretch, solver=tight),
    )
    assert a["status"] == b["status"] == "completed"
    for sa, sb in zip(a["steps"], b["steps"], strict=True):
        for key in ("stretch_in_plane", "stretch_thickness"):
            assert sb[key] == pytest.approx(sa[key], rel=1e-9, abs=0)
    # the charge of the homogeneous state: D0 = eps J C^-1 E0 on the 1 mm^2 patch, with the
    # stretches of the material-point solution at the same field
    mat = preset("vhb4905")
    T = 0.5
    lam = np.array([s["stretch_in_plane"] for s in b["steps"]])
    E3, l3 = biaxial_field(mat, lam, prestretch=prestretch)
    V_hom = E3 * T
    assert np.allclose(V_hom, [s["voltage_V"] for s in b["steps"]], rtol=1e-6)
    q_hom = mat.eps * lam**2 / l3 * E3 * 1.0 * 1e-3  # C
    assert np.allclose([s["charge_C"] for s in b["steps"]], q_hom, rtol=1e-6)
    if prestretch == 1.0:  # a large deformation: the charge is twice the undeformed eps A V / d
        s = b["steps"][-1]
        assert s["charge_C"] / (mat.eps * s["voltage_V"] / T * 1e-3) > 1.9


def test_film_charge_at_small_voltage_is_eps_a_v_over_d():
    res = _film("potential", 10.0, increments=1)
    s = res["steps"][-1]
    q = preset("vhb4905").eps * 1.0 * 10.0 / 0.5 * 1e-3  # C, A = 1 mm^2, d = 0.5 mm
    assert s["charge_C"] == pytest.approx(q, rel=1e-6)
    assert s["capacitance_F"] == pytest.approx(q / 10.0, rel=1e-6)


def test_bilayer_charge_at_small_voltage_and_fields_file(tmp_path):
    """Fully electroded (half model): charge = eps L W V / t_a; the fields file has the
    potential (0 on the interface, V on the top) and the nominal field and displacement."""
    case = {"electric": {"model": "potential"}, "loading": {"voltage_V": 100.0, "increments": 1}}
    res = solve_case(case, fields_path=tmp_path / "f.h5")
    s = res["steps"][-1]
    mat = preset("cotton-silicone")
    q = mat.eps * 100.0 * 10.0 * 100.0 / 0.25 * 1e-3
    assert s["charge_C"] == pytest.approx(q, rel=2e-4)
    from frde.solver.fem.io import read_results

    r = read_results(tmp_path / "f.h5")
    phi = r["node_fields"]["potential_V"][-1]
    z = r["mesh"].points[:, 2]
    assert np.allclose(phi[np.isclose(z, 0.5)], 100.0) and np.allclose(phi[z <= 0.25], 0.0)
    E = r["fields"]["nominal_field_V_per_mm"][-1]
    active = r["mesh"].regions["active"]
    assert np.allclose(E[active, 2], -400.0, rtol=1e-3)  # E0 = -Grad phi, ~ -V / t_a
    D = r["fields"]["nominal_displacement_C_per_mm2"][-1]
    assert np.allclose(D[active, 2], -mat.eps * 400.0 * 1e-3, rtol=1e-3)


def _two_layer_case(tmp_path, electrodes, **extra) -> dict:
    """A 2 x 1 x 2 hex20 block, 1 x 0.7 x 0.3 mm, layers "bottom"/"top" with surfaces."""
    m = box_mesh("hexahedron20", n=(2, 1, 2), size=(1.0, 0.7, 0.3))
    surfaces = {
        "base": faces_on(m, lambda x, y, z: np.isclose(z, 0.0)),
        "middle": faces_on(m, lambda x, y, z: np.isclose(z, 0.15)),
        "lid": faces_on(m, lambda x, y, z: np.isclose(z, 0.3)),
        "left": faces_on(m, lambda x, y, z: np.isclose(x, 0.0)),
    }
    write_gmsh(tmp_path / "stack.msh", m, surfaces)
    return {
        "problem": "mesh",
        "geometry": {"mesh_file": str(tmp_path / "stack.msh")},
        "regions": {"bottom": {"material": "silicone"}, "top": {"material": "silicone"}},
        "boundary": [{"set": "left", "fix": ["x", "y", "z"]}],
        "electric": {"model": "potential"},
        "electrode": electrodes,
        "loading": {"voltage_V": 50.0, "increments": 1},
        **extra,
    }


def test_internal_electrode_between_two_grounded_layers(tmp_path):
    """The applied electrode inside the stack (an internal surface) and both outer faces
    grounded: two capacitors in parallel, charge 2 eps A V / (t / 2)."""
    case = _two_layer_case(tmp_path, [
        {"set": "middle", "voltage": "applied"},
        {"set": "base", "voltage_V": 0.0}, {"set": "lid", "voltage_V": 0.0},
    ])  # fmt: skip
    res = solve_case(case)
    assert res["status"] == "completed", res["message"]
    q = 2 * preset("silicone").eps * 0.7 * 50.0 / 0.15 * 1e-3
    assert res["steps"][-1]["charge_C"] == pytest.approx(q, rel=1e-5)


def test_bad_electric_input_is_named(tmp_path):
    base = {"electrode": [{"set": "lid", "voltage": "applied"}]}
    msgs = []
    for bad in [
        _two_layer_case(tmp_path, [{"set": "lid", "voltage": "applied"}]),  # no fixed electrode
        {**_two_layer_case(tmp_path, []), "electric": {"model": "nominal_field"}, **base},
        _two_layer_case(tmp_path, [{"set": "lid", "voltage": "applied", "voltage_V": 1.0}]),
        {"geometry": {"electrode_length_mm": 120.0}},
    ]:
        with pytest.raises(CaseError) as exc:
            parse_case(bad)
        msgs.append(str(exc.value))
    assert "one with a fixed voltage_V" in msgs[0]
    assert 'needs electric.model = "potential"' in msgs[1]
    assert "give one of" in msgs[2]
    assert "electrode_length_mm (= 120.0) must be in (0, length_mm = 100.0]" in msgs[3]
    gap = _two_layer_case(tmp_path, [{"set": "lid", "voltage": "applied"},
                                     {"set": "base", "voltage_V": 0.0}])  # fmt: skip
    gap["regions"]["top"]["electrode_gap_mm"] = 0.15
    with pytest.raises(CaseError, match="electrode_gap_mm is for the nominal-field model"):
        parse_case(gap)
    # a set the mesh does not have, and a short circuit: the build names them
    from frde.solver.problems.actuator import ActuatorError

    missing = _two_layer_case(tmp_path, [{"set": "roof", "voltage": "applied"},
                                         {"set": "base", "voltage_V": 0.0}])  # fmt: skip
    with pytest.raises(ActuatorError, match=r"boundary set 'roof' is not in the mesh .*'lid'"):
        solve_case_build(missing)
    short = _two_layer_case(tmp_path, [{"set": "lid", "voltage": "applied"},
                                       {"set": "left", "voltage_V": 0.0}])  # fmt: skip
    with pytest.raises(ActuatorError, match="share nodes"):
        solve_case_build(short)


def solve_case_build(case: dict):
    from frde.solver.problems.registry import PROBLEMS
    from frde.solver.run import resolve_case

    c = resolve_case(case)
    return PROBLEMS[c.problem].build(c)


def test_charge_control_traces_the_free_film_through_pull_in():
    """Driven by the charge, the free film passes the voltage maximum (pull-in) without
    continuation: every step lies on the homogeneous voltage-stretch curve, before and after
    the peak, and the sampled peak approaches solver.homogeneous.pull_in."""
    from frde.solver.homogeneous import pull_in

    res = solve_case({"problem": "film", "electric": {"model": "potential"},
                      "loading": {"charge_C": 8e-9, "increments": 40}})  # fmt: skip
    assert res["status"] == "completed", res["message"]
    steps = res["steps"]
    lam = np.array([s["stretch_in_plane"] for s in steps])
    V = np.array([s["voltage_V"] for s in steps])
    q = np.array([s["charge_C"] for s in steps])
    assert np.allclose(q, 8e-9 * np.arange(1, 41) / 40, rtol=1e-9)  # the charge drives
    mat = preset("vhb4905")
    E3, _ = biaxial_field(mat, lam)
    assert np.allclose(V, E3 * 0.5, rtol=1e-6)
    p = pull_in(mat)
    k = int(np.argmax(V))
    assert 0 < k < len(V) - 5 and V[-1] < 0.97 * V[k]  # past the peak, well down the branch
    assert lam[-1] > 1.6 and np.all(np.diff(lam) > 0)  # the stretch keeps rising
    assert V[k] == pytest.approx(p.field_V_per_mm * 0.5, rel=2e-4)
    assert V[k] <= p.field_V_per_mm * 0.5 * (1 + 1e-9)  # a sample cannot exceed the peak


def test_bilayer_charge_control_reaches_the_voltage_controlled_state():
    """Driving the bilayer by the charge the voltage-controlled run ends with gives that
    run's state (and its voltage) back."""
    mesh = {"elements_length": 12, "elements_width": 2, "elements_per_layer": 1}
    base = {"electric": {"model": "potential"}, "mesh": mesh}
    tight = {"rtol": 1e-10, "utol": 1e-9}
    by_v = solve_case({**base, "loading": {"voltage_V": 3000.0, "increments": 3},
                       "solver": tight})  # fmt: skip
    Q = by_v["steps"][-1]["charge_C"]
    by_q = solve_case({**base, "loading": {"charge_C": Q, "increments": 3}, "solver": tight})
    a, b = by_v["steps"][-1], by_q["steps"][-1]
    assert b["voltage_V"] == pytest.approx(3000.0, rel=1e-7)
    assert b["tip_uz_mm"] == pytest.approx(a["tip_uz_mm"], rel=1e-6)
    assert b["charge_C"] == pytest.approx(Q, rel=1e-9)


def test_staged_potential_case_ends_where_one_ramp_ends(tmp_path):
    """Stretch, then the voltage, on electrodes: the same state (and charge) as one ramp of
    both, as a path-independent hyperelastic equilibrium must be."""
    m = box_mesh("hexahedron20", n=(4, 1, 2), size=(10.0, 2.0, 0.5))
    surfaces = {name: faces_on(m, fn) for name, fn in {
        "base": lambda x, y, z: np.isclose(z, 0.0), "lid": lambda x, y, z: np.isclose(z, 0.5),
        "left": lambda x, y, z: np.isclose(x, 0.0), "right": lambda x, y, z: np.isclose(x, 10.0),
    }.items()}  # fmt: skip
    write_gmsh(tmp_path / "block.msh", m, surfaces)
    pull = {"set": "right", "displacement_mm": {"x": 1.0}}
    base = {
        "problem": "mesh", "geometry": {"mesh_file": str(tmp_path / "block.msh")},
        "regions": {"bottom": {"material": "silicone"}, "top": {"material": "silicone"}},
        "boundary": [{"set": "left", "fix": ["x", "y", "z"]}],
        "electric": {"model": "potential"},
        "electrode": [{"set": "lid", "voltage": "applied"}, {"set": "base", "voltage_V": 0.0}],
        "point": [{"name": "mid", "at_mm": [5.0, 1.0, 0.5]}],
        "solver": {"rtol": 1e-11, "utol": 1e-10},
    }  # fmt: skip
    one = solve_case({**base, "boundary": base["boundary"] + [pull],
                      "loading": {"voltage_V": 3000.0, "increments": 3}})  # fmt: skip
    staged = solve_case({**base, "stage": [
        {"name": "pre", "increments": 2, "boundary": [pull]},
        {"name": "volt", "increments": 3, "voltage_V": 3000.0, "boundary": [pull]},
    ]})  # fmt: skip
    a, b = one["steps"][-1], staged["steps"][-1]
    assert b["voltage_V"] == a["voltage_V"] == 3000.0
    for key in ("mid_ux_mm", "mid_uz_mm", "charge_C"):
        assert b[key] == pytest.approx(a[key], rel=1e-8, abs=1e-12), key
    assert a["charge_C"] > 0 and abs(a["mid_uz_mm"]) > 1e-4  # charged and deformed
