"""Case files: validated pydantic models of one actuator problem (the public contract).

A case is TOML on the command line (``frde solve CASE.toml``) and the same fields as JSON for
``POST /v1/jobs``. Unknown fields and out-of-range values are rejected with a ``CaseError`` whose
message names the field and the allowed range. Every field carries its unit in its name.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

from frde.solver import __version__
from frde.solver.errors import CaseError  # noqa: F401 - raised here, and by callers as case.CaseError
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class FiberAngleTable(_Spec):
    """The fibre angle as a piecewise-linear function of one reference coordinate: ``deg[i]``
    at ``at_mm[i]`` along ``axis``, linear in between, constant beyond the ends."""

    axis: Literal["x", "y", "z"] = "x"
    at_mm: list[float] = Field(..., min_length=2, max_length=200)
    deg: list[float] = Field(..., min_length=2, max_length=200)

    @model_validator(mode="after")
    def _table(self) -> FiberAngleTable:
        import math

        if len(self.at_mm) != len(self.deg):
            raise ValueError(
                f"fiber_angle_table: at_mm ({len(self.at_mm)} values) and deg "
                f"({len(self.deg)} values) must have the same length (>= 2)"
            )
        a = self.at_mm
        if not all(math.isfinite(v) for v in a) or any(a[i + 1] <= a[i] for i in range(len(a) - 1)):
            raise ValueError(f"fiber_angle_table.at_mm (= {a}) must be strictly increasing")
        bad = [v for v in self.deg if not (math.isfinite(v) and 0.0 <= v <= 90.0)]
        if bad:
            raise ValueError(f"fiber_angle_table.deg: {bad[0]} is not in [0, 90]")
        return self


class BranchSpec(_Spec):
    """One Maxwell branch (viscoelasticity): neo-Hookean on the isochoric C with its own
    relaxation time."""

    mu_MPa: float = Field(..., ge=0.0, le=1e3)
    tau_s: float = Field(..., gt=0.0, le=1e12)


class MaterialSpec(_Spec):
    """A preset material; any parameter given here overrides the preset's value."""

    material: Literal["cotton-silicone", "silicone", "vhb4905", "vhb4910"] = "cotton-silicone"
    fiber_angle_deg: float | None = Field(None, ge=0.0, le=90.0)
    c10_MPa: float | None = Field(None, ge=0.0, le=1e3)
    c01_MPa: float | None = Field(None, ge=0.0, le=1e3)
    k1_MPa: float | None = Field(None, ge=0.0, le=1e4)
    k2: float | None = Field(None, gt=0.0, le=100.0)
    eps_r: float | None = Field(None, ge=1.0, le=1e4)
    bulk_modulus_MPa: float | None = Field(None, gt=0.0, le=1e6)
    # viscoelasticity (issue 23): Maxwell branches and an Arruda-Boyce network
    branches: list[BranchSpec] | None = Field(
        None, max_length=20, description="Maxwell branches (absent: the preset's; [] = none)"
    )
    lambda_lock: float | None = Field(
        None, gt=1.0, le=1e3, description="Arruda-Boyce locking stretch of the C10 part"
    )
    branch_update: Literal["exponential", "shutov"] | None = Field(
        None,
        description="the branches' discrete update: exponential (second order, the default) "
        "or shutov (first order, Shutov-Landgraf-Ihlemann)",
    )
    # --- failure limits (solver.margins, docs/failure-margins.md); absent: the preset's
    breakdown_V_per_mm: float | None = Field(
        None, gt=0.0, le=1e7, description="true-field breakdown strength at area stretch 1"
    )
    breakdown_stretch_exponent: float | None = Field(
        None, ge=-10.0, le=10.0, description="n in E_b = breakdown_V_per_mm * lambda_a**n"
    )
    max_stretch: float | None = Field(None, gt=1.0, le=100.0, description="matrix principal")
    fiber_max_stretch: float | None = Field(None, gt=1.0, le=100.0, description="fibre stretch")
    # --- dynamics (solver.modes, docs/dynamics.md); absent: the preset's published density
    density_kg_m3: float | None = Field(
        None, gt=0.0, le=1e5, description="mass density (kg/m^3); presets: solver.modes"
    )

    # --- fibre layout (issue 26): local frames and the angle as a field; the logic is in
    # solver/fiber_layout.py (FiberLayout), these fields only describe it
    fiber_frame: Literal["global", "cylindrical", "mesh"] = Field(
        "global", description="the fibres' reference frame: one global frame, a cylinder's "
        "radial/hoop/axial directions, or per-element directions from the mesh file"
    )  # fmt: skip
    axis_point_mm: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="cylindrical frame: a point of the axis"
    )
    axis_direction: tuple[float, float, float] = Field(
        (0.0, 0.0, 1.0), description="cylindrical frame: the direction of the axis"
    )
    fiber_reference: Literal["hoop", "radial", "axial"] = Field(
        "hoop", description="cylindrical frame: the fibres lie at +-angle from this direction"
    )
    cylinder_plane_normal: Literal["hoop", "radial", "axial"] | None = Field(
        None, description="cylindrical frame: ...in the plane normal to this one (absent: "
        "axial for a hoop or radial reference, radial for an axial one)"
    )  # fmt: skip
    fiber_direction_field: str | None = Field(
        None, min_length=1, description="mesh frame: the mesh file's 3-component cell field "
        "(gmsh element data or meshio cell data) giving each element's reference direction"
    )  # fmt: skip
    fiber_angle_table: FiberAngleTable | None = Field(
        None, description="the angle as a piecewise-linear function of a reference coordinate "
        "(replaces fiber_angle_deg)"
    )  # fmt: skip

    @model_validator(mode="after")
    def _fiber_layout(self) -> MaterialSpec:
        if self.fiber_angle_table is not None and self.fiber_angle_deg is not None:
            raise ValueError("give fiber_angle_deg or fiber_angle_table, not both")
        if (self.fiber_frame == "mesh") != (self.fiber_direction_field is not None):
            raise ValueError('fiber_frame = "mesh" and fiber_direction_field go together')
        if self.fiber_frame == "cylindrical":
            if sum(v * v for v in self.axis_direction) < 1e-24:
                raise ValueError("axis_direction must be nonzero")
            if self.cylinder_plane_normal == self.fiber_reference:
                raise ValueError("cylinder_plane_normal must differ from fiber_reference")
        return self

    @property
    def has_layout(self) -> bool:
        """A local frame or an angle table is given (the bilayer and mesh problems take one)."""
        return self.fiber_frame != "global" or self.fiber_angle_table is not None

    @property
    def fiber_angle_or_table_deg(self) -> float | None:
        """The constant angle, or the table's first value (the law's nominal angle)."""
        if self.fiber_angle_table is not None:
            return self.fiber_angle_table.deg[0]
        return self.fiber_angle_deg

    def fiber_layout(self, where: str, cell_fields=None):
        """The ``solver.fiber_layout.FiberLayout`` of these fibres, or None when they are the
        same everywhere (``cell_fields``: the mesh file's, for the "mesh" frame)."""
        from frde.solver.fiber_layout import layout_of

        return layout_of(self, where, cell_fields)

    def build(self):
        """The FiberDE law this spec describes (raises ValueError on an inconsistent set)."""
        from frde.solver.material import preset

        return preset(
            self.material,
            self.fiber_angle_or_table_deg,
            c10=self.c10_MPa,
            c01=self.c01_MPa,
            k1=self.k1_MPa,
            k2=self.k2,
            eps_r=self.eps_r,
            bulk_modulus=self.bulk_modulus_MPa,
            lambda_lock=self.lambda_lock,
            branch_update=self.branch_update,
            branches=None
            if self.branches is None
            else tuple((b.mu_MPa, b.tau_s) for b in self.branches),
        )


class ActiveMaterialSpec(MaterialSpec):
    material: Literal["cotton-silicone", "silicone", "vhb4905", "vhb4910"] = "cotton-silicone"


class PassiveMaterialSpec(MaterialSpec):
    material: Literal["cotton-silicone", "silicone", "vhb4905", "vhb4910"] = "silicone"


class VHBMaterialSpec(MaterialSpec):
    material: Literal["cotton-silicone", "silicone", "vhb4905", "vhb4910"] = "vhb4905"


class FiberMaterialSpec(MaterialSpec):
    fiber_angle_deg: float | None = Field(30.0, ge=0.0, le=90.0)


class MeshSpec(_Spec):
    """Element counts. ``order`` 2 = 20-node serendipity hexahedra ("hex20"), 27 = triquadratic."""

    elements_length: int = Field(..., ge=1, le=2000)
    elements_width: int = Field(..., ge=1, le=200)
    elements_per_layer: int = Field(..., ge=1, le=50)
    elements_active_layer: int | None = Field(
        None,
        ge=1,
        le=50,
        description="bilayer: elements through the active layer (absent: elements_per_layer)",
    )
    order: Literal[2, 27] = 2
    grading: float = Field(1.0, ge=0.0, le=1.0, description="0 uniform .. 1 cosine along X")
    grading_width: float = Field(
        0.0, ge=0.0, le=1.0, description="0 uniform .. 1 cosine across the width (bilayer)"
    )
    grading_thickness: float = Field(
        0.0, ge=0.0, le=1.0, description="0 uniform .. 1 cosine through each layer (bilayer)"
    )
    integration: Literal["reduced", "full"] | None = Field(
        None,
        description="Gauss rule: 'reduced' 2x2x2 (hex20 only), 'full' 3x3x3; absent: the "
        "problem's default (reduced for a hex20 bilayer, else full)",
    )

    @model_validator(mode="after")
    def _integration_fits_order(self) -> MeshSpec:
        if self.order == 27 and self.integration == "reduced":
            raise ValueError(
                "integration 'reduced' is only for order 2 (hex20): 2x2x2 points leave hex27 "
                "with spurious zero-energy modes; use 'full'"
            )
        return self

    @property
    def active_layer_elements(self) -> int:
        """Elements through a bilayer's active layer."""
        return self.elements_active_layer or self.elements_per_layer

    def quadrature_order(self, default: str = "full") -> int:
        """Gauss points per direction: 2 for reduced hex20, else 3. ``default`` is the
        problem's rule for hex20 when ``integration`` is absent."""
        rule = self.integration or (default if self.order == 2 else "full")
        return 2 if rule == "reduced" else 3


DEFAULT_SINE_PERIODS = 10.0
"""A sine drive's duration in periods when it gives neither ``periods`` nor ``hold_s``."""


class SineWaveform(_Spec):
    """A harmonic load factor lam(t) = offset + amplitude sin(2 pi frequency_Hz t), for
    ``periods`` periods (or ``loading.hold_s`` seconds; neither: DEFAULT_SINE_PERIODS)."""

    kind: Literal["sine"]
    offset: float = Field(0.0, ge=-1e3, le=1e3, description="the mean load factor")
    amplitude: float = Field(..., ge=0.0, le=1e3, description="the load factor's amplitude")
    frequency_Hz: float = Field(..., gt=0.0, le=1e9)
    periods: float | None = Field(
        None,
        gt=0.0,
        le=1e6,
        description="the duration in periods (else loading.hold_s; neither: 10 periods)",
    )

    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_Hz


class TimeFields(_Spec):
    """Time loading (issue 23; viscoelastic materials, dynamics): ``ramp_s`` (linear ramp to
    the full load, 0 = a step) or ``waveform`` ([[t_s, factor], ...], piecewise linear from
    t = 0; or {kind = "sine", ...}), then ``hold_s`` (a sine: its duration, unless it gives
    ``periods``); reports spaced ``report_spacing`` in time. Absent ramp_s and waveform: no
    time (load stepping)."""

    ramp_s: float | None = Field(None, ge=0.0, le=1e7, description="0 = a step")
    hold_s: float = Field(0.0, ge=0.0, le=1e7)
    waveform: SineWaveform | list[tuple[float, float]] | None = Field(
        None, description="[[t_s, factor], ...] (2 to 10000 points) or {kind = 'sine', ...}"
    )
    report_spacing: Literal["linear", "log"] = "linear"

    @model_validator(mode="after")
    def _time_fields(self):
        if self.waveform is not None and self.ramp_s is not None:
            raise ValueError("give loading.ramp_s or loading.waveform, not both")
        if isinstance(self.waveform, SineWaveform):
            if self.waveform.periods is not None and self.hold_s:
                raise ValueError(
                    "a sine loading.waveform lasts loading.waveform.periods or loading.hold_s: "
                    "give one, not both"
                )
        elif self.waveform is not None:
            if not 2 <= len(self.waveform) <= 10000:
                raise ValueError("loading.waveform: give 2 to 10000 [t_s, factor] points")
            t = [p[0] for p in self.waveform]
            if t[0] != 0.0 or any(b <= a for a, b in zip(t, t[1:], strict=False)):
                raise ValueError(
                    "loading.waveform: the times t_s must start at 0 and increase strictly"
                )
            if any(abs(p[1]) > 1e3 for p in self.waveform):
                raise ValueError("loading.waveform: factors must lie in [-1000, 1000]")
        if not self.timed and self.hold_s:
            raise ValueError(
                "loading.hold_s needs time: give loading.ramp_s (0 = a step) or loading.waveform"
            )
        if self.timed and self.report_spacing == "log" and self.duration_s <= 0:
            raise ValueError(
                "loading.report_spacing = 'log' needs a duration (ramp_s + hold_s > 0)"
            )
        return self

    @property
    def timed(self) -> bool:
        return self.ramp_s is not None or self.waveform is not None

    @property
    def sine(self) -> SineWaveform | None:
        """The sine waveform, if the load is one."""
        return self.waveform if isinstance(self.waveform, SineWaveform) else None

    @property
    def duration_s(self) -> float:
        if self.sine is not None:
            periods = self.sine.periods
            if periods is None and not self.hold_s:
                periods = DEFAULT_SINE_PERIODS
            return (periods or 0.0) * self.sine.period_s + self.hold_s
        end = self.waveform[-1][0] if self.waveform is not None else (self.ramp_s or 0.0)
        return end + self.hold_s

    def time_loading(self, n_reports: int, rtol: float | None = None):
        """The ``TimeLoading`` of these fields (None without time)."""
        if not self.timed:
            return None
        from frde.solver.fem.time_loading import TimeLoading

        sine = self.sine
        if sine is not None:
            return TimeLoading.from_fields(
                n_reports, hold_s=self.duration_s, report_spacing=self.report_spacing,
                rtol=rtol, sine=(sine.offset, sine.amplitude, sine.frequency_Hz),
            )  # fmt: skip
        return TimeLoading.from_fields(
            n_reports, self.ramp_s, self.hold_s, self.waveform, self.report_spacing, rtol=rtol
        )


class SolverSpec(_Spec):
    """Nonlinear-solver controls; the defaults suit every shipped problem."""

    rtol: float = Field(1e-8, gt=0.0, le=1e-2)
    utol: float = Field(
        1e-6,
        gt=0.0,
        le=1.0,
        description="converged also needs the next correction <= utol * max |u| (soft modes)",
    )
    max_iterations: int = Field(25, ge=2, le=200)
    min_increment_fraction: float = Field(1e-4, gt=0.0, le=0.5)
    max_substeps: int = Field(2000, ge=1, le=100000)
    continuation: Literal["adaptive", "arc_length"] = Field(
        "adaptive",
        description="load-driven stages: 'adaptive' load stepping (stops at a limit point) or "
        "'arc_length' (the load factor an unknown: traced past limit points)",
    )
    max_steps: int = Field(
        200, ge=1, le=100000, description="arc length: steps per stage before the path stops"
    )
    time_rtol: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        description="time stepping: tolerance of the step control (the "
        "branches' local error relative to the strain and its change in the step); absent: "
        "1e-3 for the exponential branch update, 4e-4 for shutov",
    )
    linear: Literal["auto", "direct", "iterative"] = Field(
        "auto",
        description="the tangent's linear solver: 'direct' (PARDISO or SuperLU), 'iterative' "
        "(multigrid-preconditioned CG, for cases too large to factorize; not with "
        "electric.model = 'potential') or 'auto' (iterative from 300k unknowns up)",
    )
    # --- failure margins (solver.margins)
    stop_at_failure: bool = Field(
        False, description="end the solve at the first step whose failed_by is not empty"
    )
    failure_checks: list[Literal["breakdown", "tension", "stretch", "fiber_stretch"]] | None = (
        Field(
            None,
            description="the margins whose value below 1 enters failed_by (all are reported); "
            "absent: all four for the membranes (film, pure_shear), all but tension otherwise",
        )
    )


class ModesSpec(_Spec):
    """``[modes]``: the lowest natural frequencies about every reported (converged) state."""

    count: int = Field(..., ge=1, le=50, description="frequencies per step (frequency_N_Hz)")
    shift_Hz: float = Field(
        0.0, ge=0.0, le=1e9, description="report the frequencies nearest this one (0: lowest)"
    )


class DynamicsSpec(_Spec):
    """``[dynamics]``: inertia in the stages that run in time (solver.fem.stepping.dynamic,
    docs/dynamics.md): implicit time integration of M a + C v + R(u) = F(t)."""

    scheme: Literal["generalized_alpha", "newmark"] = Field(
        "generalized_alpha",
        description="'generalized_alpha' (Chung-Hulbert, numerical damping rho_inf) or "
        "'newmark' (average acceleration: gamma = 1/2, beta = 1/4, no numerical damping)",
    )
    rho_inf: float = Field(
        0.8, ge=0.0, le=1.0, description="generalized_alpha: spectral radius at dt -> inf"
    )
    alpha_per_s: float = Field(0.0, ge=0.0, le=1e9, description="Rayleigh: C = alpha M + ...")
    beta_s: float = Field(
        0.0, ge=0.0, le=1e3, description="Rayleigh: ... + beta K (K at the stage's start state)"
    )
    time_step_s: float | None = Field(
        None, gt=0.0, le=1e7, description="absent: the lowest period / steps_per_period"
    )
    steps_per_period: int = Field(
        30, ge=8, le=100000,
        description="the default step: this many per period of the lowest mode (at the "
        "stage's start) and of a sine drive",
    )  # fmt: skip
    velocities: bool = Field(False, description="report point velocities NAME_v{x,y,z}_mm_per_s")


MAX_STEP_OF_PERIOD = 1.0 / 8.0
"""[dynamics] time_step_s may be at most this fraction of a sine drive's period."""


class ElectricSpec(_Spec):
    """How the electric field is obtained."""

    model: Literal["nominal_field", "potential"] = Field(
        "nominal_field",
        description="'nominal_field': E0 = voltage / gap in each electroded layer (the "
        "paper's); 'potential': the electric potential solved with the deformation "
        "(Gauss's law, electrodes on boundary sets)",
    )


ChargeDrive = Annotated[
    float | None,
    Field(
        gt=0.0,
        le=1.0,
        description="potential model: drive the case by this charge (C) on the applied "
        "electrode, ramped from 0; loading.voltage_V is then ignored and the voltage is an output",
    ),
]


def check_charge_control(case) -> None:
    """``loading.charge_C`` needs the potential model (it then replaces ``loading.voltage_V``,
    which is ignored: a resolved case carries both, so they cannot be exclusive)."""
    if case.loading.charge_C is not None and case.electric.model != "potential":
        raise ValueError('loading.charge_C needs electric.model = "potential"')


class ElectrodeSpec(_Spec):
    """An electrode on a boundary set (potential model): at the applied voltage or fixed."""

    set: str = Field(..., min_length=1)
    voltage: Literal["applied"] | None = Field(
        None, description="'applied': ramps with loading.voltage_V (or the stage voltage)"
    )
    voltage_V: float | None = Field(None, ge=-1e6, le=1e6, description="a fixed potential")

    @model_validator(mode="after")
    def _one_voltage(self) -> ElectrodeSpec:
        if (self.voltage is None) == (self.voltage_V is None):
            raise ValueError('give one of voltage = "applied" or voltage_V (e.g. 0.0: ground)')
        return self


class BilayerGeometry(_Spec):
    length_mm: float = Field(100.0, gt=0.0, le=10000.0)
    width_mm: float = Field(10.0, gt=0.0, le=10000.0)
    active_thickness_mm: float = Field(0.25, gt=0.0, le=1000.0)
    passive_thickness_mm: float = Field(0.25, gt=0.0, le=1000.0)
    electrode_length_mm: float | None = Field(
        None,
        gt=0.0,
        le=10000.0,
        description="the electrodes cover the active layer from the clamp to this length "
        "(absent: the whole strip), under both electric models",
    )

    @model_validator(mode="after")
    def _electrode_on_the_strip(self) -> BilayerGeometry:
        le = self.electrode_length_mm
        if le is not None and le > self.length_mm:
            raise ValueError(
                f"electrode_length_mm (= {le}) must be in (0, length_mm = {self.length_mm}]"
            )
        return self


class BilayerLoading(TimeFields):
    voltage_V: float = Field(4000.0, ge=0.0, le=1e6)
    increments: int = Field(4, ge=1, le=1000)
    tip: Literal["free", "blocked"] = "free"
    charge_C: ChargeDrive = None


class _ChargeControlled(_Spec):
    """A case with ``electric`` and ``loading.charge_C``: the two checked together."""

    @model_validator(mode="after")
    def _charge(self):
        check_charge_control(self)
        return self


class BilayerCase(_ChargeControlled):
    """Bending actuator: active (electroded) layer on top of a passive layer, clamped at X = 0."""

    HOLDS_HISTORY: ClassVar[bool] = True  # Maxwell branches and time stepping

    problem: Literal["bilayer"] = "bilayer"
    geometry: BilayerGeometry = BilayerGeometry()
    active: ActiveMaterialSpec = ActiveMaterialSpec()
    passive: PassiveMaterialSpec = PassiveMaterialSpec()
    loading: BilayerLoading = BilayerLoading()
    electric: ElectricSpec = ElectricSpec()
    mesh: MeshSpec | None = None
    solver: SolverSpec = SolverSpec()
    modes: ModesSpec | None = None  # natural frequencies (solver.modes)
    dynamics: DynamicsSpec | None = None  # inertia in time (solver.dynamics)


class PureShearGeometry(_Spec):
    width_mm: float = Field(60.0, gt=0.0, le=10000.0)
    height_mm: float = Field(5.0, gt=0.0, le=10000.0)
    thickness_mm: float = Field(0.5, gt=0.0, le=1000.0)


class Prestretch(_Spec):
    horizontal: float = Field(2.0, ge=1.0, le=10.0)
    vertical: float = Field(2.36, ge=1.0, le=10.0)


class PureShearLoading(_Spec):
    voltage_V: float = Field(5000.0, ge=0.0, le=1e6)
    increments: int = Field(5, ge=1, le=1000)


class _SingleLayerCase(_Spec):
    """A one-layer strip modelled as a quarter (half the elements through the thickness)."""

    @model_validator(mode="after")
    def _reduced_needs_elements_through_thickness(self):
        m = self.mesh
        if m is not None and m.elements_active_layer is not None:
            raise ValueError(
                "mesh.elements_active_layer is for the bilayer only; this strip has one layer: "
                "use mesh.elements_per_layer"
            )
        if m is not None and m.integration == "reduced" and m.elements_per_layer < 4:
            raise ValueError(
                "mesh.integration 'reduced' needs mesh.elements_per_layer >= 4 here (the "
                "quarter model keeps half of them, and one hex20 through the thickness with "
                "2x2x2 points has zero-energy modes); use more elements or 'full'"
            )
        return self


class PureShearCase(_SingleLayerCase):
    """VHB strip between two rigid clamps: pre-stretch, dead load, then voltage (paper Sec. 4.2)."""

    problem: Literal["pure_shear"] = "pure_shear"
    geometry: PureShearGeometry = PureShearGeometry()
    material: VHBMaterialSpec = VHBMaterialSpec()
    prestretch: Prestretch = Prestretch()
    loading: PureShearLoading = PureShearLoading()
    mesh: MeshSpec | None = None
    solver: SolverSpec = SolverSpec()
    modes: ModesSpec | None = None  # natural frequencies (solver.modes)


class TensileGeometry(_Spec):
    length_mm: float = Field(60.0, gt=0.0, le=10000.0)
    width_mm: float = Field(10.0, gt=0.0, le=10000.0)
    thickness_mm: float = Field(2.0, gt=0.0, le=1000.0)


class TensileLoading(_Spec):
    stretch: float = Field(1.3, gt=1.0, le=3.0)
    increments: int = Field(6, ge=1, le=1000)


class TensileCase(_SingleLayerCase):
    """Clamped strip of fibre-reinforced silicone pulled along X (paper Sec. 4.1)."""

    problem: Literal["tensile"] = "tensile"
    geometry: TensileGeometry = TensileGeometry()
    material: FiberMaterialSpec = FiberMaterialSpec()
    loading: TensileLoading = TensileLoading()
    mesh: MeshSpec | None = None
    solver: SolverSpec = SolverSpec()
    modes: ModesSpec | None = None  # natural frequencies (solver.modes)


# --- problem = "mesh": any actuator from a mesh file --------------------------------------

Axis = Literal["x", "y", "z"]
Vector3 = tuple[float, float, float]
NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"


class MeshGeometry(_Spec):
    """Where the mesh comes from: a mesh file, or a gmsh .geo meshed at run time (relative
    paths are relative to the case or study file)."""

    mesh_file: str | None = Field(
        None, description="gmsh .msh (2.2/4.1) or any meshio volume mesh with named groups"
    )
    geo_file: str | None = Field(
        None, description="a gmsh .geo, meshed by frde (second order) and cached by content"
    )
    parameters: dict[str, float] = Field(
        {}, description="numbers the .geo reads (DefineNumber), as gmsh -setnumber sets them"
    )
    mesh_size_factor: float = Field(
        1.0, gt=0.0, le=10.0, description=".geo: gmsh's Mesh.MeshSizeFactor (0.5 = finer)"
    )
    mesh_id: str | None = Field(
        None,
        pattern=r"^[0-9a-f]{64}$",
        description="over HTTP: a mesh or .geo uploaded with POST /v1/meshes (its id)",
    )
    mesh_sha256: str | None = Field(
        None, description="filled in by frde: the content hash of the mesh (or .geo) file"
    )

    @model_validator(mode="after")
    def _one_source(self) -> MeshGeometry:
        if self.mesh_file and self.geo_file:
            raise ValueError("give one of geometry.mesh_file, geometry.geo_file, not both")
        if not (self.mesh_file or self.geo_file or self.mesh_id):
            raise ValueError(
                "give geometry.mesh_file or geometry.geo_file (over HTTP: geometry.mesh_id)"
            )
        if self.parameters and self.mesh_file:
            raise ValueError("geometry.parameters are for a geometry.geo_file, not a mesh_file")
        return self


class RegionSpec(MaterialSpec):
    """The material of one volume group, its fibre frame and (nominal-field model) its field."""

    def build(self):
        """The FiberDE law of this region, its fibre frame included."""
        from dataclasses import replace

        return replace(
            super().build(),
            fiber_reference_axis=tuple(map(float, self.fiber_reference_axis)),
            fiber_plane_normal=tuple(map(float, self.fiber_plane_normal)),
        )

    fiber_reference_axis: Vector3 = Field(
        (1.0, 0.0, 0.0), description="the fibres lie at +-angle from this axis"
    )
    fiber_plane_normal: Vector3 = Field(
        (0.0, 0.0, 1.0), description="...in the plane normal to this vector"
    )
    electrode_gap_mm: float | None = Field(
        None, gt=0.0, le=1e4, description="electroded: the field is voltage / gap (V/mm)"
    )
    field_direction: Vector3 = Field((0.0, 0.0, 1.0), description="direction of that field")

    @model_validator(mode="after")
    def _frame(self) -> RegionSpec:
        import numpy as np

        a, n = np.asarray(self.fiber_reference_axis), np.asarray(self.fiber_plane_normal)
        if np.linalg.norm(a) < 1e-12 or np.linalg.norm(n) < 1e-12:
            raise ValueError("fiber_reference_axis and fiber_plane_normal must be nonzero")
        if np.linalg.norm(np.cross(a, n)) < 1e-9 * np.linalg.norm(a) * np.linalg.norm(n):
            raise ValueError("fiber_reference_axis must not be parallel to fiber_plane_normal")
        if np.linalg.norm(self.field_direction) < 1e-12:
            raise ValueError("field_direction must be nonzero")
        return self


class BoundarySpec(_Spec):
    """Conditions on one boundary set: fixed components, prescribed displacements (ramped
    with the load) and dead forces (the total on the set, ramped with the load)."""

    set: str = Field(..., min_length=1)
    fix: list[Axis] = []
    displacement_mm: dict[Axis, float] = {}
    force_N: dict[Axis, float] = {}
    rigid: list[Axis] = Field(
        [],
        description="the set moves as one body in these components (a rigid clamp): its "
        "displacement_mm or force_N (the total) is the clamp's; neither: free, no net force",
    )
    hold: list[Axis] = Field(
        [],
        description="[[stage.boundary]] only: the set carries, as a dead load, the reaction "
        "it had at the end of the previous stage (e.g. a pre-stretch's clamp force)",
    )

    @model_validator(mode="after")
    def _something_and_no_clash(self) -> BoundarySpec:
        if not (self.fix or self.displacement_mm or self.force_N or self.rigid or self.hold):
            raise ValueError("give fix, displacement_mm, force_N, rigid and/or hold")
        both = set(self.fix) & set(self.displacement_mm)
        clash = (set(self.fix) | set(self.displacement_mm)) & set(self.force_N)
        held = set(self.hold) & (set(self.fix) | set(self.displacement_mm) | set(self.force_N))
        if both or clash or held:
            raise ValueError(
                f"component(s) {sorted(both | clash | held)} have more than one condition "
                "(fixed, displaced, loaded or held): give each component one"
            )
        if set(self.rigid) & set(self.fix):
            raise ValueError("a fixed component need not be rigid: give it in one of the two")
        return self


class PointSpec(_Spec):
    """An output point: its displacement is reported as NAME_ux_mm, NAME_uy_mm, NAME_uz_mm."""

    name: str = Field(..., pattern=NAME_PATTERN)
    at_mm: Vector3


class ReactionSpec(_Spec):
    """An output reaction: the signed total reaction force of one component on a set, NAME_N."""

    name: str = Field(..., pattern=NAME_PATTERN)
    set: str = Field(..., min_length=1)
    component: Axis


class MeshLoading(TimeFields):
    voltage_V: float = Field(0.0, ge=0.0, le=1e6, description="0: a mechanical case")
    increments: int = Field(4, ge=1, le=1000)
    charge_C: ChargeDrive = None


class MeshOptions(_Spec):
    """Options of a mesh read from a file (its element counts are the file's)."""

    integration: Literal["reduced", "full"] | None = Field(
        None,
        description="hexahedra: 'reduced' 2x2x2, 'full' 3x3x3 (default); wedge15: 3 x 2 or "
        "3 x 3 (default) points; tetrahedra always take their one rule",
    )
    refine: int = Field(
        0, ge=0, le=3, description="uniform refinements of the mesh (each splits a cell in 8)"
    )


class StageSpec(_Spec):
    """One loading stage of a mesh case: its own conditions (beside the case's [[boundary]],
    which hold in every stage) and the voltage at its end, all ramped from where the previous
    stage left them (a condition of an earlier stage not listed again is released)."""

    name: str = Field(..., pattern=NAME_PATTERN)
    increments: int = Field(4, ge=1, le=1000)
    voltage_V: float = Field(0.0, ge=0.0, le=1e6, description="at the end of the stage")
    boundary: list[BoundarySpec] = []
    duration_s: float | None = Field(
        None, ge=0.0, le=1e7, description="time of the stage's linear ramp (0 = a step)"
    )


class MeshCase(_Spec):
    """Any actuator: a mesh with regions, boundary sets, outputs and a load (one ramp, or
    the stages of ``[[stage]]`` in order)."""

    HOLDS_HISTORY: ClassVar[bool] = True  # Maxwell branches and time stepping

    problem: Literal["mesh"] = "mesh"
    geometry: MeshGeometry
    regions: dict[str, RegionSpec] = Field(..., min_length=1)
    boundary: list[BoundarySpec] = []
    point: list[PointSpec] = []
    reaction: list[ReactionSpec] = []
    loading: MeshLoading = MeshLoading()
    electric: ElectricSpec = ElectricSpec()
    electrode: list[ElectrodeSpec] = []
    stage: list[StageSpec] = []
    mesh: MeshOptions = MeshOptions()
    solver: SolverSpec = SolverSpec()
    modes: ModesSpec | None = None  # natural frequencies (solver.modes)
    dynamics: DynamicsSpec | None = None  # inertia in time (solver.dynamics)

    @model_validator(mode="after")
    def _unique_names(self) -> MeshCase:
        names = [p.name for p in self.point] + [r.name for r in self.reaction]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"output names must be unique: {dup}")
        stages = [s.name for s in self.stage]
        if len(set(stages)) < len(stages):
            raise ValueError(f"stage names must be unique: {stages}")
        if self.stage and self.loading.voltage_V:
            raise ValueError(
                "with [[stage]], give the voltage per stage (stage.voltage_V), not "
                "loading.voltage_V"
            )
        check_charge_control(self)
        if any(b.hold for b in self.boundary):
            raise ValueError(
                "boundary: hold takes the reaction of a previous stage: give it in a "
                "[[stage.boundary]] of a later stage"
            )
        if self.stage and any(b.hold for b in self.stage[0].boundary):
            raise ValueError(
                f"stage {self.stage[0].name!r}: hold takes the reaction of the previous "
                "stage, and the first stage has none"
            )
        if self.stage and self.loading.timed:
            raise ValueError(
                "with [[stage]], give each stage its time (stage.duration_s), not "
                "loading.ramp_s / waveform"
            )
        if self.stage and self.loading.charge_C is not None:
            raise ValueError("loading.charge_C drives one ramp: it does not combine with [[stage]]")
        potential = self.electric.model == "potential"
        if self.electrode and not potential:
            raise ValueError('[[electrode]] needs electric.model = "potential"')
        if potential:
            gaps = sorted(k for k, r in self.regions.items() if r.electrode_gap_mm is not None)
            if gaps:
                raise ValueError(
                    f"regions {gaps}: electrode_gap_mm is for the nominal-field model; under "
                    "electric.model = 'potential' the field comes from the [[electrode]] sets"
                )
            if not any(e.voltage == "applied" for e in self.electrode) or all(
                e.voltage == "applied" for e in self.electrode
            ):
                raise ValueError(
                    'electric.model = "potential" needs [[electrode]] sets: one with voltage '
                    '= "applied" and one with a fixed voltage_V (e.g. 0.0, ground)'
                )
        return self


class FilmGeometry(_Spec):
    thickness_mm: float = Field(0.5, gt=0.0, le=1000.0)


class FilmPrestretch(_Spec):
    biaxial: float = Field(
        1.0, ge=1.0, le=10.0, description="equal-biaxial pre-stretch, then held by a dead load"
    )


class FilmLoading(TimeFields):
    voltage_V: float = Field(10000.0, ge=0.0, le=1e7)
    increments: int = Field(10, ge=1, le=1000)
    charge_C: ChargeDrive = None


class FilmCase(_SingleLayerCase, _ChargeControlled):
    """An equal-biaxial film between compliant electrodes: free, or pre-stretched and held by
    the equal-biaxial dead load of its pre-stretch; a homogeneous patch (pull-in maps)."""

    HOLDS_HISTORY: ClassVar[bool] = True  # Maxwell branches and time stepping

    problem: Literal["film"] = "film"
    geometry: FilmGeometry = FilmGeometry()
    material: VHBMaterialSpec = VHBMaterialSpec()
    prestretch: FilmPrestretch = FilmPrestretch()
    loading: FilmLoading = FilmLoading()
    electric: ElectricSpec = ElectricSpec()
    mesh: MeshSpec | None = None
    solver: SolverSpec = SolverSpec()
    modes: ModesSpec | None = None  # natural frequencies (solver.modes)
    dynamics: DynamicsSpec | None = None  # inertia in time (solver.dynamics)


Case = Annotated[
    BilayerCase | PureShearCase | TensileCase | FilmCase | MeshCase,
    Field(discriminator="problem"),
]
_ADAPTER: TypeAdapter = TypeAdapter(Case)
_PROBLEMS = {
    "bilayer": BilayerCase,
    "pure_shear": PureShearCase,
    "tensile": TensileCase,
    "film": FilmCase,
    "mesh": MeshCase,
}


def _message(err: dict[str, Any]) -> dict[str, str]:
    loc = [str(p) for p in err["loc"]]
    if loc and loc[0] in _PROBLEMS:  # the union tag pydantic puts first
        loc = loc[1:]
    where = ".".join(loc) or "(case)"
    kind = err["type"]
    if kind == "extra_forbidden":
        return {"field": where, "message": "unknown field"}
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        return {"field": "problem", "message": f"must be one of {sorted(_PROBLEMS)}"}
    return {"field": where, "message": err["msg"]}


def parse_case(data: dict[str, Any] | BaseModel) -> Any:
    """Validate a case given as a dict (TOML/JSON); ``problem`` defaults to "bilayer"."""
    if isinstance(data, BaseModel):
        data = data.model_dump()
    if not isinstance(data, dict):
        raise CaseError([{"field": "(case)", "message": "must be a table/object of fields"}])
    data = {"problem": "bilayer", **data}
    try:
        case = _ADAPTER.validate_python(data)
    except ValidationError as exc:
        raise CaseError([_message(e) for e in exc.errors()]) from None
    # material parameters that only make sense together (e.g. fibres on a fibre-less preset)
    specs = [(name, getattr(case, name, None)) for name in ("active", "passive", "material")]
    specs += [(f"regions.{k}", v) for k, v in (getattr(case, "regions", None) or {}).items()]
    for name, spec in specs:
        if spec is not None:
            if name == "material" and spec.has_layout:
                raise CaseError([{"field": name, "message": "fiber_frame and fiber_angle_table "
                                  "are for the bilayer and mesh problems"}])  # fmt: skip
            if name in ("active", "passive") and spec.fiber_frame == "mesh":
                msg = "'mesh' reads per-element directions from a mesh file: a mesh case's"
                raise CaseError([{"field": f"{name}.fiber_frame", "message": msg}])
            try:
                mat = spec.build()
            except ValueError as exc:
                raise CaseError([{"field": name, "message": str(exc)}]) from None
            if mat.has_history and not getattr(type(case), "HOLDS_HISTORY", False):
                raise CaseError([{"field": f"{name}.branches", "message": (
                    f"the {case.problem} problem cannot hold the history of Maxwell branches "
                    f"(material {spec.material!r} has {len(mat.branches)}); give "
                    "branches = [] for the relaxed (long-time) response"
                )}])  # fmt: skip
            if mat.has_history and not _timed(case):
                raise CaseError([{"field": f"{name}.branches", "message": (
                    f"material {spec.material!r} has {len(mat.branches)} Maxwell branches: "
                    "give time, loading.ramp_s (0 = a step) or loading.waveform"
                    + (" or stage.duration_s" if hasattr(case, "stage") else "")
                    + "; or branches = [] for the relaxed (long-time) response"
                )}])  # fmt: skip
    check_dynamics(case)
    electric = getattr(case, "electric", None)
    if case.solver.linear == "iterative" and getattr(electric, "model", "") == "potential":
        msg = (
            "'iterative' does not support electric.model = 'potential' yet (its saddle-point "
            "tangent needs a block preconditioner): use 'direct' or 'auto'"
        )
        raise CaseError([{"field": "solver.linear", "message": msg}])
    return case


def check_dynamics(case) -> None:
    """``[dynamics]`` needs time loading, and a given time step must resolve a sine drive
    (at most ``MAX_STEP_OF_PERIOD`` of its period): a one-line ``CaseError`` naming the
    field (the densities: ``solver.modes.check_densities``)."""
    dyn = getattr(case, "dynamics", None)
    if dyn is None:
        return
    if not _timed(case):
        where = "loading.ramp_s (0 = a step), loading.waveform" + (
            " or stage.duration_s" if hasattr(case, "stage") else ""
        )
        raise CaseError([{"field": "dynamics", "message": f"[dynamics] needs time: give {where}"}])
    sine = getattr(case.loading, "sine", None)
    if sine is not None and dyn.time_step_s is not None:
        limit = MAX_STEP_OF_PERIOD * sine.period_s
        if dyn.time_step_s > limit * (1 + 1e-12):
            raise CaseError([{"field": "dynamics.time_step_s", "message": (
                f"{dyn.time_step_s:g} s does not resolve the drive: at most 1/8 of its period "
                f"(<= {limit:.6g} s at loading.waveform.frequency_Hz = {sine.frequency_Hz:g})"
            )}])  # fmt: skip


def _timed(case) -> bool:
    """True when a case's loading runs in time (ramp_s, waveform or a stage duration_s)."""
    loading = getattr(case, "loading", None)
    if isinstance(loading, TimeFields) and loading.timed:
        return True
    return any(s.duration_s is not None for s in getattr(case, "stage", []) or [])


def read_spec_file(path: Path, error: type[ValueError] = CaseError) -> dict[str, Any]:
    """The table in a TOML file (JSON if it ends in .json); a syntax error raises ``error``
    naming the file (``error`` takes a list of {"field", "message"} dicts)."""
    text = path.read_text()
    try:
        return json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise error([{"field": "(file)", "message": f"{path.name}: {exc}"}]) from None


def load_case(path: str | Path) -> Any:
    """Read and validate a TOML (or .json) case file. A mesh file it names is taken relative
    to the case file's folder (and made absolute)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"case file not found: {path}")
    return parse_case(anchor_paths(read_spec_file(path), path.parent))


def anchor_paths(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """The case (or study base) ``data`` with its relative ``geometry.mesh_file`` or
    ``geo_file`` made absolute against ``folder`` (the folder of the file that names it)."""
    geo = data.get("geometry") if isinstance(data, dict) else None
    for key in ("mesh_file", "geo_file"):
        if isinstance(geo, dict) and isinstance(geo.get(key), str):
            mf = Path(geo[key]).expanduser()
            if not mf.is_absolute():
                geo = {**geo, key: str((folder / mf).absolute())}
                data = {**data, "geometry": geo}
    return data


def case_hash(case: BaseModel, version: str = __version__) -> str:
    """SHA-256 of the fully resolved case (defaults filled in) and the solver version."""
    payload = json.dumps(
        {"case": case.model_dump(mode="json"), "version": version},
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(payload.encode()).hexdigest()
