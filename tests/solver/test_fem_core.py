"""FE core against independent truths: shape functions, patch test, FD tangent, quadratic
convergence, FE = material point, pull-in limit point, rigid tie + dead load."""

import numpy as np
import pytest
import scipy.sparse as sp
from frde.solver.fem.assembly import Assembler, MaterialRegion, SparsePattern
from frde.solver.fem.constraints import Dirichlet, DofMap, Tie, constant, ramp
from frde.solver.fem.elements import ELEMENTS
from frde.solver.fem.mesh import graded_coordinates, layered_box
from frde.solver.fem.solve import solve
from frde.solver.fem.stage import DeferredStage, NewtonOptions, Stage
from frde.solver.fem.stepping.adaptive import extrapolate
from frde.solver.homogeneous import biaxial_field, pull_in, pure_shear, uniaxial
from frde.solver.material import FiberDE, preset

from tests.solver.small_meshes import homogeneous_block


def box(n=(2, 2, 2), size=(1.0, 1.0, 1.0), cell_type="hexahedron20", layers=None):
    xs = [np.linspace(0, s, k + 1) for s, k in zip(size, n, strict=True)]
    return layered_box(xs[0], xs[1], layers or [("body", xs[2])], cell_type)


def distort(mesh, rng, amount=0.08):
    """Move interior nodes randomly (boundary nodes stay on the box faces)."""
    p = mesh.points
    lo, hi = p.min(axis=0), p.max(axis=0)
    inner = ~(np.isclose(p, lo) | np.isclose(p, hi)).any(axis=1)
    p[inner] += amount * rng.uniform(-1, 1, (int(inner.sum()), 3)) * (hi - lo) / 4
    return mesh


@pytest.mark.parametrize("cell_type", sorted(ELEMENTS))
def test_shape_functions_partition_unity_and_gradients(cell_type, rng):
    el = ELEMENTS[cell_type]
    xi = rng.uniform(-1, 1, (7, 3))
    N, dN = el.shape(xi)
    assert np.allclose(N.sum(axis=1), 1.0)
    assert np.allclose(dN.sum(axis=1), 0.0)
    # Kronecker property at the nodes
    assert np.allclose(el.shape(el.ref_nodes)[0], np.eye(el.n_nodes), atol=1e-12)
    h = 1e-6
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        fd = (el.shape(xi + d)[0] - el.shape(xi - d)[0]) / (2 * h)
        assert np.allclose(fd, dN[:, :, k], atol=1e-8)


def test_layered_box_regions_and_nodes():
    m = layered_box(
        graded_coordinates(100.0, 10, 1.0),
        np.linspace(0, 5, 2),
        [("passive", np.linspace(0, 0.25, 2)), ("active", np.linspace(0.25, 0.5, 3))],
    )
    assert len(m.regions["passive"]) == 10 and len(m.regions["active"]) == 20
    zc = m.points[m.cells].mean(axis=1)[:, 2]
    assert (zc[m.regions["passive"]] < 0.25).all() and (zc[m.regions["active"]] > 0.25).all()
    m.node_at((100.0, 2.5, 0.25))  # a mid-edge node exists at the tip mid-width
    with pytest.raises(ValueError, match="no mesh node"):
        m.node_at((50.3, 1.0, 0.1))
    x = graded_coordinates(1.0, 8, 1.0)
    assert np.diff(x)[0] < np.diff(x)[4]  # finer at the ends


def fiber_field_regions(mesh, E=(0.0, 0.0, 9000.0)):
    mat = preset("cotton-silicone", 30.0)
    return {"body": MaterialRegion(mesh.regions["body"], mat, np.array(E))}


@pytest.mark.parametrize(
    "cell_type, quad",
    [("hexahedron20", None), ("hexahedron20", 2), ("hexahedron27", None), ("hexahedron", None)],
    ids=["hex20", "hex20-reduced", "hex27", "hex8"],
)
def test_patch_test_homogeneous_deformation_is_exact(cell_type, quad, rng):
    mesh = distort(box(cell_type=cell_type), rng)
    asm = Assembler(mesh, fiber_field_regions(mesh), quad_order=quad)
    F0 = np.array([[1.15, 0.05, 0.0], [-0.03, 0.92, 0.02], [0.01, 0.0, 1.04]])
    X = mesh.points
    p = X.min(axis=0), X.max(axis=0)
    bnd = mesh.nodes_where(lambda x, y, z: np.isclose(X, p[0]).any(1) | np.isclose(X, p[1]).any(1))
    u_exact = X @ (F0 - np.eye(3)).T
    bcs = [Dirichlet(bnd, c, ramp(0.0, u_exact[bnd, c])) for c in range(3)]
    res = solve(asm, [Stage("patch", 2, bcs, field_scale=lambda lam: lam)])
    assert res.status == "completed"
    u = res.reports[-1].u
    assert np.abs(u - u_exact).max() < 1e-10
    F = asm.deformation_gradient(u, np.arange(mesh.n_elements))
    assert np.abs(F - F0).max() < 1e-10


@pytest.mark.parametrize("quad", [None, 2], ids=["full", "reduced"])
def test_assembled_tangent_equals_fd_of_residual(quad, rng):
    mesh = distort(box((2, 1, 2), (4.0, 1.0, 0.5)), rng)
    asm = Assembler(mesh, fiber_field_regions(mesh), quad_order=quad)
    u = 0.01 * rng.standard_normal((mesh.n_nodes, 3))
    r, _, Ke = asm.assemble(u, 1.0)
    red = np.arange(asm.ndof)
    K = SparsePattern(asm.edof, red, asm.ndof).matrix(Ke)
    assert abs(K - K.T).max() < 1e-12 * abs(K).max()  # hyperelastic: symmetric
    for _ in range(3):
        d = rng.standard_normal(asm.ndof)
        h = 1e-6
        rp = asm.assemble(u + h * d.reshape(-1, 3), 1.0, tangent=False)[0]
        rm = asm.assemble(u - h * d.reshape(-1, 3), 1.0, tangent=False)[0]
        fd = (rp - rm) / (2 * h)
        assert np.linalg.norm(fd - K @ d) <= 1e-6 * np.linalg.norm(fd)


@pytest.mark.parametrize("n_width", [1, 2])
def test_reduced_integration_hex20_has_no_spurious_zero_energy_mode(n_width):
    """A clamped strip with one element per layer (the bilayer's default layout): the 2x2x2
    rule only softens the element, so its softest mode stays close to the 3x3x3 rule's; a
    spurious (hourglass) mode would put an eigenvalue near zero."""
    mesh = layered_box(
        graded_coordinates(20.0, 8, 1.0),
        np.linspace(0, 2.0, n_width + 1),
        [("body", np.linspace(0, 0.5, 3))],
        "hexahedron20",
    )
    mat = preset("silicone")
    clamp = mesh.nodes_where(lambda x, y, z: np.isclose(x, 0))
    dm = DofMap.build(3 * mesh.n_nodes, [Dirichlet(clamp, c, constant(0.0)) for c in range(3)], [])
    lowest = {}
    for quad in (2, 3):
        asm = Assembler(
            mesh, {"body": MaterialRegion(mesh.regions["body"], mat, np.zeros(3))}, quad_order=quad
        )
        _, _, Ke = asm.assemble(np.zeros((mesh.n_nodes, 3)), 0.0)
        K = SparsePattern(asm.edof, dm.red, dm.n_red).matrix(Ke).toarray()
        ev = np.linalg.eigvalsh(K)
        lowest[quad] = ev[:6]
    assert (lowest[2] > 0.3 * lowest[3]).all() and (lowest[2] <= lowest[3] * (1 + 1e-9)).all()


def test_reduced_pattern_equals_T_K_T(rng):
    mesh = box((2, 1, 1))
    asm = Assembler(mesh, fiber_field_regions(mesh))
    clamp = mesh.nodes_where(lambda x, y, z: np.isclose(x, 0))
    tip = mesh.nodes_where(lambda x, y, z: np.isclose(x, 1))
    dm = DofMap.build(
        asm.ndof,
        [Dirichlet(clamp, c, constant(0.0)) for c in range(3)],
        [Tie(tip, 2, force_N=constant(1.0))],
    )
    _, _, Ke = asm.assemble(0.01 * rng.standard_normal((mesh.n_nodes, 3)), 0.5)
    full = SparsePattern(asm.edof, np.arange(asm.ndof), asm.ndof).matrix(Ke)
    T = sp.csr_matrix(
        (np.ones((dm.red >= 0).sum()), (np.flatnonzero(dm.red >= 0), dm.red[dm.red >= 0])),
        shape=(asm.ndof, dm.n_red),
    )
    pattern = SparsePattern(asm.edof, dm.red, dm.n_red)
    red = pattern.matrix(Ke)
    assert abs(red - T.T @ full @ T).max() < 1e-12 * abs(full).max()
    upper = pattern.matrix(Ke, upper=True)  # what a symmetric solver is given
    assert upper.has_sorted_indices
    assert abs(upper - sp.triu(red)).max() == 0.0


def test_quadratic_convergence_in_a_large_rotation_step():
    """A block stretched 1.3x and rotated 90 degrees about Z in 10-degree steps (pure Newton)."""
    mesh = box((2, 2, 2))
    mat = FiberDE(c10=0.2, c01=0.05, bulk_modulus=20.0)
    asm = Assembler(mesh, {"body": MaterialRegion(mesh.regions["body"], mat, np.zeros(3))})
    X = mesh.points
    ends = mesh.nodes_where(lambda x, y, z: np.isclose(x, 0) | np.isclose(x, 1))

    def target(lam, c):
        t = np.radians(90.0) * lam
        R = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
        return ((X[ends] * [1 + 0.3 * lam, 1.0, 1.0]) @ R.T - X[ends])[:, c]

    bcs = [Dirichlet(ends, c, lambda lam, c=c: target(lam, c)) for c in range(3)]
    res = solve(asm, [Stage("rotate", 9, bcs)], NewtonOptions(max_chord_steps=0))
    assert res.status == "completed"
    assert len({h["lam"] for h in res.history}) == 9  # no cut-back was needed
    for lam in np.arange(1, 10) / 9:
        e = [h["residual_norm"] / h["reference"] for h in res.history if np.isclose(h["lam"], lam)]
        tail = [(a, b) for a, b in zip(e[:-1], e[1:], strict=True) if a < 1e-2 and b > 1e-14]
        assert tail, e  # (the path's slope predictor may start inside the quadratic range)
        for a, b in tail:
            assert b <= 10.0 * a**2, e


def test_fe_uniaxial_with_fibres_equals_material_point():
    mat = preset("cotton-silicone", 30.0)
    mesh, asm, bcs = homogeneous_block(mat)
    right = mesh.nodes_where(lambda x, y, z: np.isclose(x, 1))
    bcs = bcs + [Dirichlet(right, 0, ramp(0.0, 0.25))]
    res = solve(asm, [Stage("pull", 5, bcs)])
    assert res.status == "completed"
    lam = np.array([1 + r.u[right, 0].mean() for r in res.reports])
    force = np.array([r.internal_force.reshape(-1, 3)[right, 0].sum() for r in res.reports])
    ref = uniaxial(mat, lam)
    assert np.allclose(force, ref.nominal_stress, rtol=1e-6)  # unit cross-section
    corner = mesh.node_at((1, 1, 1))
    lat = np.array([[1 + r.u[corner, 1], 1 + r.u[corner, 2]] for r in res.reports])
    assert np.allclose(lat, ref.lateral_stretch, rtol=1e-6)


def test_fe_free_film_under_field_equals_material_point():
    mat = preset("silicone")
    E3 = 0.8 * pull_in(mat).field_V_per_mm
    mesh, asm, bcs = homogeneous_block(mat, (0.0, 0.0, E3))
    res = solve(asm, [Stage("field", 4, bcs, field_scale=lambda lam: lam)])
    assert res.status == "completed"
    corner = mesh.node_at((1, 1, 1))
    for rep in res.reports:
        lam = 1 + rep.u[corner, 0]
        assert np.isclose(1 + rep.u[corner, 1], lam, rtol=1e-10)  # equal-biaxial
        E_hom, l3 = biaxial_field(mat, [lam])
        assert E_hom[0] == pytest.approx(rep.field_scale * E3, rel=1e-6)
        assert 1 + rep.u[corner, 2] == pytest.approx(l3[0], rel=1e-6)


def test_voltage_controlled_film_ends_at_the_pull_in_limit_point():
    mat = FiberDE(c10=0.1, c01=0.0, eps_r=4.0)
    p = pull_in(mat)
    mesh, asm, bcs = homogeneous_block(mat, (0.0, 0.0, 1.3 * p.field_V_per_mm), n=(1, 1, 1))
    res = solve(
        asm,
        [
            Stage(
                "field",
                4,
                bcs,
                field_scale=lambda lam: lam,
                values=lambda lam: {"field": lam * 1.3 * p.field_V_per_mm},
            )
        ],
        NewtonOptions(min_increment=1e-4),
    )
    assert res.status == "limit_point"
    assert "no equilibrium beyond" in res.message
    last = res.reports[-1]  # every converged report is kept
    assert last.field_scale * 1.3 < 1.0
    # the last converged state is within 2 % of the homogeneous pull-in field
    lam_stop = float(res.message.split("load factor ")[1].split()[0])
    assert lam_stop * 1.3 == pytest.approx(1.0, abs=0.02)


def test_rigid_tie_with_dead_load_reproduces_homogeneous_pure_shear():
    mat = preset("vhb4905")
    T, W, H = 0.5, 1.0, 1.0
    mesh = box((1, 1, 1), (W, H, T))
    asm = Assembler(
        mesh, {"body": MaterialRegion(mesh.regions["body"], mat, np.array([0, 0, 2000.0 / T]))}
    )
    X = mesh.points
    xface = mesh.nodes_where(lambda x, y, z: np.isclose(x, 0) | np.isclose(x, W))
    top = mesh.nodes_where(lambda x, y, z: np.isclose(y, H))
    bottom = mesh.nodes_where(lambda x, y, z: np.isclose(y, 0))
    z0 = mesh.nodes_where(lambda x, y, z: np.isclose(z, 0))
    hold = [
        Dirichlet(xface, 0, ramp(0.0, (2.0 - 1.0) * X[xface, 0])),
        Dirichlet(top, 1, constant(0.0)),
        Dirichlet(z0, 2, constant(0.0)),
    ]
    sep = -(2.36 - 1.0) * H
    st1 = Stage("prestretch", 4, hold, ties=[Tie(bottom, 1, displacement_mm=ramp(0.0, sep))])

    def st2(reports):
        P1 = reports[-1].internal_force.reshape(-1, 3)[bottom, 1].sum()
        hold2 = [Dirichlet(b.nodes, b.component, constant(b.value_mm(1.0))) for b in hold]
        return Stage(
            "voltage",
            4,
            hold2,
            ties=[Tie(bottom, 1, force_N=constant(P1))],
            field_scale=lambda lam: lam,
        )

    res = solve(asm, [st1, DeferredStage("voltage", 4, st2)])
    assert res.status == "completed"
    volt = [r for r in res.reports if r.stage == "voltage"]
    V = np.array([r.field_scale * 2000.0 for r in volt])
    stretch = np.array([(H - r.u[bottom[0], 1]) / H for r in volt])
    hom = pure_shear(mat, 2.0, 2.36, voltage_V=V, thickness_mm=T, width_mm=W)
    assert np.allclose(stretch, hom.stretch_vertical, rtol=1e-6)
    P1 = res.reports[3].internal_force.reshape(-1, 3)[bottom, 1].sum()
    assert abs(P1) == pytest.approx(hom.dead_load_N * W / W, rel=1e-6)


def test_path_extrapolation_is_exact_for_polynomials_and_even_paths():
    """The load-driven predictor: Lagrange extrapolation of degree n - 1 through n converged
    states reproduces a polynomial path of that degree, and, in lam**2, an even one."""
    q = lambda lam: np.array([1 + 2 * lam - lam**2 + 0.5 * lam**3, 3 * lam])  # noqa: E731
    pts = [(lam, q(lam)) for lam in (0.1, 0.25, 0.4, 0.5)]
    assert np.allclose(extrapolate(pts, 0.8), q(0.8))
    even = lambda lam: np.array([1 + 2 * lam**2 + 3 * lam**4 + 4 * lam**6])  # noqa: E731
    pts = [(lam**2, even(lam)) for lam in (0.1, 0.25, 0.4, 0.5)]
    assert np.allclose(extrapolate(pts, 0.8**2), even(0.8))
    assert not np.allclose(
        extrapolate([(lam, v) for (lam, v) in [(0.1, even(0.1)), (0.25, even(0.25))]], 0.8),
        even(0.8),
    )


def test_even_predictor_changes_the_work_not_the_answer():
    """A field-driven bilayer solved with the predictor in lam**2 and in lam: same tip
    deflection (to the Newton tolerance), and the even predictor needs fewer tangents."""
    from frde.solver.case import parse_case
    from frde.solver.problems import bilayer

    case = parse_case(
        {
            "loading": {"voltage_V": 3000.0, "increments": 2},
            "mesh": {"elements_length": 20, "elements_width": 2, "elements_per_layer": 1},
        }
    )
    out = {}
    for even in (True, False):
        s = bilayer.build(case)
        s.stages[0].even_in_lam = even
        s.options.path_slopes = False  # the value extrapolation (the slopes' is the next test)
        res = solve(Assembler(s.mesh, s.regions, quad_order=s.quad_order), s.stages, s.options)
        assert res.status == "completed"
        out[even] = (s.step_values(res.reports[-1])["tip_uz_mm"], res.counts["tangent_assemblies"])
    assert out[True][0] == pytest.approx(out[False][0], rel=1e-4)
    assert out[True][1] < out[False][1]


def test_tangent_without_forces_is_the_same_tangent(rng):
    """assemble(..., forces=False) skips the internal forces, not any part of the tangent."""
    mesh = distort(box((2, 1, 2), (4.0, 1.0, 0.5)), rng)
    asm = Assembler(mesh, fiber_field_regions(mesh), quad_order=2)
    u = 0.01 * rng.standard_normal((mesh.n_nodes, 3))
    r, r_abs, Ke = asm.assemble(u, 1.0)
    r2, r_abs2, Ke2 = asm.assemble(u, 1.0, forces=False)
    assert r2 is None and r_abs2 is None and r is not None and r_abs is not None
    assert np.array_equal(Ke, Ke2)


def test_pardiso_solves_definite_and_indefinite_systems():
    """The PARDISO wrapper (upper triangle in) against a dense solve: Cholesky for a
    positive-definite matrix, reused for a second matrix of the same pattern, then the switch
    to LDL^T once a matrix is indefinite, and a new pattern."""
    pytest.importorskip("pypardiso")
    from frde.solver.fem.linear import make_linear_solver

    rng = np.random.default_rng(3)
    n = 40
    B = sp.random(n, n, density=0.1, random_state=rng) + sp.eye(n)
    spd = (B @ B.T + n * sp.eye(n)).tocsr()
    shift = sp.diags(np.r_[-3.0 * n, np.zeros(n - 1)])  # one negative eigenvalue after this
    name, factor = make_linear_solver("pardiso")
    assert getattr(factor, "takes_upper_triangle", False)
    b = rng.standard_normal(n)
    for A, mtype in [
        (spd, 2),
        (2.0 * spd, 2),
        ((spd + shift - 2 * n * sp.eye(n)).tocsr(), -2),
        (spd, -2),
        ((spd + sp.eye(n, k=5) + sp.eye(n, k=-5)).tocsr(), -2),
    ]:
        x = factor(sp.triu(A).tocsr())(b)
        assert np.allclose(A.toarray() @ x, b, rtol=1e-9, atol=1e-9)
        assert factor.mtype == mtype
