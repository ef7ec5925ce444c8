"""Run one case end to end: validate, build the problem, solve, report, write fields.

``solve_case`` returns the result JSON of the public contract (docs/output.md)::

    {"status": "completed" | "limit_point" | "failed", "message": str, "case": {...},
     "steps": [{...per reported load level...}], "limit_points": [{...}], "provenance": {...}}

``limit_points`` (arc-length continuation): each limit point of the load passed, with the
step values there and ``kind`` ("maximum" | "minimum"); empty under the adaptive stepping.

A limit point or a failure keeps every converged step.
"""

from __future__ import annotations

import logging
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from frde.solver import __version__
from frde.solver.case import parse_case
from frde.solver.dynamics import dynamics_for
from frde.solver.fem.assembly import Assembler
from frde.solver.fem.solve import solve
from frde.solver.fem.stage import Cancelled, Report
from frde.solver.margins import StopAtFailure, evaluator_for, failure_message
from frde.solver.modes import check_densities, modes_for
from frde.solver.problems.registry import PROBLEMS, problem_of
from frde.solver.result import CaseResult

log = logging.getLogger("frde.run")

__all__ = ["Cancelled", "resolve_case", "solve_case", "PROBLEMS"]


def resolve_case(case: Any):
    """The validated case with every default filled in (the mesh included): hash this one."""
    case = parse_case(case)
    check_densities(case)  # [modes] needs every material's density
    return problem_of(case).resolve(case)


def solve_case(
    case: Any,
    *,
    fields_path: str | Path | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict:
    """Solve one case (a dict or a parsed case model) and return the result dict.

    ``fields_path``: write the HDF5 fields there (with an .xdmf sidecar), temp-then-rename.
    ``progress``: called with {"fraction", "step", "newton_iterations", load values} per step.
    ``should_stop``: polled between Newton iterations; True raises ``Cancelled``.
    """
    t0 = time.perf_counter()
    case = resolve_case(case)
    setup = problem_of(case).build(case)
    assembler = setup.assembler()
    total_reports = sum(s.n_reports for s in setup.stages)
    steps: list[dict] = []
    kept: list[tuple[Report, dict]] = []
    n_done = 0
    margins = evaluator_for(case, setup, assembler)
    element_margins: list[dict] = []  # per kept step: NAME_margin -> (n_elements,)
    modes = modes_for(case, setup, assembler)  # [modes]: frequencies and shapes per step
    dynamics = dynamics_for(case, setup, assembler)  # [dynamics]: inertia in the timed stages

    def on_report(rep: Report) -> None:
        nonlocal n_done
        n_done += 1
        if rep.history is None and assembler.has_history:  # the history of this state
            rep.history = assembler.history_snapshot()
        row = setup.step_values(rep)
        if row is None:
            return
        if margins is not None:
            m = margins.evaluate(rep.state if rep.state is not None else rep.u, rep.field_scale)
            row = {**row, **m.values}
            element_margins.append(m.elements)
        if modes is not None:
            row = {**row, **modes.evaluate(rep)}
        row = {**row, "newton_iterations": rep.newton_iterations}
        if "time_s" in rep.values:  # time loading: every step says when
            row = {"time_s": rep.values["time_s"], **row}
        steps.append(row)
        kept.append((rep, row))
        if progress is not None:
            progress(
                {"fraction": min(1.0, n_done / max(total_reports, 1)), "step": len(steps), **row}
            )
        if case.solver.stop_at_failure and row.get("failed_by"):
            raise StopAtFailure(failure_message(row))

    status, message = "completed", ""
    timings: dict = {}
    work: dict = {}  # tangent/residual assemblies and factorizations
    history: list[dict] = []
    lin = ""
    limit_points: list[dict] = []  # arc length: each limit point passed, with its step values
    try:
        on_step = dynamics.on_step if dynamics is not None else None
        res = solve(assembler, setup.stages, setup.options, on_report, should_stop, on_step)
        status, message, history, lin, timings, work = (
            res.status,
            res.message,
            res.history,
            res.linear_solver,
            res.timings,
            res.counts,
        )
        for rep in res.limit_points:
            row = setup.step_values(rep)
            if row is not None:
                if "time_s" in rep.values:
                    row = {"time_s": rep.values["time_s"], **row}
                if margins is not None:  # the margins at the peak, as at a step
                    state = rep.state if rep.state is not None else rep.u
                    row = {**row, **margins.evaluate(state, rep.field_scale).values}
                if modes is not None:  # the frequencies there: the lowest one near zero
                    row = {**row, **modes.evaluate(rep, keep_shapes=False)}
                limit_points.append({**row, "kind": rep.values.get("limit_kind", "")})
    except Cancelled:
        raise
    except StopAtFailure as exc:  # [solver] stop_at_failure: the steps so far are kept
        status, message = "failed", str(exc)
    except Exception as exc:  # a bug or an unforeseen numerical failure: keep what converged
        log.error("solve failed: %s", traceback.format_exc())
        status, message = "failed", f"{type(exc).__name__}: {exc}"
    if status == "completed" and not steps:
        status, message = "failed", "no step converged"
    if dynamics is not None and steps:  # a sine drive: the last full period's amplitudes
        steps[-1].update(dynamics.amplitudes(status == "completed"))

    wall = time.perf_counter() - t0
    prov = {
        "version": __version__,
        "problem": case.problem,
        "mesh": {
            **setup.provenance.get("mesh", {}),
            "cell_type": setup.mesh.type_label,
            "nodes": setup.mesh.n_nodes,
            "elements": setup.mesh.n_elements,
            "gauss_points_per_element": assembler.gauss_points_per_element,
        },
        "dofs": assembler.ndof,
        "wall_s": round(wall, 3),
        "newton_iterations": len([h for h in history if h["iteration"] > 0]),
        "linear_solver": lin,
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
        "work": work,
        **{k: v for k, v in setup.provenance.items() if k != "mesh"},
    }
    if modes is not None:  # the eigen solves' share of wall_s
        prov["timings_s"]["modes_s"] = round(modes.seconds, 3)
    if dynamics is not None:  # per dynamic stage: the time step taken, steps, failures
        prov["dynamics"] = dynamics.provenance()
    result = CaseResult(
        status=status,
        message=message,
        case=case.model_dump(mode="json"),
        steps=steps,
        limit_points=limit_points,
        provenance=prov,
    ).to_json()
    if fields_path is not None:
        nodal = modes.node_fields() if modes is not None else {}
        _write_fields(Path(fields_path), assembler, kept, history, result, element_margins, nodal)
    return result


def _write_fields(
    path: Path, assembler: Assembler, kept, history, result, element_margins=(), mode_shapes=None
) -> None:
    from frde.solver.fem.io import write_results

    mesh = assembler.mesh
    n = len(kept)
    per_step = [
        assembler.element_averages(
            rep.state if rep.state is not None else rep.u, rep.field_scale, history=rep.history
        )
        for rep, _row in kept
    ]
    names = ["J", "cauchy_MPa", "nominal_field_V_per_mm", "nominal_displacement_C_per_mm2"]
    fields = {k: np.array([p[k] for p in per_step]) for k in names}
    if per_step and "viscous_stretch" in per_step[0]:  # viscoelastic: per branch
        fields["viscous_stretch"] = np.array([p["viscous_stretch"] for p in per_step])
    if not assembler.potential and not any(rep.field_scale for rep, _ in kept):
        for k in names[2:]:  # a mechanical case: no electric fields
            del fields[k]
    for k in element_margins[0] if element_margins else ():  # min over each element's points
        fields[k] = np.array([m[k] for m in element_margins])
    angle = per_step[0]["fiber_angle_deg"] if per_step else None
    if angle is not None and np.isfinite(angle).any():  # fibres somewhere: their angle field
        fields["fiber_angle_deg"] = np.array([p["fiber_angle_deg"] for p in per_step])
    nodal = dict(mode_shapes or {})  # [modes]: mode_J (n_steps, n_nodes, 3), max |u| = 1
    if assembler.potential:
        nodal["potential_V"] = np.array([rep.potential_V for rep, _ in kept])
    if kept and all(rep.velocity is not None for rep, _ in kept):  # [dynamics] velocities
        nodal["velocity_mm_per_s"] = np.array([rep.velocity for rep, _ in kept])
    keys = sorted({k for _, row in kept for k, v in row.items() if isinstance(v, int | float)})
    step_values = {k: np.array([_number(row.get(k)) for _, row in kept]) for k in keys}
    step_values["load_factor"] = np.array([rep.lam for rep, _ in kept])
    write_results(
        path,
        mesh,
        displacement_mm=np.array([rep.u for rep, _ in kept]).reshape(n, mesh.n_nodes, 3),
        step_values=step_values,
        element_fields=fields,
        node_fields=nodal,
        attrs={
            "case": result["case"],
            "provenance": result["provenance"],
            "status": result["status"],
        },
        newton_history=history,
        xdmf_time=xdmf_time(step_values),
    )


def _number(v) -> float:
    """A step value as a float (nan when absent or not a number, e.g. a margin's None)."""
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else np.nan


# the step value a viewer's time slider shows, in this order of preference: the load itself
XDMF_TIME_KEYS = ("time_s", "voltage_V", "stretch", "load_factor")


def xdmf_time(step_values: dict[str, np.ndarray]) -> str | None:
    """The first of ``XDMF_TIME_KEYS`` that rises strictly over the reported steps (a time
    axis must), else None (the step index)."""
    for key in XDMF_TIME_KEYS:
        v = step_values.get(key)
        if v is not None and len(v) and np.all(np.isfinite(v)) and np.all(np.diff(v) > 0):
            return key
    return None
