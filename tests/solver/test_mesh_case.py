"""problem = "mesh": the bilayer rebuilt from a gmsh file of its own hexahedra, element patch
tests, consistent loads, and the errors a user's mesh can cause."""

from __future__ import annotations

import numpy as np
import pytest
from mesh_files import faces_on, write_gmsh

from solver.case import CaseError, parse_case
from solver.fem.mesh import Mesh
from solver.problems import bilayer, mesh_case
from solver.run import resolve_case, solve_case

SMALL = {"elements_length": 12, "elements_width": 2, "elements_per_layer": 1}
# Newton's adaptive choices (chord steps, increments) switch on thresholds, so two assemblies
# that differ in round-off (the regions in another order) may converge by other paths; tight
# tolerances make both answers exact to ~1e-11, so that 1e-9 tests the model, not the path
TIGHT = {"rtol": 1e-11, "utol": 1e-10}


def builtin(angle, tip, mesh=SMALL, volt=4000.0, inc=2):
    case = {"problem": "bilayer", "loading": {"voltage_V": volt, "increments": inc, "tip": tip},
            "mesh": {**mesh, "integration": "reduced"}, "solver": TIGHT}  # fmt: skip
    if angle is not None:
        case["active"] = {"fiber_angle_deg": angle}
    return case


def bilayer_as_mesh_case(tmp_path, angle, tip, volt=4000.0, inc=2, binary=False):
    """The built-in bilayer's own (half-model) hexahedra as a gmsh file, and the mesh case
    that asks the same of it."""
    setup = bilayer.build(resolve_case(builtin(angle, tip, volt=volt, inc=inc)))
    m = setup.mesh
    L, W2 = m.points[:, 0].max(), m.points[:, 1].max()
    surfaces = {
        "clamp": faces_on(m, lambda x, y, z: np.isclose(x, 0.0)),
        "tip_face": faces_on(m, lambda x, y, z: np.isclose(x, L)),
        "symmetry": faces_on(m, lambda x, y, z: np.isclose(y, W2)),
    }
    path = write_gmsh(tmp_path / "bilayer.msh", m, surfaces, binary=binary)
    active = {"material": "cotton-silicone", "electrode_gap_mm": 0.25}
    if angle is not None:
        active["fiber_angle_deg"] = angle
    boundary = [{"set": "clamp", "fix": ["x", "y", "z"]}, {"set": "symmetry", "fix": ["y"]}]
    if tip == "blocked":
        boundary.append({"set": "tip_face", "fix": ["z"]})
    case = {
        "problem": "mesh",
        "geometry": {"mesh_file": str(path)},
        "regions": {"active": active, "passive": {"material": "silicone"}},
        "boundary": boundary,
        "point": [{"name": "tip", "at_mm": [L, W2, 0.25]}],
        "reaction": [{"name": "tip_face", "set": "tip_face", "component": "z"}],
        "loading": {"voltage_V": volt, "increments": inc},
        "mesh": {"integration": "reduced"},
        "solver": TIGHT,
    }
    return case


@pytest.mark.parametrize(
    "angle,tip", [(None, "free"), (90.0, "free"), (90.0, "blocked"), (None, "blocked")]
)
def test_bilayer_from_a_gmsh_file_equals_the_builtin_bilayer(tmp_path, monkeypatch, angle, tip):
    # SuperLU: the same matrices give the same Newton path (threaded PARDISO differs run to
    # run at the Newton tolerance, 1e-7, which would hide a real difference of that size)
    monkeypatch.setenv("FRDE_LINEAR_SOLVER", "scipy")
    ref = solve_case(builtin(angle, tip))
    got = solve_case(bilayer_as_mesh_case(tmp_path, angle, tip, binary=tip == "blocked"))
    assert ref["status"] == got["status"] == "completed", got["message"]
    assert len(ref["steps"]) == len(got["steps"]) == 2
    for a, b in zip(ref["steps"], got["steps"], strict=True):
        assert b["voltage_V"] == a["voltage_V"]
        assert b["tip_ux_mm"] == pytest.approx(a["tip_ux_mm"], rel=1e-9, abs=1e-12)
        assert b["tip_uz_mm"] == pytest.approx(a["tip_uz_mm"], rel=1e-9, abs=1e-12)
        if tip == "blocked":  # the half model: the built-in doubles its reaction
            assert 2 * abs(b["tip_face_N"]) == pytest.approx(a["blocking_force_N"], rel=1e-9)
    assert got["provenance"]["dofs"] == ref["provenance"]["dofs"]


def _unit_cube_mesh(cell_type: str, tmp_path, distort: bool = True):
    """A distorted unit cube meshed by gmsh (second order) with its six faces as sets."""
    gmsh = pytest.importorskip("gmsh")
    gmsh.initialize(["-v", "0"])
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        gmsh.model.add("cube")
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        if cell_type == "wedge15":
            gmsh.model.remove()
            gmsh.model.add("cube")
            gmsh.model.geo.addPoint(0, 0, 0, 0.4, 1)
            gmsh.model.geo.addPoint(1, 0, 0, 0.4, 2)
            gmsh.model.geo.addPoint(1, 1, 0, 0.4, 3)
            gmsh.model.geo.addPoint(0, 1, 0, 0.4, 4)
            for i in range(4):
                gmsh.model.geo.addLine(i + 1, (i + 1) % 4 + 1, i + 1)
            gmsh.model.geo.addCurveLoop([1, 2, 3, 4], 1)
            gmsh.model.geo.addPlaneSurface([1], 1)
            gmsh.model.geo.extrude([(2, 1)], 0, 0, 1, numElements=[3], recombine=True)
            gmsh.model.geo.synchronize()
        gmsh.model.addPhysicalGroup(3, [v for _, v in gmsh.model.getEntities(3)], name="body")
        for _, s in gmsh.model.getEntities(2):
            x, y, z = _center(gmsh, s)
            name = None
            for ax, v in enumerate((x, y, z)):
                if abs(v) < 1e-9:
                    name = "xyz"[ax] + "0"
                elif abs(v - 1) < 1e-9:
                    name = "xyz"[ax] + "1"
            gmsh.model.addPhysicalGroup(2, [s], name=name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.45)
        gmsh.option.setNumber("Mesh.SecondOrderIncomplete", 1)  # serendipity: wedge15
        gmsh.model.mesh.generate(3)
        gmsh.model.mesh.setOrder(2)
        path = tmp_path / f"cube-{cell_type}.msh"
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(str(path))
    finally:
        gmsh.finalize()
    return path


def _center(gmsh, s):
    b = gmsh.model.getBoundingBox(2, s)
    return ((b[0] + b[3]) / 2, (b[1] + b[4]) / 2, (b[2] + b[5]) / 2)


@pytest.mark.parametrize("cell_type", ["tetra10", "wedge15"])
def test_patch_test_homogeneous_stretch_is_reproduced_to_round_off(tmp_path, cell_type):
    """Unstructured second-order cells from gmsh: faces x0, y0, z0 on rollers, x1 pulled:
    the solution is the homogeneous uniaxial state (solver.homogeneous) at every point."""
    from solver.homogeneous import uniaxial

    path = _unit_cube_mesh(cell_type, tmp_path)
    am = mesh_case.read_actuator_mesh(path)
    assert am.mesh.cell_type == cell_type, am.mesh.cell_type
    stretch = 1.2
    case = parse_case({
        "problem": "mesh", "geometry": {"mesh_file": str(path)},
        "regions": {"body": {"material": "cotton-silicone", "fiber_angle_deg": 30.0}},
        "boundary": [{"set": "x0", "fix": ["x"]}, {"set": "y0", "fix": ["y"]},
                     {"set": "z0", "fix": ["z"]},
                     {"set": "x1", "displacement_mm": {"x": stretch - 1.0}}],
        "point": [{"name": "corner", "at_mm": [1.0, 1.0, 1.0]},
                  {"name": "inner", "at_mm": [0.37, 0.61, 0.29]}],
        "reaction": [{"name": "pull", "set": "x1", "component": "x"}],
        "loading": {"increments": 2},
    })  # fmt: skip
    r = solve_case(case)
    assert r["status"] == "completed", r["message"]
    mat = case.regions["body"].build()
    hom = uniaxial(mat, stretch=[stretch])
    s = r["steps"][-1]
    # a +-30 deg pair shears nothing on average but its lateral stretches differ
    lat2, lat3 = hom.lateral_stretch[0]
    assert s["corner_ux_mm"] == pytest.approx(stretch - 1.0, abs=1e-12)
    assert s["corner_uy_mm"] == pytest.approx(lat2 - 1.0, rel=1e-6, abs=1e-9)
    assert s["corner_uz_mm"] == pytest.approx(lat3 - 1.0, rel=1e-6, abs=1e-9)
    assert s["inner_ux_mm"] == pytest.approx(0.37 * (stretch - 1.0), rel=1e-6, abs=1e-9)
    # the pull: nominal stress times the reference area 1 mm^2
    assert s["pull_N"] == pytest.approx(hom.nominal_stress[0], rel=1e-6)


def test_consistent_loads_sum_to_the_force_and_balance_the_reaction(tmp_path):
    """A dead force on a face set, shared by consistent weights: the fixed face reacts with
    exactly minus that force (equilibrium), for a quadratic tet mesh."""
    path = _unit_cube_mesh("tetra10", tmp_path)
    case = {
        "problem": "mesh", "geometry": {"mesh_file": str(path)},
        "regions": {"body": {"material": "silicone"}},
        "boundary": [{"set": "x0", "fix": ["x", "y", "z"]}, {"set": "x1", "force_N": {"z": 0.01}}],
        "point": [{"name": "tip", "at_mm": [1.0, 0.5, 0.5]}],
        "reaction": [{"name": "clamp", "set": "x0", "component": "z"}],
        "loading": {"increments": 1},
    }  # fmt: skip
    r = solve_case(case)
    assert r["status"] == "completed", r["message"]
    s = r["steps"][-1]
    assert s["clamp_N"] == pytest.approx(-0.01, rel=1e-8)
    assert s["tip_uz_mm"] > 0


def test_mesh_errors_name_the_file_and_the_group(tmp_path):
    base = bilayer_as_mesh_case(tmp_path, None, "free")
    def err(**changes):
        case = {**base, **changes}
        with pytest.raises((mesh_case.MeshInputError, CaseError)) as e:
            solve = mesh_case.build(resolve_case(case))
            assert solve is None
        return str(e.value)

    assert "bilayer.msh" in err(regions={"active": base["regions"]["active"]})
    assert "'passive'" in err(regions={"active": base["regions"]["active"]}) or "passive" in err(
        regions={"active": base["regions"]["active"]})
    msg = err(regions={**base["regions"], "nope": {"material": "silicone"}})
    assert "nope" in msg and "active" in msg
    msg = err(boundary=[{"set": "clampp", "fix": ["x"]}])
    assert "clampp" in msg and "clamp" in msg and "tip_face" in msg
    msg = err(point=[{"name": "far", "at_mm": [500.0, 0.0, 0.0]}])
    assert "far" in msg and "outside the mesh" in msg
    bad = tmp_path / "junk.msh"
    bad.write_text("not a mesh")
    msg = err(geometry={"mesh_file": str(bad)})
    assert "junk.msh" in msg
    with pytest.raises(CaseError, match="parallel"):
        parse_case({**base, "regions": {**base["regions"], "active": {
            "fiber_angle_deg": 30.0, "fiber_reference_axis": [0, 0, 2]}}})  # fmt: skip


def test_inverted_elements_are_named(tmp_path):
    m = bilayer.build(resolve_case(builtin(None, "free"))).mesh
    cells = m.cells.copy()
    cells[3] = cells[3][[1, 0, 2, 3, 5, 4, 6, 7, 8, 11, 10, 9, 12, 15, 14, 13, 17, 16, 18, 19]]
    bad = Mesh(m.points, cells, m.cell_type, m.regions)
    path = write_gmsh(tmp_path / "inv.msh", bad, {})
    with pytest.raises(mesh_case.MeshInputError, match=r"inv.msh: 1 inverted .*e.g. \[\d+\]"):
        mesh_case.read_actuator_mesh(path)


def test_mesh_file_is_relative_to_the_case_file_and_hashed_by_content(tmp_path):
    from solver.case import case_hash, load_case

    case = bilayer_as_mesh_case(tmp_path, None, "free")
    folder = tmp_path / "cases"
    folder.mkdir()
    (tmp_path / "bilayer.msh").rename(folder / "bilayer.msh")
    import tomllib  # noqa: F401 - the case file is TOML, as a user writes it

    text = f'''problem = "mesh"
[geometry]
mesh_file = "bilayer.msh"
[regions.active]
material = "cotton-silicone"
electrode_gap_mm = 0.25
[regions.passive]
material = "silicone"
[[boundary]]
set = "clamp"
fix = ["x", "y", "z"]
[loading]
voltage_V = {case["loading"]["voltage_V"]}
'''
    (folder / "case.toml").write_text(text)
    c = resolve_case(load_case(folder / "case.toml"))
    assert c.geometry.mesh_file == str(folder / "bilayer.msh")
    h1 = case_hash(c)
    with open(folder / "bilayer.msh", "ab") as f:
        f.write(b"\n")
    assert case_hash(resolve_case(load_case(folder / "case.toml"))) != h1
