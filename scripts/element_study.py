"""Evidence for the element choice: a slender clamped cantilever (L/h = 50, square section,
K = 100 mu) under a small tip load, tip deflection over Euler-Bernoulli's P L^3 / (3 E I), for
several element types, integration orders and gradings; then the bilayer tip deflection at
1 kV for hex8 against hex20.

    python scripts/element_study.py > docs/element_study.txt
"""

from __future__ import annotations

import numpy as np

from solver.fem.assembly import Assembler, Region
from solver.fem.constraints import Dirichlet, NodalForces, constant
from solver.fem.loads import traction_nodal_forces
from solver.fem.mesh import graded_coordinates, layered_box
from solver.fem.newton import Stage, solve
from solver.material import FiberDE

L, H = 50.0, 1.0
MAT = FiberDE(c10=0.5, c01=0.0, bulk_modulus=100.0)
E = 9 * MAT.bulk * MAT.shear_modulus / (3 * MAT.bulk + MAT.shear_modulus)
EI = E * H**4 / 12


def cantilever(cell_type: str, nx: int, ncross: int, grading: float, quad: int | None = None):
    mesh = layered_box(
        graded_coordinates(L, nx, grading),
        np.linspace(0, H, ncross + 1),
        [("b", np.linspace(0, H, ncross + 1))],
        cell_type,
    )
    asm = Assembler(mesh, {"b": Region(mesh.regions["b"], MAT, np.zeros(3))}, quad_order=quad)
    clamp = mesh.nodes_where(lambda x, y, z: np.isclose(x, 0))
    tip = mesh.nodes_where(lambda x, y, z: np.isclose(x, L))
    P = 1e-4 * EI / L**2
    f = traction_nodal_forces(mesh, tip, [0, 0, P])[:, 2]
    st = Stage(
        "load",
        1,
        [Dirichlet(clamp, c, constant(0.0)) for c in range(3)],
        forces=[NodalForces(np.arange(mesh.n_nodes), 2, lambda lam: lam * f)],
    )
    res = solve(asm, [st])
    uz = res.reports[-1].u[:, 2][tip].mean()
    return uz / (P * L**3 / (3 * EI)), asm.ndof


def main() -> None:
    print("Cantilever L/h = 50, K = 100 mu, small tip load: u_z / (P L^3 / 3EI)")
    print(f"{'element':14s} {'quad':>4s} {'mesh':>10s} {'grading':>8s} {'DOFs':>7s} {'ratio':>8s}")
    rows = [
        ("hexahedron", None, 25, 2, 1.0),
        ("hexahedron", None, 100, 4, 1.0),
        ("hexahedron20", 2, 25, 2, 1.0),
        ("hexahedron20", None, 25, 2, 0.0),
        ("hexahedron20", None, 50, 2, 0.0),
        ("hexahedron20", None, 200, 2, 0.0),
        ("hexahedron20", None, 25, 2, 1.0),
        ("hexahedron20", None, 50, 2, 1.0),
        ("hexahedron20", None, 25, 1, 1.0),
        ("hexahedron27", None, 25, 2, 1.0),
    ]
    for ct, q, nx, nc, g in rows:
        ratio, dofs = cantilever(ct, nx, nc, g, q)
        qn = str(q or {"hexahedron": 2}.get(ct, 3))
        print(f"{ct:14s} {qn:>4s} {f'{nx}x{nc}x{nc}':>10s} {g:8.1f} {dofs:7d} {ratio:8.4f}")

    from solver.run import solve_case

    print("\nBilayer (no fibres), tip u_z at 1 kV, mm")
    for order, mesh in [(2, (30, 2, 1)), (2, (60, 4, 2))]:
        r = solve_case(
            {
                "loading": {"voltage_V": 1000.0, "increments": 1},
                "mesh": {
                    "elements_length": mesh[0],
                    "elements_width": mesh[1],
                    "elements_per_layer": mesh[2],
                    "order": order,
                },
            }
        )
        print(f"hex20 {mesh}: {r['steps'][-1]['tip_uz_mm']:.5f} ({r['provenance']['dofs']} DOFs)")


if __name__ == "__main__":
    main()
