"""Start-up cost of the CLI: ``frde solve`` of a built-in case loads no web, plotting, meshing,
optimiser, HDF5 or data-frame library (each costs 0.1-0.5 s to import), and the PARDISO
handles find MKL without searching the file system."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

HEAVY = (
    "fastapi", "starlette", "uvicorn", "pydantic_settings", "jinja2", "matplotlib", "gmsh",
    "optuna", "meshio", "h5py", "pandas", "dask", "distributed", "pyamg", "scipy.optimize",
    "scipy.linalg", "scipy.sparse", "pypardiso", "frde.solver.problems.mesh_case",
    "frde.solver.fem.gmsh_mesh",
)  # fmt: skip
"""Modules that ``frde solve CASE --json OUT`` of a built-in case must not import (SuperLU,
where PARDISO is missing, needs scipy.sparse.linalg and with it scipy.linalg and
scipy.sparse; with PARDISO, frde calls MKL through ctypes on its own CSR arrays), nor the
mesh problem's modules (the registry imports a problem's module when it is asked for)."""
if importlib.util.find_spec("pypardiso") is None:
    HEAVY = tuple(m for m in HEAVY if m not in ("scipy.linalg", "scipy.sparse", "pypardiso"))

_SOLVE = """
import json, sys
from frde.service.cli import main
code = main(["solve", sys.argv[1], "--json", sys.argv[2], "--quiet"])
heavy = sorted(m for m in json.loads(sys.argv[3]) if m in sys.modules)
print(json.dumps({"code": code, "heavy": heavy}))
"""


def _run(code: str, *args: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True, text=True, env=env, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_solve_of_a_builtin_case_imports_no_heavy_library(tmp_path):
    case = tmp_path / "small.toml"
    case.write_text(
        'problem = "bilayer"\n[loading]\nvoltage_V = 500.0\nincrements = 1\n'
        "[mesh]\nelements_length = 4\nelements_width = 1\nelements_per_layer = 1\n"
    )
    out = _run(_SOLVE, str(case), str(tmp_path / "r.json"), json.dumps(HEAVY))
    assert out["code"] == 0
    assert json.loads((tmp_path / "r.json").read_text())["status"] == "completed"
    assert out["heavy"] == [], f"frde solve imported {out['heavy']}"


def test_the_parser_of_every_command_imports_no_heavy_library():
    code = (
        "import json, sys\nfrom frde.service.cli import build_parser\nbuild_parser()\n"
        "print(json.dumps({'heavy': sorted(m for m in json.loads(sys.argv[1])"
        " if m in sys.modules)}))"
    )
    assert _run(code, json.dumps(HEAVY))["heavy"] == []


_NO_GLOB = """
import glob, json
calls = []
real = glob.glob
glob.glob = lambda *a, **k: calls.append(a) or real(*a, **k)
import numpy as np, scipy.sparse as sp
from frde.solver.fem.linear import make_linear_solver
A = sp.diags([np.full(9, -1.0), np.full(10, 4.0), np.full(9, -1.0)], [-1, 0, 1], format="csr")
x = []
for _ in range(2):  # two handles (a solve's and a mode solver's)
    name, factor = make_linear_solver("pardiso")
    x.append(factor(sp.triu(A, format="csr"))(np.ones(10)))
print(json.dumps({"globs": len(calls), "residual": float(np.abs(A @ x[1] - 1.0).max())}))
"""


def test_pardiso_handles_find_mkl_without_a_file_system_search(monkeypatch):
    pytest.importorskip("pypardiso")
    from importlib import metadata

    try:
        metadata.files("mkl")
    except metadata.PackageNotFoundError:
        pytest.skip("MKL not installed from its wheel: pypardiso searches for it")
    monkeypatch.delenv("PYPARDISO_MKL_RT", raising=False)  # frde finds it, not the caller
    out = _run(_NO_GLOB)
    assert out["globs"] == 0
    assert out["residual"] < 1e-12


def _small_case(tmp_path: Path) -> Path:
    case = tmp_path / "small.toml"
    case.write_text(
        'problem = "bilayer"\n[loading]\nvoltage_V = 500.0\nincrements = 1\n'
        "[mesh]\nelements_length = 4\nelements_width = 1\nelements_per_layer = 1\n"
    )
    return case


def test_the_frde_command_solves_with_its_collector_managed(tmp_path):
    """``python -m frde.service.cli`` (main with the process's own command line: the
    collector off during start-up, everything frozen at the end) solves as before."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "r.json"
    cmd = [sys.executable, "-m", "frde.service.cli", "solve", str(_small_case(tmp_path))]
    run = subprocess.run(
        [*cmd, "--json", str(out), "--quiet"], capture_output=True, text=True, env=env,
        timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads(out.read_text())["status"] == "completed"


def test_main_with_an_argument_list_leaves_the_collector_alone(tmp_path):
    """A caller's ``main([...])`` (tests, scripts) neither disables nor freezes its GC."""
    import gc

    from frde.service.cli import main

    frozen = gc.get_freeze_count()
    case = _small_case(tmp_path)
    assert main(["solve", str(case), "--json", str(tmp_path / "r.json"), "--quiet"]) == 0
    assert gc.isenabled()
    assert gc.get_freeze_count() == frozen
