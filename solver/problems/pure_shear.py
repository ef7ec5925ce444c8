"""VHB 4905 pure-shear strip between rigid clamps (B2 in docs/benchmarks.md, paper Sec. 4.2).

Strip W (X) x H (Y) x T (Z), both faces electroded: E = (0, 0, V / T). The clamps on the long
faces Y = 0 and Y = H hold x = lambda_h X and u_z = 0; the top clamp has u_y = 0 and the bottom
clamp moves in Y as one rigid body. Stage "prestretch" drives the clamp separation to
lambda_v H at V = 0 and records the clamp force P1; stage "voltage" holds P1 as a dead load and
ramps the voltage. The strip is mirror-symmetric about X = W/2 and Z = T/2: with even element
counts only that quarter is modelled (forces doubled).
"""

from __future__ import annotations

import numpy as np

from solver.case import MeshSpec, PureShearCase
from solver.fem.assembly import Region
from solver.fem.constraints import Dirichlet, Tie, constant, ramp
from solver.fem.newton import Report, Stage
from solver.problems.common import ProblemSetup, box_mesh, newton_options, reaction

DEFAULT_INTEGRATION = "full"  # hex20 Gauss rule when a case does not say (docs/elements.md)
DEFAULT_MESH = MeshSpec(
    elements_length=24, elements_width=4, elements_per_layer=2, order=2, grading=0.5
)
PRESTRETCH_REPORTS = 4  # internal levels of the pre-stretch stage (only its end is a result step)


def default_mesh(case: PureShearCase) -> MeshSpec:
    return DEFAULT_MESH


def build(case: PureShearCase) -> ProblemSetup:
    g, ps, ld = case.geometry, case.prestretch, case.loading
    ms = case.mesh or default_mesh(case)
    W, H, T = g.width_mm, g.height_mm, g.thickness_mm
    sym = ms.elements_length % 2 == 0 and ms.elements_per_layer % 2 == 0
    fx = 2 if sym else 1
    mesh = box_mesh(
        W / fx,
        H,
        [("strip", T / fx, ms.elements_per_layer // fx)],
        ms.elements_length // fx,
        ms.elements_width,
        ms.order,
        ms.grading,
    )
    x0 = W / 2 if sym else 0.0  # the quarter spans X in [W/2, W], Z in [0, T/2]
    mesh.points[:, 0] += x0
    mat = case.material.build()
    regions = {"strip": Region(mesh.regions["strip"], mat, np.array([0.0, 0.0, ld.voltage_V / T]))}
    X = mesh.points[:, 0]
    bottom = mesh.nodes_where(lambda x, y, z: np.isclose(y, 0.0))
    top = mesh.nodes_where(lambda x, y, z: np.isclose(y, H))
    xc = W / 2  # stretch about the centre line: u_x = (lambda_h - 1)(X - W/2)
    ux_full = lambda nodes: (ps.horizontal - 1.0) * (X[nodes] - xc)  # noqa: E731
    clamp_bcs = [
        Dirichlet(top, 0, ramp(0.0, ux_full(top)), "top clamp x"),
        Dirichlet(bottom, 0, ramp(0.0, ux_full(bottom)), "bottom clamp x"),
        Dirichlet(top, 1, constant(0.0), "top clamp y"),
        Dirichlet(top, 2, constant(0.0), "top clamp z"),
        Dirichlet(bottom, 2, constant(0.0), "bottom clamp z"),
    ]
    if sym:
        mid = mesh.nodes_where(
            lambda x, y, z: np.isclose(x, W / 2) & ~np.isclose(y, 0) & ~np.isclose(y, H)
        )
        clamp_bcs.append(Dirichlet(mid, 0, constant(0.0), "symmetry X = W/2"))
        midz = mesh.nodes_where(
            lambda x, y, z: np.isclose(z, T / 2) & ~np.isclose(y, 0) & ~np.isclose(y, H)
        )
        clamp_bcs.append(Dirichlet(midz, 2, constant(0.0), "symmetry Z = T/2"))
    factor = 4.0 if sym else 1.0
    sep = -(ps.vertical - 1.0) * H  # bottom clamp displacement in Y at the end of stage 1
    hold_x = [Dirichlet(b.nodes, b.component, constant(b.value_mm(1.0)), b.name) for b in clamp_bcs]

    stage1 = Stage(
        name="prestretch",
        n_reports=PRESTRETCH_REPORTS,
        dirichlet=clamp_bcs,
        ties=[Tie(bottom, 1, displacement_mm=ramp(0.0, sep), name="bottom clamp y")],
        field_scale=lambda lam: 0.0,
        values=lambda lam: {"voltage_V": 0.0},
    )

    def stage2(reports: list[Report]) -> Stage:
        P1 = reaction(reports[-1], bottom, 1)  # N on the modelled part, along +Y
        return Stage(
            name="voltage",
            n_reports=ld.increments,
            dirichlet=hold_x,
            ties=[Tie(bottom, 1, force_N=constant(P1), name="dead load")],
            field_scale=lambda lam: lam,
            values=lambda lam: {"voltage_V": lam * ld.voltage_V},
            even_in_lam=True,  # the dead load is held; only the field moves, entering squared
        )

    stage2.expected_reports = ld.increments

    def step_values(rep: Report) -> dict | None:
        if rep.stage == "prestretch" and rep.lam < 1.0:
            return None
        uy = float(rep.u[bottom[0], 1])
        return {
            "voltage_V": rep.values["voltage_V"],
            "stretch_vertical": (H - uy) / H,
            "dead_load_N": abs(factor * reaction(rep, bottom, 1)),
        }

    prov = {
        "symmetry": "quarter model X >= W/2, Z <= T/2 (mirror planes)" if sym else "full strip",
        "mesh": ms.model_dump(),
    }
    return ProblemSetup(
        mesh,
        regions,
        [stage1, stage2],
        newton_options(case.solver),
        step_values,
        prov,
        quad_order=ms.quadrature_order(DEFAULT_INTEGRATION),
    )
