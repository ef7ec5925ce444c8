"""The problem contract: what the runner, the studies and the service may ask of a problem.

Every problem (``bilayer``, ``pure_shear``, ``tensile``, ``film``, ``mesh``) is one
``Problem``, registered in ``solver.problems.registry``; callers go through it instead of
switching on ``case.problem``. A problem with a structured default mesh (all but ``mesh``)
gets the shared behaviour here (fill in the default mesh, refine by doubling its counts, the
cost from its element counts); the mesh case supplies its own functions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from frde.solver.case import MeshSpec


def _layer_elements(ms: MeshSpec) -> int:
    return ms.elements_per_layer


@dataclass(frozen=True)
class Problem:
    """One kind of actuator problem.

    ``build(case) -> ProblemSetup``: the FE problem of a resolved case.
    ``step_keys(case) -> set[str]``: the keys of the step rows the case reports.
    ``default_cases``: per output key, the case overrides under which it is reported (a
    bilayer's ``blocking_force_N`` needs ``loading.tip = "blocked"``): design search's default.
    ``load_limits``: per load key, the case field that sets the largest value it reaches.
    ``default_mesh(case) -> MeshSpec``, ``default_integration``: a structured problem's
    converged default mesh and hex20 rule (None for a problem whose mesh is a file).
    ``through_thickness(mesh) -> int``: elements through the thickness of a structured mesh.
    ``materials``, ``electroded``, ``region_material``, ``membrane``: which material specs the
    case has, where the field acts, and what a region is made of (the failure margins).
    The functions ``resolve``, ``refined``, ``mesh_cost`` and ``describe`` may be replaced by
    a problem's own (the mesh case does).
    """

    name: str
    description: str  # one line, for listings and --help
    build: Callable[[Any], Any]
    step_keys: Callable[[Any], set[str]]
    default_mesh: Callable[[Any], MeshSpec] | None = None
    default_integration: str = "full"
    through_thickness: Callable[[MeshSpec], int] = _layer_elements
    default_cases: dict[str, dict[str, Any]] = field(default_factory=dict)
    load_limits: dict[str, str] = field(default_factory=dict)
    materials: Callable[[Any], dict[str, Any]] = lambda case: {"material": case.material}
    """The case's material specs by name (``active``, ``passive``, a mesh case's regions)."""
    electroded: Callable[[Any], list[str]] = lambda case: []
    """The names (of ``materials``) of the material an electric field acts in, when driven."""
    region_material: Callable[[Any, str], str] = lambda case, region: "material"
    """The name (of ``materials``) of the material of one of the built problem's regions."""
    membrane: bool = False
    """True when the electroded material is a membrane (a loss of tension wrinkles it)."""
    resolver: Callable[[Any], Any] | None = None
    refiner: Callable[[Any], Any] | None = None
    coster: Callable[[Any], tuple[int, int] | None] | None = None
    describer: Callable[[Any], str] | None = None

    @property
    def reads_mesh_file(self) -> bool:
        """True when the mesh comes from a file (no structured default mesh)."""
        return self.default_mesh is None

    def resolve(self, case: Any) -> Any:
        """The parsed case with every default filled in (its mesh included)."""
        if self.resolver is not None:
            return self.resolver(case)
        if case.mesh is None:
            case = case.model_copy(update={"mesh": self.default_mesh(case)})
        if case.mesh.integration is None:
            rule = (
                "reduced" if case.mesh.quadrature_order(self.default_integration) == 2 else "full"
            )
            case = case.model_copy(
                update={"mesh": case.mesh.model_copy(update={"integration": rule})}
            )
        return case

    def refined(self, case: Any) -> Any:
        """The resolved case on a mesh twice as fine in every direction (``--check-mesh``)."""
        if self.refiner is not None:
            return self.refiner(case)
        m = case.mesh
        update = {
            "elements_length": 2 * m.elements_length,
            "elements_width": 2 * m.elements_width,
            "elements_per_layer": 2 * m.elements_per_layer,
        }
        if m.elements_active_layer is not None:
            update["elements_active_layer"] = 2 * m.elements_active_layer
        return case.model_copy(update={"mesh": m.model_copy(update=update)})

    def mesh_cost(self, case: Any) -> tuple[int, int] | None:
        """(elements, DOFs) of the resolved case's mesh, known before meshing; None when it
        is only known once a mesh file is read."""
        if self.coster is not None:
            return self.coster(case)
        m = case.mesh
        nx, ny, nz = m.elements_length, m.elements_width, self.through_thickness(m)
        if m.order == 27:
            nodes = (2 * nx + 1) * (2 * ny + 1) * (2 * nz + 1)
        else:  # 20-node serendipity: corners plus one node per edge
            nodes = (
                (nx + 1) * (ny + 1) * (nz + 1)
                + nx * (ny + 1) * (nz + 1)
                + (nx + 1) * ny * (nz + 1)
                + (nx + 1) * (ny + 1) * nz
            )
        potential = getattr(getattr(case, "electric", None), "model", "") == "potential"
        return nx * ny * nz, (4 if potential else 3) * nodes

    def describe(self, case: Any) -> str:
        """One line on what a resolved case will solve (the CLI prints it first)."""
        if self.describer is not None:
            return self.describer(case)
        m = case.mesh
        active = f" (active layer {m.elements_active_layer})" if m.elements_active_layer else ""
        return (
            f"{self.name}, mesh {m.elements_length} x {m.elements_width} x "
            f"{m.elements_per_layer}{active} (order {m.order})"
        )


def mode_keys(case: Any) -> set[str]:
    """The step keys a case's ``[modes] count = N`` adds: ``frequency_1_Hz`` ...
    ``frequency_N_Hz``, ``modes_note`` and ``unstable_modes`` (none without [modes];
    solver.modes computes them)."""
    modes = getattr(case, "modes", None)
    if modes is None:
        return set()
    return {f"frequency_{j}_Hz" for j in range(1, modes.count + 1)} | {
        "modes_note",
        "unstable_modes",
    }


AMPLITUDE_UNITS = ("_mm", "_N")
"""Step keys whose last-period amplitude a harmonic drive reports (displacements, forces)."""


def dynamics_keys(case: Any, keys: set[str]) -> set[str]:
    """The step keys a case's ``[dynamics]`` adds to its ``keys``: ``amplitude_KEY`` (under a
    sine drive; on the last step) for every displacement and force key, and with
    ``velocities = true`` ``NAME_v{x,y,z}_mm_per_s`` for every point ``NAME_u{x,y,z}_mm``."""
    import re

    dyn = getattr(case, "dynamics", None)
    if dyn is None:
        return set()
    out = {"time_s"}
    if getattr(getattr(case, "loading", None), "sine", None) is not None:
        out |= {f"amplitude_{k}" for k in keys if k.endswith(AMPLITUDE_UNITS)}
    if dyn.velocities:
        for k in keys:
            m = re.fullmatch(r"(.+)_u([xyz])_mm", k)
            if m:
                out.add(f"{m[1]}_v{m[2]}_mm_per_s")
    return out
