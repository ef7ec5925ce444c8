"""One description of an actuator problem, and the one builder that turns it into the FE
problem: a mesh, its regions (material and nominal field per cell set), its boundary sets,
the supports and loads on them, the outputs (points, reactions) and the load.

A mesh case (``problem = "mesh"``) is read into this description from its file; the built-in
``bilayer`` produces it from its few numbers, so both run through the same ``build``.

Loading: one stage ramps the load factor lam from 0 to 1 over ``increments`` reports: the
nominal field of every region (``field_V_per_mm`` at full load), every prescribed
displacement and every dead force. Outputs per report: the load (``voltage_V`` when there is
a voltage, else ``load_factor``), ``NAME_u{x,y,z}_mm`` of each point (interpolated in the
element holding it) and ``KEY`` = factor x (signed, or magnitude of) the total reaction of a
component on a set; with a report's velocity (dynamics), ``NAME_v{x,y,z}_mm_per_s``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from frde.solver.fem.assembly import MaterialRegion
from frde.solver.fem.boundary import BoundarySet, nodal_weights
from frde.solver.fem.constraints import POTENTIAL, Dirichlet, NodalForces, Tie, constant, ramp
from frde.solver.fem.elements import element_for
from frde.solver.fem.mesh import Mesh
from frde.solver.fem.stage import DeferredStage, NewtonOptions, Report, Stage
from frde.solver.fem.time_loading import TimeLoading
from frde.solver.problems.common import ProblemSetup, charge_C, reaction

AXES = "xyz"


class ActuatorError(ValueError):
    """The description asks for something its mesh does not have (named in the message)."""


@dataclass
class Support:
    """Conditions on one boundary set: components held at 0, prescribed displacements (mm,
    ramped; a value, or one per node of the set) and dead forces (N, the total on the set,
    ramped). Components are 0, 1, 2. In a ``rigid`` component the set moves as one body (one
    shared unknown: a rigid clamp) whose displacement is prescribed, or which carries the
    total force (zero when neither is given). In a ``hold`` component (a stage's support) the
    set carries, as a dead load, the reaction it had at the end of the previous stage (per
    node; for a rigid component, its total)."""

    set: str
    fix: tuple[int, ...] = ()
    displacement_mm: dict[int, float | np.ndarray] = field(default_factory=dict)
    force_N: dict[int, float] = field(default_factory=dict)
    where: str = ""  # for messages, e.g. "boundary[2]"
    rigid: tuple[int, ...] = ()
    hold: tuple[int, ...] = ()


@dataclass
class PointOutput:
    """Report the displacement of the reference point ``at_mm`` as NAME_ux_mm, ... for the
    given components."""

    name: str
    at_mm: tuple[float, float, float]
    components: str = AXES


@dataclass
class ReactionOutput:
    """Report ``factor`` x the total reaction of ``component`` on ``set`` as ``key`` (its
    magnitude when ``magnitude``); ``factor`` undoes a symmetry (2 for a half model)."""

    key: str
    set: str
    component: int
    factor: float = 1.0
    magnitude: bool = False


@dataclass
class Electrode:
    """An electrode of the potential formulation on a boundary set (an outer or an internal
    surface): at the applied voltage (``voltage_V`` None: it ramps with the load) or at a
    fixed potential ``voltage_V`` (0: ground)."""

    set: str
    voltage_V: float | None = None
    where: str = ""

    @property
    def applied(self) -> bool:
        return self.voltage_V is None


@dataclass
class StagePlan:
    """One stage: its own supports (beside the actuator's, which hold throughout) and the
    voltage at its end; values ramp from where the previous stage left them."""

    name: str
    increments: int
    voltage_V: float
    supports: list[Support] = field(default_factory=list)
    time: TimeLoading | None = None  # the stage's ramp in time (viscoelasticity)


@dataclass
class Actuator:
    """Everything the builder needs; ``source`` names the mesh in messages."""

    mesh: Mesh
    sets: dict[str, BoundarySet]
    regions: dict[str, MaterialRegion]
    supports: list[Support]
    points: list[PointOutput]
    reactions: list[ReactionOutput]
    voltage_V: float
    increments: int
    options: NewtonOptions
    quad_order: int | None = None
    provenance: dict = field(default_factory=dict)
    source: str = "the mesh"
    stage_name: str = "load"
    report_voltage: bool = False  # report voltage_V even at 0 V (the built-in bilayer does)
    stages: list[StagePlan] = field(default_factory=list)  # none: one ramp of everything
    derived: Callable[[Report, dict], dict] | None = None
    """A preset's own outputs: the step row from the report and the generic row (load,
    points, reactions) it may use, e.g. a gauge stretch between two node planes."""
    """Regions' ``field_V_per_mm`` are per ``voltage_V`` (their field at that voltage);
    with stages, ``voltage_V`` is that reference and each stage scales it."""
    charge_factor: float = 1.0  # undoes a symmetry for the charge (2 for a half model)
    charge_C: float | None = None  # potential model: drive by this charge, not the voltage
    electrodes: list[Electrode] = field(default_factory=list)
    """The potential formulation's electrodes; empty: the nominal-field model (regions'
    fields)."""
    time: TimeLoading | None = None  # one ramp: its load factor in time (viscoelasticity)

    @property
    def potential(self) -> bool:
        """True under the potential formulation (the case has electrodes)."""
        return bool(self.electrodes)


# --- points ------------------------------------------------------------------------------


def locate(mesh: Mesh, at_mm: np.ndarray, tol: float = 1e-8) -> tuple[int, np.ndarray] | None:
    """(element, shape-function values (nn,)) of the reference point ``at_mm``, or None when
    no element holds it. Candidates by bounding box, then Newton on the element's map."""
    d = np.linalg.norm(mesh.points - at_mm, axis=1)
    node = int(np.argmin(d))
    on_node = d[node] <= 1e-12 * max(float(np.abs(mesh.points).max()), 1.0)
    for cell_type, cells, els in mesh.blocks():
        elem = element_for(cell_type)
        if on_node:  # on a node: its value
            hit = np.argwhere(cells == node)
            if len(hit):
                e, a = hit[0]
                return int(els[e]), np.eye(elem.n_nodes)[a]
            continue
        X = mesh.points[cells]
        lo, hi = X.min(axis=1), X.max(axis=1)
        size = np.linalg.norm(hi - lo, axis=1)
        pad = 1e-6 * size[:, None]
        cand = np.flatnonzero(((at_mm >= lo - pad) & (at_mm <= hi + pad)).all(axis=1))
        start = elem.ref_nodes.mean(axis=0)
        for e in cand:
            xi = start.copy()
            for _ in range(30):
                N, dN = elem.shape(xi[None])
                r = N[0] @ X[e] - at_mm
                if np.linalg.norm(r) <= 1e-13 * max(size[e], 1.0):
                    break
                xi = xi - np.linalg.solve(X[e].T @ dN[0], r)
            N = elem.shape(xi[None])[0][0]
            near = np.linalg.norm(N @ X[e] - at_mm) <= 1e-9 * max(size[e], 1.0)
            if _inside(cell_type, xi, tol) and near:
                return int(els[e]), N
    return None


def _inside(cell_type: str, xi: np.ndarray, tol: float) -> bool:
    x, y, z = xi
    if cell_type.startswith("hexahedron"):
        return bool(np.all(np.abs(xi) <= 1 + tol))
    if cell_type.startswith("tetra"):
        return bool(min(x, y, z, 1 - x - y - z) >= -tol)
    return bool(min(x, y, 1 - x - y) >= -tol and abs(z) <= 1 + tol)


# --- the builder -------------------------------------------------------------------------


def _set(a: Actuator, name: str, where: str) -> BoundarySet:
    if name not in a.sets:
        raise ActuatorError(
            f"{a.source}: {where}: boundary set {name!r} is not in the mesh (it has "
            f"{sorted(a.sets) or 'no surface groups or node sets'})"
        )
    return a.sets[name]


@dataclass
class Conditions:
    """What a list of supports prescribes: Dirichlet conditions, rigid ties, dead forces,
    the reactions to hold ((nodes, component, rigid) from the previous stage), whether any
    prescribed value moves, and the values they end at ((set, component, kind) -> value)."""

    dirichlet: list = field(default_factory=list)
    ties: list = field(default_factory=list)
    forces: list = field(default_factory=list)
    holds: list = field(default_factory=list)
    moving: bool = False
    after: dict = field(default_factory=dict)

    @property
    def fixes_something(self) -> bool:
        return bool(self.dirichlet) or any(t.displacement_mm is not None for t in self.ties)


def _conditions(a: Actuator, supports: list[Support], before: dict, ramped: bool) -> Conditions:
    """The conditions of ``supports``, each ramped from its value in ``before`` ((set,
    component, kind) -> value; 0 if absent) to its own (held at it when not ``ramped``)."""
    out = Conditions()
    for s in supports:
        bs = _set(a, s.set, s.where or f"support on {s.set!r}")
        for c in s.fix:
            out.dirichlet.append(Dirichlet(bs.nodes, c, constant(0.0), f"{s.set} fix {AXES[c]}"))
        for c, v in s.displacement_mm.items():
            v0 = before.get((s.set, c, "u"), 0.0) if ramped else v
            if c in s.rigid:
                out.ties.append(Tie(bs.nodes, c, displacement_mm=ramp(v0, v), name=s.set))
            else:
                out.dirichlet.append(Dirichlet(bs.nodes, c, ramp(v0, v), f"{s.set} u_{AXES[c]}"))
            out.moving |= bool(np.any(v != v0))
            out.after[(s.set, c, "u")] = v
        for c, total in s.force_N.items():
            f0 = before.get((s.set, c, "f"), 0.0) if ramped else total
            if c in s.rigid:
                out.ties.append(Tie(bs.nodes, c, force_N=ramp(f0, total), name=s.set))
            else:
                if bs.faces:
                    nodes, w = nodal_weights(a.mesh.points, bs.faces)
                else:  # a bare node set: equal shares
                    nodes, w = bs.nodes, np.ones(len(bs.nodes))
                share = w / w.sum()
                f = NodalForces(nodes, c, ramp(f0 * share, total * share), f"{s.set} F")
                out.forces.append(f)
            out.moving |= total != f0
            out.after[(s.set, c, "f")] = total
        for c in s.rigid:
            if c not in s.displacement_mm and c not in s.force_N and c not in s.hold:
                out.ties.append(Tie(bs.nodes, c, force_N=constant(0.0), name=s.set))
        out.holds += [(bs.nodes, c, c in s.rigid, s.set) for c in s.hold]
    return out


def _held(holds: list, report: Report) -> tuple[list[Tie], list[NodalForces]]:
    """Dead loads equal to the reactions of ``report`` (the previous stage's end) on the
    held sets: a rigid component's total on its tie, else each node's own reaction."""
    ties, forces = [], []
    n = len(report.u)
    r = report.internal_force[: 3 * n].reshape(n, 3)
    for nodes, c, rigid, name in holds:
        if rigid:
            ties.append(Tie(nodes, c, force_N=constant(float(r[nodes, c].sum())), name=name))
        else:
            forces.append(NodalForces(nodes, c, constant(r[nodes, c].copy()), f"{name} held"))
    return ties, forces


def potential_scale_V(regions: dict[str, MaterialRegion]) -> float:
    """The potential unknown's scale s (V per unit, phi = s psi): sqrt(mu / eps) of the
    stiffest, most permittive materials, so that the potential block of the tangent
    (s^2 eps) is of the order of the mechanical one (mu)."""
    mu = max(r.material.shear_modulus for r in regions.values())
    eps = max(r.material.eps for r in regions.values())
    return float(np.sqrt(mu / eps))


def _electrode_sets(a: Actuator) -> list[tuple[Electrode, np.ndarray]]:
    """The electrodes with their nodes; errors for a missing set, no applied or no fixed
    electrode, and electrodes at different potentials that share nodes."""
    out = [(e, _set(a, e.set, e.where or f"electrode on {e.set!r}").nodes) for e in a.electrodes]
    if not any(e.applied for e, _ in out) or all(e.applied for e, _ in out):
        raise ActuatorError(
            f"{a.source}: the potential model needs an electrode at the applied voltage "
            '(voltage = "applied") and one at a fixed potential (voltage_V, e.g. 0.0 = ground)'
        )
    for i, (e1, n1) in enumerate(out):
        for e2, n2 in out[i + 1 :]:
            if e1.voltage_V != e2.voltage_V and np.intersect1d(n1, n2).size:
                raise ActuatorError(
                    f"{a.source}: electrodes on {e1.set!r} and {e2.set!r} are at different "
                    "potentials but share nodes (a short circuit)"
                )
    return out


def _electrode_conditions(
    a: Actuator, scale: float, v0: float, v1: float, applied: bool = True
) -> list[Dirichlet]:
    """The electrodes' prescribed potentials (scaled by ``scale``): the applied ones ramp
    from v0 to v1 (V) (left out unless ``applied``: charge control), the others hold their
    voltage_V."""
    bcs = []
    for e, nodes in _electrode_sets(a):
        if e.applied and not applied:
            continue
        value = ramp(v0 / scale, v1 / scale) if e.applied else constant(e.voltage_V / scale)
        bcs.append(Dirichlet(nodes, POTENTIAL, value, f"electrode {e.set}"))
    return bcs


def _stages(a: Actuator, scale: float | None, applied: np.ndarray) -> list:
    """The stages of an actuator, one per stage plan; without plans (``a.stages`` empty) one
    ramp of everything is the single plan. The actuator's supports hold in every stage
    (ramped in the first, held after), each stage's own ramp from the previous stage's values.
    A stage that holds a reaction is a DeferredStage, built from the reports so far (it needs
    the previous stage's end). The single ramp reports its load (voltage, charge or load
    factor) and may be driven by a charge; a staged one reports its stage, load factor and
    voltage."""
    single = not a.stages
    plans = a.stages or [StagePlan(a.stage_name, a.increments, a.voltage_V, [], a.time)]
    V, Q = a.voltage_V, a.charge_C
    if Q is not None and (not a.potential or not single):
        raise ActuatorError(f"{a.source}: charge control needs the potential model, one ramp")
    if a.potential:
        electric = V > 0 or Q is not None
    else:
        electric = V > 0 and any(np.any(r.field_V_per_mm != 0) for r in a.regions.values())
    vref = V if V > 0 else 1.0
    stages, before, v_prev = [], {}, 0.0
    for k, plan in enumerate(plans):
        base = _conditions(a, a.supports, before, ramped=k == 0)
        own = _conditions(a, plan.supports, before, ramped=True)
        if not (base.fixes_something or own.fixes_something):
            raise ActuatorError(
                f"{a.source}: no support fixes or prescribes anything: the body is free to move"
                if single
                else f"{a.source}: stage {plan.name!r} fixes or prescribes nothing: the body "
                "is free to move"
            )
        if (own.holds or (single and base.holds)) and k == 0:
            raise ActuatorError(
                f"{a.source}: holding a reaction needs a previous [[stage]]"
                if single
                else f"{a.source}: stage {plan.name!r} holds a reaction, but there is no "
                "previous stage to take it from"
            )
        v0, v1 = v_prev, plan.voltage_V
        bcs = base.dirichlet + own.dirichlet
        ties = base.ties + own.ties
        if scale is not None:
            bcs = bcs + _electrode_conditions(a, scale, v0, v1, applied=Q is None)
        if Q is not None:  # the applied electrodes: one potential unknown, its dual the charge
            f = -1e3 * scale * Q / a.charge_factor
            ties = [*ties, Tie(applied, POTENTIAL, force_N=ramp(0.0, f), name="charge")]
        moving = own.moving or (k == 0 and base.moving)

        def voltage(lam: float, v0=v0, v1=v1) -> float:
            return v0 + lam * (v1 - v0)

        if single:

            def values(lam: float) -> dict:
                if Q is not None:
                    return {"charge_C": lam * Q}
                if V > 0 or a.report_voltage:
                    return {"voltage_V": lam * V}
                return {"load_factor": lam}

            field_scale = (lambda lam: lam) if electric and not a.potential else (lambda lam: 0.0)
            # only the field moves, and it enters squared: predictors extrapolate in lam**2
            even = (electric or a.report_voltage) and not moving
        else:

            def values(lam: float, k=k, voltage=voltage) -> dict:
                return {"stage": k + 1, "load_factor": lam, "voltage_V": voltage(lam)}

            field_scale = (
                (lambda lam: 0.0) if scale is not None else (lambda lam, v=voltage: v(lam) / vref)
            )
            # a stage that only raises the voltage from zero: the response is even in lam
            even = v0 == 0.0 and v1 > 0 and not moving

        def make(reports, plan=plan, bcs=bcs, ties=ties, base=base, own=own, values=values,
                 field_scale=field_scale, even=even) -> Stage:  # fmt: skip
            held, forces = _held(own.holds, reports[-1]) if own.holds else ([], [])
            return Stage(
                name=plan.name, n_reports=plan.increments, dirichlet=bcs, ties=ties + held,
                forces=base.forces + own.forces + forces, field_scale=field_scale,
                values=values, even_in_lam=even, time=plan.time,
            )  # fmt: skip

        stages.append(DeferredStage(plan.name, plan.increments, make) if own.holds else make(None))
        before, v_prev = {**before, **base.after, **own.after}, v1
    return stages


def build(a: Actuator) -> ProblemSetup:
    """The FE problem of an actuator description."""
    mesh = a.mesh
    scale = potential_scale_V(a.regions) if a.potential else None
    applied = np.zeros(0, np.int64)
    if a.potential:
        if any(np.any(r.field_V_per_mm) for r in a.regions.values()):
            raise ActuatorError(
                f"{a.source}: under the potential model the field comes from the electrodes; "
                "regions take no electrode_gap_mm"
            )
        applied = np.unique(np.concatenate([n for e, n in _electrode_sets(a) if e.applied]))
    stages = _stages(a, scale, applied)
    points = []
    for p in a.points:
        hit = locate(mesh, np.asarray(p.at_mm, float))
        if hit is None:
            lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
            raise ActuatorError(
                f"{a.source}: point {p.name!r} at {list(p.at_mm)} mm is outside the mesh "
                f"(its box is {lo.round(6).tolist()} .. {hi.round(6).tolist()} mm)"
            )
        e, N = hit
        points.append((p, mesh.element_nodes(e), N))
    reactions = [(r, _set(a, r.set, f"reaction {r.key!r}").nodes) for r in a.reactions]
    Q = a.charge_C

    def step_values(rep: Report) -> dict:
        out = dict(rep.values)
        if Q is not None:  # charge control: the voltage is an output
            out = {"voltage_V": float(rep.potential_V[applied[0]]), **out}
        for p, nodes, N in points:
            u = N @ rep.u[nodes]
            out.update({f"{p.name}_u{c}_mm": float(u[AXES.index(c)]) for c in p.components})
            if rep.velocity is not None:  # dynamics with velocities: the point's, mm/s
                vel = N @ rep.velocity[nodes]
                out.update({f"{p.name}_v{c}_mm_per_s": float(vel[AXES.index(c)])
                            for c in p.components})  # fmt: skip
        for r, nodes in reactions:
            f = r.factor * reaction(rep, nodes, r.component)
            out[r.key] = abs(f) if r.magnitude else f
        if a.potential:
            q = a.charge_factor * charge_C(rep, applied, scale)
            out["charge_C"] = q
            v = out.get("voltage_V", 0.0)
            out["capacitance_F"] = q / v if v else None
        return a.derived(rep, out) if a.derived is not None else out

    prov = dict(a.provenance)
    if a.potential:
        prov["electric"] = {
            "model": "potential",
            "electrodes": [
                {"set": e.set, "voltage": "applied" if e.applied else e.voltage_V}
                for e in a.electrodes
            ],
            "potential_scale_V": scale,
        }
    return ProblemSetup(
        mesh, a.regions, stages, a.options, step_values, prov, quad_order=a.quad_order,
        potential_scale_V=scale,
    )  # fmt: skip
