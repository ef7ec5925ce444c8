"""Issue 27, reproduced: no uploaded file runs code or touches a file, no request stops or hangs
the service, no cross-site request is obeyed, limits are checked before the work.

Every payload is the one the issue gives, with its marker inside the test's own tmp_path; the
tests assert what an attacker would look for: the marker file, the file written or read, the
token in the answer, the service answering ``/healthz`` meanwhile, the next upload's groups."""

from __future__ import annotations

import csv
import io
import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from frde.service.api import create_app
from frde.service.settings import Limits, Settings

from tests.service.ui_client import LOCAL, FormClient, csrf_of

pytest.importorskip("gmsh")

TOKEN = "t0ken-" + "s3cret" * 4
BOX = """SetFactory("OpenCASCADE");
Box(1) = {0, 0, 0, 1, 1, 1};
Mesh.MeshSizeMax = 0.5;
Physical Volume("body") = {1};
"""
# a transfinite block of n x n x n hexahedra (its count set by a parameter)
BLOCK = """n = DefineNumber[2, Name "Parameters/n"];
Point(1) = {0, 0, 0}; Point(2) = {1, 0, 0}; Point(3) = {1, 1, 0}; Point(4) = {0, 1, 0};
Line(1) = {1, 2}; Line(2) = {2, 3}; Line(3) = {3, 4}; Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4}; Plane Surface(1) = {1};
Transfinite Curve{1, 2, 3, 4} = n + 1; Transfinite Surface{1}; Recombine Surface{1};
e[] = Extrude {0, 0, 1} { Surface{1}; Layers{n}; Recombine; };
Physical Volume("body") = {e[1]};
Physical Surface("x0") = {e[5]};
Physical Surface("x1") = {e[3]};
"""
PROBLEM = "application/problem+json"


@pytest.fixture
def settings(tmp_path, monkeypatch):
    monkeypatch.setenv("FRDE_MESH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("FRDE_TOKEN", TOKEN)  # the server's secret, in its environment
    return Settings(data=tmp_path / "data", lease_s=5.0, poll_s=0.05, allow_geo=True)


@pytest.fixture
def make_client(settings):
    clients = []

    def make(**kw):
        c = FormClient(create_app(settings.replace(**kw)))
        c.__enter__()
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.__exit__(None, None, None)


@pytest.fixture
def client(make_client):
    return make_client()


def upload(c, name: str, text: str | bytes, **kw):
    data = text.encode() if isinstance(text, str) else text
    return c.post("/v1/meshes", files={"file": (name, data)}, **kw)


def files_in(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*")}


# -- 1. no code path from an uploaded file to a program or a file ---------------------------
def test_geo_payloads_run_nothing_write_nothing_read_nothing(client, tmp_path, settings):
    marker = tmp_path / "marker"
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET-CONTENT-42")
    written = tmp_path / "written.txt"
    payloads = {
        "system": f'System "touch {marker}";\n',
        "field": f'Field[1] = ExternalProcess;\nField[1].CommandLine = "touch {marker}";\n'
        "Background Field = 1;\n",
        "printf": f'\u00e9Printf("text") > "{written}";\n',
        "save": f'\u00e9Save "{written}";\n',
        "nonblocking": f'\u00e9NonBlockingSystemCall "touch {marker}";\n',
        "include": f'\u00e9Include "{secret}";\n',
        "getenv": 'Physical Volume(StrCat("body|", GetEnv("FRDE_TOKEN"))) = {1};\n',
        "listfromfile": f'x[] = ListFromFile["{secret}"];\n',
    }
    before = files_in(tmp_path / "cache") if (tmp_path / "cache").exists() else set()
    for name, payload in payloads.items():
        for text in (payload + BOX, BOX + payload):
            t0 = time.monotonic()
            r = upload(client, f"{name}.geo", text)
            assert r.status_code == 422, (name, r.text)
            assert time.monotonic() - t0 < 10, name  # refused, not hung
            assert r.headers["content-type"].startswith(PROBLEM)
            assert "line " in r.json()["detail"], r.text  # the line it is on
            assert TOKEN not in r.text and "SECRET-CONTENT" not in r.text
            assert str(tmp_path) not in r.json()["detail"]  # no absolute path in a message
    time.sleep(0.5)  # anything a command started would have had time to run
    assert not marker.exists() and not written.exists()
    assert secret.read_text() == "SECRET-CONTENT-42"
    after = files_in(tmp_path / "cache") if (tmp_path / "cache").exists() else set()
    assert after == before  # nothing was meshed
    assert client.get("/v1/meshes").json()["items"] == []


def test_the_meshing_child_has_a_clean_environment(tmp_path, monkeypatch):
    """The sandbox itself, bypassing the allowlist: the child does not see the server's
    environment (GetEnv of the token is empty there), so a name built from it is harmless."""
    from frde.solver.fem.gmsh_mesh import SandboxLimits, run_child
    from frde.solver.problems.mesh_case import read_actuator_mesh

    monkeypatch.setenv("FRDE_TOKEN", TOKEN)
    work = tmp_path / "work"
    work.mkdir()
    geo = BOX.replace('"body"', 'StrCat("g", GetEnv("FRDE_TOKEN"), GetEnv("HOME"))')
    (work / "model.geo").write_text(geo)
    limits = SandboxLimits()
    job = {"parameters": {}, "onelab": {}, "size_factor": 1.0, **limits.__dict__}
    (work / "job.json").write_text(json.dumps(job))
    run_child(work, limits, "env.geo")
    assert json.loads((work / "result.json").read_text())["ok"]
    regions = sorted(read_actuator_mesh(work / "mesh.msh").mesh.regions)
    assert regions == [f"g{work}"]  # HOME is its own folder; no token


def test_an_exit_or_a_crash_of_the_child_is_that_meshs_error(tmp_path):
    from frde.solver.fem.gmsh_mesh import GeoError, SandboxLimits, run_child

    for text in ("Exit;\n", "General.AbortOnError = 4;\n" + BOX + 'Error("x");\n'):
        work = tmp_path / f"w{len(text)}"
        work.mkdir()
        (work / "model.geo").write_text(text)
        limits = SandboxLimits(wall_s=20.0)
        job = {"parameters": {}, "onelab": {}, "size_factor": 1.0, **limits.__dict__}
        (work / "job.json").write_text(json.dumps(job))
        try:
            run_child(work, limits, "x.geo")
        except GeoError:
            pass  # the child's own death, as that mesh's error
        result = work / "result.json"
        assert not result.exists() or not json.loads(result.read_text())["ok"]
    # and this process is still here to check it


# -- 2, 3. one request cannot stop or hang the server ---------------------------------------
def test_abort_on_error_and_exit_do_not_stop_the_server(client):
    for text in ('General.AbortOnError = 4; Error("x");\n' + BOX, "\u00e9Exit;\n" + BOX):
        r = upload(client, "stop.geo", text)
        assert r.status_code == 422, r.text
    assert client.get("/healthz").json() == {"status": "ok"}
    assert upload(client, "box.geo", BOX).status_code == 201


def test_sleep_and_endless_loops_are_refused_at_once(client):
    for text in ("\u00e9Sleep 40;\n" + BOX, BOX + "For i In {1:1e12} EndFor\n"):
        t0 = time.monotonic()
        r = upload(client, "slow.geo", text)
        assert r.status_code == 422 and time.monotonic() - t0 < 5, r.text


def test_healthz_answers_during_hostile_uploads(make_client):
    """Two uploads that mesh for ever hold the meshing slots until the wall-clock limit kills
    them; 38 more concurrent uploads wait for nobody (429 with Retry-After, or refused by the
    allowlist) and /healthz answers throughout, within half the meshing limit (a server that
    waited for a meshing would answer only after it was killed). Not tighter: the two
    meshing children take both cores of a 2-core machine and the 40 upload threads share the
    test's process with the server (1.19 s seen once in a CI run)."""
    c = make_client(limits=Limits(geo_wall_s=6, geo_cpu_s=6, max_geo_meshing=2))
    heavy = BOX.replace("Mesh.MeshSizeMax = 0.5;", "Mesh.MeshSizeMax = 0.004;")
    stop, worst = threading.Event(), []

    def probe():
        while not stop.is_set():
            t0 = time.monotonic()
            assert c.get("/healthz").status_code == 200
            worst.append(time.monotonic() - t0)
            time.sleep(0.05)

    prober = threading.Thread(target=probe)
    prober.start()
    t0 = time.monotonic()
    try:
        with ThreadPoolExecutor(40) as pool:
            first = [pool.submit(upload, c, "h.geo", heavy + f"// {i}\n") for i in range(2)]
            time.sleep(1.0)  # both are meshing now
            rest = ["\u00e9Sleep 40;\n" + BOX] * 19 + [heavy + f"// {i}\n" for i in range(2, 21)]
            answers = list(pool.map(lambda t: upload(c, "h.geo", t), rest))
            first = [f.result() for f in first]
    finally:
        stop.set()
        prober.join()
    assert time.monotonic() - t0 < 30
    for r in first:  # stopped at the limit, as that mesh's error
        assert r.status_code == 422 and ("longer than 6 s" in r.text or "CPU" in r.text), r.text
    codes = [r.status_code for r in answers]
    assert set(codes) <= {422, 429} and codes.count(429) >= 19, codes
    assert all(r.headers.get("retry-after") for r in answers if r.status_code == 429)
    assert worst and max(worst) < 3.0, max(worst)


# -- 4. no state survives from one upload to the next ---------------------------------------
def test_the_next_upload_has_its_own_groups(client):
    r = upload(client, "inject.geo", 'Error("x"); Physical Volume("INJECTED") = {1};\n')
    assert r.status_code == 422
    r = upload(client, "quote.geo", 'Physical Volume("open = {1};\n')  # unterminated string
    assert r.status_code == 422
    for i in range(2):
        r = upload(client, f"box{i}.geo", BOX + f"// upload {i}\n")
        assert r.status_code == 201, r.text
        assert r.json()["regions"] == ["body"]


def test_each_mesh_is_meshed_by_a_fresh_process(tmp_path, monkeypatch):
    """Bypassing the allowlist: groups a first child defines do not reach the second."""
    from frde.solver.fem.gmsh_mesh import SandboxLimits, mesh_geo, run_child
    from frde.solver.problems.mesh_case import read_actuator_mesh

    monkeypatch.setenv("FRDE_MESH_CACHE", str(tmp_path / "cache"))
    work = tmp_path / "first"
    work.mkdir()
    (work / "model.geo").write_text(BOX + 'Physical Volume("INJECTED") = {1};\n')
    limits = SandboxLimits()
    job = {"parameters": {}, "onelab": {}, "size_factor": 1.0, **limits.__dict__}
    (work / "job.json").write_text(json.dumps(job))
    run_child(work, limits, "first.geo")
    geo = tmp_path / "second.geo"
    geo.write_text(BOX)
    regions = read_actuator_mesh(mesh_geo(geo, {}, sandbox=limits)).mesh.regions
    assert sorted(regions) == ["body"]


# -- 5. cross-site requests are not obeyed --------------------------------------------------
def test_cross_site_forms_and_plain_text_json_are_refused(client, tmp_path):
    marker = tmp_path / "marker"
    evil = f'System "touch {marker}";\n' + BOX
    form = {"file": ("evil.geo", evil.encode(), "text/plain")}
    # a plain HTML form on another site: its Origin (or Referer) is not this server
    elsewhere = "http://attacker.example"
    for header in (
        {"origin": elsewhere},
        {"referer": f"{elsewhere}/page.html"},
        {"origin": "null"},
    ):
        r = client.post("/ui/meshes", files=form, headers=header, follow_redirects=False)
        assert r.status_code == 403, r.text
    # no Origin at all, but no CSRF token either (the form field is what another site lacks)
    r = client.post("/ui/meshes", files=form, headers={"x-csrf-token": "forged"})
    assert r.status_code == 403
    r = client.post("/v1/jobs", content=b'{"problem": "bilayer"}',
                    headers={"content-type": "text/plain"})  # fmt: skip
    assert r.status_code == 415
    assert client.get("/v1/jobs").json()["items"] == []
    assert client.get("/v1/meshes").json()["items"] == [] and not marker.exists()
    # the same requests from this server's own pages are obeyed
    r = client.post("/v1/jobs", json={"problem": "bilayer"}, headers={"origin": LOCAL})
    assert r.status_code == 202, r.text


def test_a_foreign_host_is_refused_token_or_not(make_client):
    for c, auth in ((make_client(), {}),
                    (make_client(token=TOKEN), {"Authorization": f"Bearer {TOKEN}"})):  # fmt: skip
        for path in ("/healthz", "/v1/jobs", "/", "/ui/login"):
            r = c.get(path, headers={"host": "attacker.example:8000", **auth})
            assert r.status_code == 400, (path, r.text)
            assert TOKEN not in r.text
        assert c.get("/v1/jobs", headers={"host": "127.0.0.1:8000", **auth}).status_code == 200
    named = make_client(allowed_hosts=("frde.lab.example",))
    assert named.get("/v1/jobs", headers={"host": "frde.lab.example"}).status_code == 200


def test_dashboard_forms_refuse_a_request_from_another_port(make_client):
    c = make_client(token=TOKEN)
    job = c.post("/v1/jobs", json={"problem": "bilayer"},
                 headers={"Authorization": f"Bearer {TOKEN}"}).json()  # fmt: skip
    r = c.post("/ui/login", data={"token": TOKEN, "csrf": c.csrf()}, follow_redirects=False)
    assert r.status_code == 303
    cookie = r.headers["set-cookie"]
    assert TOKEN not in cookie and "HttpOnly" in cookie and "SameSite=strict" in cookie
    assert "Max-Age=" in cookie  # it expires
    page = c.get(f"/ui/jobs/{job['id']}")
    token = csrf_of(page.text)
    # another port of the same host: the browser sends the cookie (SameSite ignores ports)
    for origin in ("http://localhost:9999", "http://127.0.0.1"):
        r = c.post(f"/ui/jobs/{job['id']}/cancel", data={"csrf": token},
                   headers={"origin": origin}, follow_redirects=False)  # fmt: skip
        assert r.status_code == 403
    # without the page's token (what a page elsewhere cannot read)
    r = c.post(f"/ui/jobs/{job['id']}/cancel", data={"csrf": "guess"}, follow_redirects=False)
    assert r.status_code == 403
    status = c.get(f"/v1/jobs/{job['id']}", headers={"Authorization": f"Bearer {TOKEN}"})
    assert status.json()["status"] == "queued"
    # the page's own form works, and logging out revokes the session on the server
    r = c.post(f"/ui/jobs/{job['id']}/cancel", data={"csrf": token}, headers={"origin": LOCAL},
               follow_redirects=False)  # fmt: skip
    assert r.status_code == 303
    sid = c.cookies["frde_session"]
    c.post("/ui/logout", data={"csrf": token})
    c.cookies.set("frde_session", sid)
    assert c.get("/", follow_redirects=False).status_code == 303


# -- 6. limits that are limits --------------------------------------------------------------
def test_upload_node_and_element_cap(make_client):
    c = make_client(limits=Limits(max_mesh_elements=100))
    r = upload(c, "block.geo", BLOCK.replace("DefineNumber[2", "DefineNumber[6"))  # 216 hexes
    assert r.status_code == 422 and "more than this service accepts" in r.json()["detail"]
    assert upload(c, "block.geo", BLOCK).status_code == 201  # 8 hexes


def _mesh_case(mesh_id: str, **geometry) -> dict:
    return {
        "problem": "mesh",
        "geometry": {"mesh_id": mesh_id, **geometry},
        "regions": {"body": {"material": "silicone"}},
        "boundary": [{"set": "x0", "fix": ["x", "y", "z"]}, {"set": "x1", "force_N": {"z": 1e-6}}],
        "loading": {"increments": 1},
    }


def test_mesh_cases_are_held_to_the_element_and_dof_limits(make_client, settings):
    from frde.service.runner.executor import SOLVER, LocalProcessExecutor, mesh_policy, run_solve
    from frde.service.runner.worker import Worker

    limits = Limits(max_elements=100)
    c = make_client(limits=limits)
    geo_id = upload(c, "block.geo", BLOCK).json()["id"]  # 2^3 = 8 hexahedra as uploaded
    # known at submission: the uploaded mesh refined 3 times is 8 * 8^3 cells
    r = c.post("/v1/jobs", json=_mesh_case(geo_id) | {"mesh": {"refine": 3}})
    assert r.status_code == 422 and "4096 elements" in r.text, r.text
    # known only once meshed with the job's parameters: the job fails, clearly, unsolved
    job_id = c.post("/v1/jobs", json=_mesh_case(geo_id, parameters={"n": 6})).json()["id"]
    store = c.app.state.store
    worker = Worker(store, settings.replace(limits=limits),
                    LocalProcessExecutor(policy=mesh_policy(limits)))  # fmt: skip
    assert worker.run_one()
    result = c.get(f"/v1/jobs/{job_id}/result").json()
    assert result["status"] != "completed"
    assert "216 elements, more than this service's limit of 100" in result["message"], result
    assert str(settings.data) not in result["message"]
    # 4^3 = 64 cells pass, refined once they would be 512: refused before refining
    job = store.get(
        c.post("/v1/jobs", json=_mesh_case(geo_id, parameters={"n": 4}) | {"mesh": {"refine": 1}})
        .json()["id"]
    )  # fmt: skip
    kind, out = run_solve(SOLVER, job.case, None, lambda p: None, lambda: False,
                          policy=mesh_policy(limits))  # fmt: skip
    message = out if kind == "error" else out["message"]  # the worker fails the job with it
    assert kind == "error" or out["status"] != "completed"
    assert "512 elements after mesh.refine = 1, more than this service's limit" in message
    assert c.get("/healthz").json() == {"status": "ok"}


def test_study_size_is_known_before_any_expansion(client):
    axes = {
        "active.fiber_angle_deg": list(range(0, 90, 1)),
        "loading.voltage_V": list(range(100, 5000, 10)),
        "mesh.elements_length": list(range(4, 40)),
    }  # 90 * 490 * 36 = 1,587,600 cases in a body of a few kB
    body = {"name": "huge", "base": {"problem": "bilayer"}, "sweep": axes}
    t0 = time.monotonic()
    r = client.post("/v1/studies", json=body)
    assert r.status_code == 422 and "1587600 cases" in r.json()["detail"], r.text
    assert time.monotonic() - t0 < 1.0


def test_study_size_agrees_with_the_expansion_of_the_shipped_studies():
    from frde.solver.case import read_spec_file
    from frde.studies.spec import SHIPPED_DIR, expand, parse_study, shipped_names, study_size

    for name in shipped_names():
        data = read_spec_file(SHIPPED_DIR / name)
        if "optimize" in data:
            continue
        assert study_size(data) == len(expand(parse_study(data))), name


# -- 7. the small items ---------------------------------------------------------------------
def test_deep_nesting_is_422_not_500(client):
    deep = "[" * 50_000 + "]" * 50_000
    r = client.post("/v1/jobs", content=deep.encode(), headers={"content-type": "application/json"})
    assert r.status_code == 422 and "nests deeper" in r.json()["detail"]
    r = client.post("/v1/studies", json={"name": "x", "base": json.loads("[" * 40 + "]" * 40)})
    assert r.status_code == 422 and "nests deeper" in r.json()["detail"]
    toml = "x = " + "[" * 5000 + "]" * 5000 + "\n"
    for text in (toml, '{"a": ' + "[" * 5000 + "]" * 5000 + "}"):
        r = client.post("/ui/new", data={"text": text})
        assert r.status_code == 422 and "nests deeper" in r.text


def test_formula_cells_are_neutralised_but_numbers_stay_numbers(tmp_path):
    from frde.solver.case import parse_case
    from frde.studies.results import CaseOutcome
    from frde.studies.table import write_table

    case = parse_case({"problem": "bilayer"})
    outcomes = [
        CaseOutcome(
            label=label,
            params={"loading.voltage_V": v},
            case=case,
            hash="h",
            result=None,
            error=None,
        )  # fmt: skip
        for label, v in (
            ('=HYPERLINK("http://x")', -1500.0),
            ("+1+1", 2.0),
            ("@SUM(A1)", 3.0),
            ("\tcmd", 4.0),
            ("-2.5", 5.0),
            ("plain", -0.25),
        )  # fmt: skip
    ]
    path = write_table(outcomes, tmp_path / "table.csv", ["loading.voltage_V"])
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    assert [r["case"] for r in rows] == ["'=HYPERLINK(\"http://x\")", "'+1+1", "'@SUM(A1)",
                                         "'\tcmd", "-2.5", "plain"]  # fmt: skip
    assert [float(r["loading.voltage_V"]) for r in rows] == [-1500.0, 2, 3, 4, 5, -0.25]


def test_healthz_without_a_token_says_only_that_it_is_up(make_client):
    c = make_client(token=TOKEN)
    r = c.get("/healthz")
    assert r.status_code == 200 and r.json() == {"status": "ok"}
    assert c.get("/v1/status").status_code == 401
    full = c.get("/v1/status", headers={"Authorization": f"Bearer {TOKEN}"}).json()
    assert full["store"] is True and "workers" in full


def test_mesh_errors_name_no_server_path(client, settings):
    for name, data in (("junk.msh", b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\nxx"),
                       ("empty.geo", b"Point(1) = {0, 0, 0};\n")):  # fmt: skip
        r = upload(client, name, data)
        assert r.status_code == 422
        detail = r.json()["detail"]
        assert name in detail and str(settings.data) not in detail and "/tmp" not in detail


def test_failed_tokens_and_logins_are_rate_limited(make_client):
    c = make_client(token=TOKEN, limits=Limits(max_auth_failures=10))
    for _ in range(10):
        assert c.get("/v1/jobs", headers={"Authorization": "Bearer guess"}).status_code == 401
    r = c.get("/v1/jobs", headers={"Authorization": f"Bearer {TOKEN}"})  # even the right one
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
    d = make_client(token=TOKEN, limits=Limits(max_auth_failures=3))
    for _ in range(3):
        assert d.post("/ui/login", data={"token": "guess"}).status_code == 401
    r = d.post("/ui/login", data={"token": TOKEN}, follow_redirects=False)
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1


# -- what must keep working -----------------------------------------------------------------
def test_the_examples_geo_files_mesh_through_the_service(client):
    root = Path(__file__).resolve().parents[2] / "examples"
    for geo in sorted(root.glob("*/*.geo")):
        r = upload(client, geo.name, geo.read_bytes())
        assert r.status_code == 201, r.text
        assert r.json()["kind"] == "geo" and r.json()["elements"] > 0


def test_geo_is_off_by_default(make_client, tmp_path):
    c = make_client(allow_geo=False)
    r = upload(c, "box.geo", BOX)
    assert r.status_code == 422 and "FRDE_ALLOW_GEO" in r.json()["detail"]
    assert not (tmp_path / "cache").exists()
    assert Settings.from_env().allow_geo is False


@pytest.mark.slow
def test_the_api_process_never_imports_gmsh(tmp_path):
    """An upload of a .geo and a job on it, in a fresh interpreter: gmsh ran only in children."""
    import subprocess
    import sys

    script = f"""
import sys
from fastapi.testclient import TestClient
from frde.service.api import create_app
from frde.service.settings import Settings
c = TestClient(create_app(Settings(data={str(tmp_path / "d")!r}, allow_geo=True)),
               base_url="http://localhost")
r = c.post("/v1/meshes", files={{"file": ("b.geo", {BLOCK!r}.encode())}})
assert r.status_code == 201, r.text
case = {_mesh_case("MESH_ID", parameters={"n": 3})!r}
case["geometry"]["mesh_id"] = r.json()["id"]
assert c.post("/v1/jobs", json=case).status_code == 202
print("gmsh" in sys.modules)
"""
    root = Path(__file__).resolve().parents[2]
    env = {**__import__("os").environ, "FRDE_MESH_CACHE": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", script], cwd=root, env=env, capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_mesh_files_that_name_other_files_are_refused(client, tmp_path):
    """Not in the issue, found beside it: meshio follows an Abaqus ``*INCLUDE`` and h5py an
    HDF5 external link or external storage, so an upload could read the server's files."""
    import h5py
    import meshio
    import numpy as np

    other = tmp_path / "other.inp"  # a file on the server the upload names
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    meshio.write(other, meshio.Mesh(points, [("tetra", np.array([[0, 1, 2, 3]]))]))
    for line in (f"*INCLUDE, INPUT={other}", f"**\n*include,input={other}"):
        r = upload(client, "inc.inp", f"*HEADING\nx\n{line}\n")
        assert r.status_code == 422 and "*INCLUDE is not accepted" in r.json()["detail"], r.text
    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(12, dtype=np.float64).tobytes())
    med = tmp_path / "ext.med"
    with h5py.File(med, "w") as f:
        f.create_dataset("ENS_MAA/m/NOE/COO", shape=(12,), dtype="f8",
                         external=[(str(secret), 0, 96)])  # fmt: skip
    r = upload(client, "ext.med", med.read_bytes())
    assert r.status_code == 422 and "outside the file" in r.json()["detail"], r.text
    linked = tmp_path / "link.med"
    with h5py.File(linked, "w") as f:
        f["ENS_MAA"] = h5py.ExternalLink(str(tmp_path / "fields.h5"), "/")
    r = upload(client, "link.med", linked.read_bytes())
    assert r.status_code == 422 and "outside the file" in r.json()["detail"], r.text
    assert client.get("/v1/meshes").json()["items"] == []
    # the same mesh in the upload itself is a mesh
    r = upload(client, "plain.inp", other.read_bytes())
    assert r.status_code == 201 and r.json()["elements"] == 1, r.text
