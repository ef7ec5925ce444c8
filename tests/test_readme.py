"""Every command the README and the user docs show, run as a user types it.

The fenced ``bash`` and ``toml`` blocks of each document are read in order. A TOML block whose
first line is ``# NAME.toml`` is written to that file; every shell command is then run, as
written, in a fresh empty directory with ``frde`` on the PATH. The only substitutions: the
port of ``localhost:8000`` (each server gets a free one), and the example ids ``6f1c...``
(a job) and ``0a9e...`` (a study) in docs/service.md, which stand for the ids the server
returned. Install lines (``python3 -m venv``, ``. .venv/bin/activate``, ``pip install``) and
``pytest`` (this suite) are left out; a command that is a fragment (a word ``...``) is checked
to be one. Studies that take minutes (``LONG``) are run with ``--list``, which still reads and
validates the study file. A README edit that breaks a command fails here.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = str(Path(sys.executable).parent)
INSTALL = ("python3 -m venv", "python -m venv", ". .venv/bin/activate", "pip install")
# studies that take minutes on two cores: their commands run with --list (parse + validate)
LONG = {
    "paper-fig16-tip-deflection.toml": "18 cases to 4 kV, ~95 s with two workers",
    "fibre-angle-sweep.toml": "40 cases, free and blocked, ~4 min",
    "my-study.toml": "7 cases at 4 kV on default meshes, blocked ones included",
}
JOB_ID, STUDY_ID = "6f1c...", "0a9e..."

pytestmark = pytest.mark.timeout(420)


# --- reading the documents -------------------------------------------------------------------


def fenced_blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every fenced block, in order."""
    return [(m[1], m[2]) for m in re.finditer(r"^```(\w*)[^\n]*\n(.*?)^```", text, re.M | re.S)]


def shell_commands(body: str) -> list[str]:
    """Split a shell block into commands: newlines outside quotes end a command, ``#`` outside
    quotes (at a word start) starts a comment; quoted strings may span lines."""
    commands, cur, quote, i = [], [], None, 0
    while i < len(body):
        c = body[i]
        if quote:
            cur.append(c)
            if c == quote:
                quote = None
        elif c in "'\"":
            quote = c
            cur.append(c)
        elif c == "#" and (not cur or cur[-1].isspace()):
            while i < len(body) and body[i] != "\n":
                i += 1
            continue
        elif c == "\\" and body[i + 1 : i + 2] == "\n":
            i += 2
            cur.append(" ")
            continue
        elif c == "\n":
            commands.append("".join(cur).strip())
            cur = []
        else:
            cur.append(c)
        i += 1
    commands.append("".join(cur).strip())
    return [c for c in commands if c]


def user_commands(doc: str) -> tuple[dict[str, str], list[str]]:
    """The files a document's TOML blocks name, and its shell commands without install steps."""
    files, commands = {}, []
    for lang, body in fenced_blocks((ROOT / doc).read_text()):
        if lang == "toml":
            first = body.splitlines()[0].strip()
            if re.fullmatch(r"#\s*[\w.-]+\.toml", first):
                files[first.lstrip("#").strip()] = body
        elif lang in ("bash", "sh", "shell", "console"):
            for cmd in shell_commands(body):
                parts = [p.strip() for p in cmd.split(" && ")]
                kept = [p for p in parts if not p.startswith(INSTALL) and p != "pytest"]
                if kept:
                    commands.append(" && ".join(kept))
    return files, commands


# --- running them ----------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def env() -> dict[str, str]:
    e = {k: v for k, v in os.environ.items() if not k.startswith("FRDE_")}
    e["PATH"] = BIN + os.pathsep + e.get("PATH", "")
    e["FRDE_POLL_S"] = "0.1"
    return e


@dataclass
class Session:
    """One document's commands in one fresh directory: the current server and the ids seen."""

    cwd: Path
    server: subprocess.Popen | None = None
    server_cmd: str = ""
    first_serve: str = ""  # the document's first plain `frde serve`: the curl lines' server
    port: int = 0
    ids: dict[str, str] = field(default_factory=dict)
    log: list[str] = field(default_factory=list)

    def sh(self, cmd: str, timeout: float = 240) -> subprocess.CompletedProcess:
        self.log.append(cmd)
        return subprocess.run(
            ["bash", "-c", cmd], cwd=self.cwd, env=self.env, capture_output=True, text=True,
            timeout=timeout, stdin=subprocess.DEVNULL,
        )  # fmt: skip

    @property
    def env(self) -> dict[str, str]:
        return env()

    def url(self, path: str = "") -> str:
        return f"http://127.0.0.1:{self.port}{path}"

    def start_server(self, cmd: str) -> None:
        """``frde serve ...``: on a free port (the one substitution), until /healthz answers."""
        self.stop_server()
        self.port = free_port()
        cmd = cmd.rstrip("&").strip()
        self.server_cmd = cmd
        if not self.first_serve and cmd.startswith("frde serve"):
            self.first_serve = cmd
        if "--port" in cmd:
            cmd = re.sub(r"--port\s+\d+", f"--port {self.port}", cmd)
        else:
            cmd += f" --port {self.port}"
        self.log.append(cmd)
        out = open(self.cwd / f".serve-{self.port}.log", "w")
        self.server = subprocess.Popen(
            ["bash", "-c", f"exec {cmd}" if cmd.startswith("frde") else cmd], cwd=self.cwd,
            env=self.env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
        end = time.monotonic() + 60
        while time.monotonic() < end:
            assert self.server.poll() is None, f"{cmd!r} exited: {self.server_log()}"
            try:
                if httpx.get(self.url("/healthz"), timeout=2).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        raise AssertionError(f"{cmd!r} did not come up: {self.server_log()}")

    def server_log(self) -> str:
        return (self.cwd / f".serve-{self.port}.log").read_text()[-3000:]

    def stop_server(self) -> None:
        if self.server is not None and self.server.poll() is None:
            os.killpg(self.server.pid, signal.SIGTERM)
            try:
                self.server.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.server.pid, signal.SIGKILL)
                self.server.wait()
        self.server = None

    def wait_finished(self, path: str, timeout: float = 180) -> dict:
        """Poll a job or study until nothing of it is queued or running."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            body = httpx.get(self.url(path), timeout=10).json()
            if body.get("status") in ("succeeded", "failed", "cancelled"):
                return body
            counts = body.get("counts")
            if counts is not None and not counts.get("queued") and not counts.get("running"):
                return body
            time.sleep(0.2)
        raise AssertionError(f"{path} did not finish: {body}\n{self.server_log()}")

    def curl(self, cmd: str) -> subprocess.CompletedProcess:
        """A curl line on the current server, the example ids replaced by the real ones."""
        if self.server is None or "TOKEN" in self.server_cmd and "Authorization" not in cmd:
            # a later terminal of the doc: the curl lines talk to its plain `frde serve`
            assert self.first_serve, f"no `frde serve` before {cmd!r}"
            self.start_server(self.first_serve)
        cmd = cmd.replace("localhost:8000", f"localhost:{self.port}")
        for example, kind in ((JOB_ID, "jobs"), (STUDY_ID, "studies")):
            if example in cmd:
                assert kind in self.ids, f"{cmd!r} names a {kind[:-1]} before one was made"
                self.wait_finished(f"/v1/{kind}/{self.ids[kind]}")
                cmd = cmd.replace(example, self.ids[kind])
        proc = self.sh(cmd)
        assert proc.returncode == 0, f"{cmd!r}: exit {proc.returncode}: {proc.stderr}"
        out = proc.stdout
        assert "Internal Server Error" not in out and '"status": 5' not in out, f"{cmd!r}: {out}"
        loc = re.search(r"^location:\s*/v1/(jobs|studies)/(\S+)", out, re.I | re.M)
        if loc:
            self.ids[loc[1]] = loc[2]
        else:
            try:
                body = json.loads(out)
            except ValueError:
                body = None
            if isinstance(body, dict) and "id" in body and "/v1/" in cmd and " -d " in cmd:
                self.ids["studies" if "/v1/studies" in cmd else "jobs"] = body["id"]
        return proc

    def run(self, cmd: str) -> subprocess.CompletedProcess | None:
        words = shlex.split(cmd)
        if "..." in words:  # a fragment, shown to be completed by the reader
            return None
        at = words.index("frde") if "frde" in words else -1
        if at >= 0 and words[at + 1 : at + 2] == ["serve"]:  # also `FRDE_TOKEN=... frde serve`
            self.start_server(cmd)
            return None
        if words[0] == "curl":
            return self.curl(cmd)
        if words[:2] == ["frde", "worker"]:
            return self.check_worker(cmd)
        if words[:2] == ["frde", "sweep"] and any(w in LONG for w in words):
            cmd += " --list"
        proc = self.sh(cmd)
        assert proc.returncode == 0, f"{cmd!r}: exit {proc.returncode}\n{proc.stderr[-3000:]}"
        return proc

    def check_worker(self, cmd: str) -> None:
        """``frde worker``: it must start on the store a server made and keep running."""
        self.log.append(cmd)
        proc = subprocess.Popen(
            ["bash", "-c", f"exec {cmd}"], cwd=self.cwd, env=self.env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, start_new_session=True,
        )  # fmt: skip
        try:
            time.sleep(3)
            assert proc.poll() is None, f"{cmd!r} exited: {proc.stdout.read()}"
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(30)


def session(tmp_path: Path, doc: str) -> tuple[Session, list[str]]:
    files, commands = user_commands(doc)
    for name, body in files.items():
        (tmp_path / name).write_text(body)
    return Session(tmp_path), commands


# --- the documents ---------------------------------------------------------------------------


def test_the_command_reader_keeps_quoted_lines_together_and_drops_comments():
    body = "a 'x # y' # c\ncurl -d '{\n \"a\": 1}'\n# only a comment\nb \\\n  c\n"
    assert shell_commands(body) == ["a 'x # y'", "curl -d '{\n \"a\": 1}'", "b    c"]
    files, cmds = user_commands("README.md")
    assert cmds[0] == "frde sweep quickstart.toml --workers 2"  # the quick start, install dropped
    assert "actuator.toml" in files


def test_readme_commands_run_as_written(tmp_path):
    s, commands = session(tmp_path, "README.md")
    try:
        for cmd in commands:
            s.run(cmd)
            if cmd.startswith("frde sweep quickstart.toml"):
                assert (tmp_path / "frde-out/quickstart/table.csv").is_file()
                assert (tmp_path / "frde-out/quickstart/tip-deflection-vs-voltage.png").is_file()
            if cmd.startswith("frde solve actuator.toml"):
                result = json.loads((tmp_path / "result.json").read_text())
                assert result["status"] == "completed"
                assert (tmp_path / "fields.h5").is_file() and (tmp_path / "fields.xdmf").is_file()
        # the README's service example: a server started with no --data, in an empty directory
        assert "jobs" in s.ids, f"the README's curl line made no job: {s.log}"
        job = s.wait_finished(f"/v1/jobs/{s.ids['jobs']}")
        assert job["status"] == "succeeded", (job, s.server_log())
        result = httpx.get(s.url(f"/v1/jobs/{s.ids['jobs']}/result"), timeout=10).json()
        assert result["status"] == "completed" and result["steps"]
        h5 = httpx.get(s.url(f"/v1/jobs/{s.ids['jobs']}/fields.h5"), timeout=10)
        assert h5.status_code == 200 and h5.content[:8] == b"\x89HDF\r\n\x1a\n"
        assert (tmp_path / "frde-data" / "frde.sqlite").is_file()  # the default data dir, here
        assert not list((tmp_path / "frde-data").rglob("frde-data"))  # never re-joined
    finally:
        s.stop_server()


def test_service_doc_commands_run_as_written(tmp_path):
    s, commands = session(tmp_path, "docs/service.md")
    try:
        for cmd in commands:
            s.run(cmd)
        assert {"jobs", "studies"} <= set(s.ids), s.log
        assert (tmp_path / "fields.h5").stat().st_size > 0
        table = (tmp_path / "fields.xdmf").read_text()
        assert "fields.h5" in table
        assert (tmp_path / "runs/frde/frde.sqlite").is_file()  # the relative --data of the doc
    finally:
        s.stop_server()


def test_studies_doc_commands_run_as_written(tmp_path):
    s, commands = session(tmp_path, "docs/studies.md")
    listed = [s.run(c) for c in commands]
    assert (tmp_path / "frde-out/quickstart/table.csv").is_file()
    lists = [p.stdout for p in listed if p is not None and "--list" in p.args[-1]]
    assert len(lists) == 2 and all("fiber_angle_deg=45 tip=free" in out for out in lists), lists
    assert all("no fibres" in out for out in lists)


def test_relative_data_dirs_for_serve_and_worker(tmp_path):
    """``frde serve --workers 0 --data rel`` and ``frde worker --data rel`` from one directory:
    the job runs to succeeded with its fields (the solver child changes directory)."""
    s = Session(tmp_path)
    try:
        s.start_server("frde serve --workers 0 --data rel/data")
        worker = subprocess.Popen(
            ["frde", "worker", "--data", "rel/data"], cwd=tmp_path, env=env(),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        )  # fmt: skip
        try:
            r = httpx.post(s.url("/v1/jobs"), json={"loading": {"voltage_V": 500, "increments": 1},
                           "mesh": {"elements_length": 8, "elements_width": 1,
                                    "elements_per_layer": 1}}, timeout=10)  # fmt: skip
            assert r.status_code == 202, r.text
            job = s.wait_finished(f"/v1/jobs/{r.json()['id']}")
            assert job["status"] == "succeeded", job
            fields = httpx.get(s.url(f"/v1/jobs/{job['id']}/fields.h5"), timeout=10)
            assert fields.status_code == 200
        finally:
            os.killpg(worker.pid, signal.SIGTERM)
            worker.wait(30)
    finally:
        s.stop_server()
