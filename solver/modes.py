"""Natural frequencies about every reported state of a case (``[modes] count = N``).

The case level of ``solver.fem.modes``: each material's density (``density_kg_m3``, else its
preset's published value, ``PRESET_DENSITY_kg_m3``), the consistent mass of the built problem
and, at each reported step, the step keys ``frequency_1_Hz`` ... ``frequency_N_Hz``
(ascending) and ``modes_note`` ('' for a stable state, else what a zero or negative lowest
frequency means), plus the mode shapes for fields.h5 (docs/dynamics.md).
"""

from __future__ import annotations

import numpy as np
from frde.solver.fem.mass import KG_M3_TO_T_MM3, element_masses
from frde.solver.fem.modes import Modes, ModeSolver
from frde.solver.problems.problem import mode_keys

# --- published densities of the presets, kg/m^3 (sources in docs/dynamics.md)
SILICONE_kg_m3 = 1100.0  # cured addition-cure silicone rubbers: specific gravity 1.07-1.14
COTTON_kg_m3 = 1540.0  # cotton (cellulose) fibre
COTTON_VOLUME_FRACTION = 0.518  # the cotton-silicone composite's, as its permittivity uses
PRESET_DENSITY_kg_m3: dict[str, float] = {
    "silicone": SILICONE_kg_m3,
    "vhb4905": 960.0,  # 3M VHB 4905/4910 acrylic foam tape data: 0.96 g/cm^3
    "vhb4910": 960.0,
    # rule of mixtures by volume: 0.518 * 1540 + 0.482 * 1100 = 1328
    "cotton-silicone": COTTON_VOLUME_FRACTION * COTTON_kg_m3
    + (1.0 - COTTON_VOLUME_FRACTION) * SILICONE_kg_m3,
}


def density_kg_m3(spec) -> float | None:
    """A material spec's density: its ``density_kg_m3``, else its preset's (None: neither)."""
    if spec.density_kg_m3 is not None:
        return float(spec.density_kg_m3)
    return PRESET_DENSITY_kg_m3.get(spec.material)


def check_densities(case) -> None:
    """Raise a ``CaseError`` naming the field when ``[modes]`` or ``[dynamics]`` is asked and
    a material of the case has no density (neither ``density_kg_m3`` nor a preset value)."""
    from frde.solver.case import CaseError
    from frde.solver.problems.registry import problem_of

    asked = [k for k in ("modes", "dynamics") if getattr(case, k, None) is not None]
    if not asked:
        return
    for name, spec in problem_of(case).materials(case).items():
        if density_kg_m3(spec) is None:
            raise CaseError([{
                "field": f"{name}.density_kg_m3",
                "message": f"[{asked[0]}] needs a density (kg/m^3, > 0); preset "
                f"{spec.material!r} has none",
            }])  # fmt: skip


class CaseModes:
    """The modes of one built case at its reported steps."""

    def __init__(self, case, assembler, linear_solver: str | None = None):
        from frde.solver.margins import region_specs

        check_densities(case)
        specs = region_specs(case, assembler.regions)
        rho = {k: density_kg_m3(s) * KG_M3_TO_T_MM3 for k, s in specs.items()}
        self.count = case.modes.count
        self.solver = ModeSolver(
            assembler,
            element_masses(assembler, rho),
            case.modes.count,
            case.modes.shift_Hz,
            linear_solver,
        )
        self.shapes: list[np.ndarray] = []  # per kept step: (count, n_nodes, 3)
        self.seconds = 0.0

    def evaluate(self, report, keep_shapes: bool = True) -> dict:
        """The step keys of one converged report (``keep_shapes``: keep its mode shapes for
        fields.h5, as for a step; not for a limit point)."""
        m: Modes = self.solver.solve(report)
        self.seconds += m.seconds
        if keep_shapes:
            shapes = np.full((self.count, m.shapes.shape[1], 3), np.nan)
            shapes[: len(m.shapes)] = m.shapes
            self.shapes.append(shapes)
        row = {f"frequency_{j + 1}_Hz": float(f) for j, f in enumerate(m.frequencies_Hz)}
        for j in range(len(m.frequencies_Hz), self.count):  # fewer massive unknowns than asked
            row[f"frequency_{j + 1}_Hz"] = None
        return {**row, "modes_note": m.note, "unstable_modes": m.unstable}

    def node_fields(self) -> dict[str, np.ndarray]:
        """fields.h5 node fields: ``mode_J`` (n_steps, n_nodes, 3), normalized shapes."""
        if not self.shapes:
            return {}
        s = np.array(self.shapes)
        return {f"mode_{j + 1}": s[:, j] for j in range(self.count)}


def modes_for(case, setup, assembler) -> CaseModes | None:
    """The modes of a built case (None without ``[modes]``)."""
    if getattr(case, "modes", None) is None:
        return None
    return CaseModes(case, assembler, setup.options.linear_solver)


__all__ = [
    "PRESET_DENSITY_kg_m3",
    "CaseModes",
    "check_densities",
    "density_kg_m3",
    "mode_keys",
    "modes_for",
]
