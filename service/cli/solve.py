"""``frde solve CASE.toml --json OUT.json [--h5 FIELDS.h5] [--png OUT.png [--color F]] [--quiet]
[--check-mesh]``: one case end to end (``--check-mesh``: and again on a refined mesh, with each
output's change)."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

EXIT_FAILED = 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "solve",
        help="solve one case file (TOML or JSON)",
        description="Solve one actuator case. Writes the result JSON (status, steps, provenance) "
        "and optionally the fields (HDF5 + XDMF for ParaView). Exit code 0 for completed and "
        "limit_point runs, 1 for failed, 2 for bad input.",
    )
    p.add_argument("case", type=Path, help="case file (.toml or .json)")
    p.add_argument("--json", type=Path, dest="json_out", help="write the result JSON here")
    p.add_argument("--h5", type=Path, help="write the fields here (HDF5, with an .xdmf sidecar)")
    p.add_argument(
        "--png",
        type=Path,
        help="draw the deformed shape of the last step here (PNG, coloured by |u|)",
    )
    p.add_argument(
        "--color",
        default="displacement",
        metavar="FIELD",
        help="what --png colours by: 'displacement' (|u|, default) or a scalar element field, "
        "e.g. J, fiber_angle_deg (the fibre angle, deg) or a failure margin (breakdown_margin, "
        "tension_margin, stretch_margin, fiber_stretch_margin: red below 1)",
    )
    p.add_argument(
        "--mode",
        type=int,
        metavar="N",
        help="--png draws the N-th mode shape of the last step instead (needs [modes] count >= N)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress or table on the terminal")
    p.add_argument(
        "--check-mesh",
        action="store_true",
        help="solve again on a uniformly refined mesh (twice as fine in every direction) and "
        "report each output's relative change; a warning above 1 %%",
    )
    p.set_defaults(func=run)


def write_json_atomic(path: Path, data: dict) -> None:
    """Write JSON to a temp file beside ``path``, then rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=2)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _progress_printer(quiet: bool):
    t0 = time.perf_counter()

    def show(p: dict) -> None:
        if quiet:
            return
        load = ", ".join(
            f"{k} {p[k]:.6g}"
            for k in ("time_s", "voltage_V", "stretch")  # time_s: time loading
            if isinstance(p.get(k), float)
        )
        print(
            f"  [{100 * p['fraction']:5.1f} %] step {p['step']}: {load}"
            f" ({p['newton_iterations']} Newton iterations, {time.perf_counter() - t0:.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    return show


def _shown(steps: list[dict], key: str) -> bool:
    vals = [s.get(key) for s in steps if s.get(key) is not None]
    return key == "failed_by" or all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in vals
    )


def _cell(v) -> str:
    if isinstance(v, list):
        return f"{','.join(map(str, v)) or '-':>18}"
    return f"{'-':>18}" if v is None else f"{v:>18.6g}"


def _table(result: dict) -> str:
    steps = result["steps"]
    if not steps:
        return "(no converged step)"
    # numbers, and the failed margins; a margin's worst point and region stay in the JSON
    keys = [k for k in steps[0] if k != "newton_iterations" and _shown(steps, k)]
    lines = ["  ".join(f"{k:>18}" for k in keys)]
    for s in steps:
        lines.append("  ".join(_cell(s.get(k)) for k in keys))
    for lp in result.get("limit_points", []):
        vals = ", ".join(f"{k} {v:.6g}" for k, v in lp.items() if isinstance(v, int | float))
        lines.append(f"limit point ({lp.get('kind', '')}): {vals}")
    return "\n".join(lines)


def _picture(
    fields: Path, png: Path, quiet: bool, color: str = "displacement", mode: int | None = None
) -> None:
    from frde.studies.picture import render

    if not Path(fields).is_file():  # no converged step: nothing to draw
        print(f"frde solve: no picture: the solve wrote no fields for {png}", file=sys.stderr)
        return
    try:
        render(fields, png, field=color, mode=mode)
    except ValueError as exc:
        print(f"frde solve: no picture: {exc}", file=sys.stderr)
        return
    if not quiet:
        print(f"picture: {png}", file=sys.stderr)


def _check_mesh(case, result: dict, quiet: bool) -> dict:
    """Solve the refined case and print each output's change (the check's table)."""
    from frde.solver.mesh_check import compare, refined_case
    from frde.solver.run import solve_case

    fine_case = refined_case(case)
    if not quiet:
        print("frde solve --check-mesh: solving again on the refined mesh", file=sys.stderr)
    fine = solve_case(fine_case, progress=_progress_printer(quiet))
    check = compare(result, fine)
    check["dofs"] = {"mesh": result["provenance"]["dofs"], "refined": fine["provenance"]["dofs"]}
    check["refined_status"] = fine["status"]
    print(f"mesh check: {check['dofs']['mesh']} -> {check['dofs']['refined']} DOFs, "
          f"{check['steps_compared']} steps compared", file=sys.stderr)  # fmt: skip
    for k, v in check["outputs"].items():
        print(f"  {k:>22}: {v['coarse']:.6g} -> {v['fine']:.6g}  "
              f"({100 * v['relative_change']:.3g} %)", file=sys.stderr)  # fmt: skip
    for w in check["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    return check


def run(args: argparse.Namespace) -> int:
    # one case's solve has no use for pydantic's plugins (observability hooks), and looking
    # for them reads every installed distribution's entry points (~65 ms CPU here) when the
    # case models are built; $PYDANTIC_DISABLE_PLUGINS set by the caller wins
    os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "__all__")
    from frde.service.paths import writable_file
    from frde.solver.case import load_case
    from frde.solver.problems.registry import problem_of
    from frde.solver.run import resolve_case, solve_case

    case = resolve_case(load_case(args.case))
    # every output is checked (and its folder made) before the solve, never after it
    if args.json_out is not None:
        args.json_out = writable_file(args.json_out, "--json")
    if args.h5 is not None:
        args.h5 = writable_file(args.h5, "--h5")
    png = getattr(args, "png", None)
    if png is not None:
        png = writable_file(png, "--png")
    mode = getattr(args, "mode", None)
    if mode is not None:  # a mode shape to draw: the case must compute it
        count = case.modes.count if getattr(case, "modes", None) is not None else 0
        if png is None or not 1 <= mode <= count:
            raise ValueError(
                f"--mode {mode}: needs --png and a case with [modes] count >= {mode} (has "
                f"{count or 'no [modes]'})"
            )
    if not args.quiet:
        print(f"frde solve {args.case}: {problem_of(case).describe(case)}", file=sys.stderr)
    with contextlib.ExitStack() as stack:
        fields = args.h5
        if png is not None and fields is None:  # the picture needs the fields: a temp file
            fields = Path(stack.enter_context(tempfile.TemporaryDirectory())) / "fields.h5"
        result = solve_case(case, fields_path=fields, progress=_progress_printer(args.quiet))
        if png is not None:
            _picture(fields, png, args.quiet, getattr(args, "color", "displacement"), mode)
    if args.check_mesh:
        result["mesh_check"] = _check_mesh(case, result, args.quiet)
    if args.json_out is not None:
        write_json_atomic(args.json_out, result)
    if not args.quiet:
        print(_table(result))
        prov = result["provenance"]
        print(
            f"status: {result['status']}"
            + (f" ({result['message']})" if result["message"] else "")
            + f"; {prov['dofs']} DOFs, {prov['newton_iterations']} Newton iterations, "
            f"{prov['wall_s']:.1f} s",
            file=sys.stderr,
        )
    return EXIT_FAILED if result["status"] == "failed" else 0
