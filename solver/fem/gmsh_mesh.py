"""Meshing a gmsh ``.geo`` file at run time, second order, cached by content.

``mesh_geo(geo, parameters)`` sets each parameter as gmsh's ``-setnumber NAME VALUE`` does (it
overrides ``NAME = DefineNumber[...]`` in the file), meshes in 3D, raises the order to 2 with
serendipity cells (tet10, hex20, wedge15: what frde integrates) and writes a gmsh 4.1 file into
the cache, named by the SHA-256 of the .geo text, the parameters, the size factor and the gmsh
version. The same inputs are meshed once; the cache folder is ``$FRDE_MESH_CACHE``, else
``~/.cache/frde/meshes``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

FORMAT = 2  # bump when the meshing options below change
_LOCK = threading.Lock()  # gmsh is one global state per process
_DEFINE = re.compile(r"\b([A-Za-z_]\w*)\s*=\s*DefineNumber\s*\[", re.M)
_NAMED = re.compile(r"\b([A-Za-z_]\w*)\s*=\s*DefineNumber\s*\[[^\]]*?Name\s*\"([^\"]+)\"", re.S)


class GeoError(ValueError):
    """The .geo cannot be meshed, or a parameter names no number of it."""


def _keep_sigpipe_ignored() -> None:
    """gmsh's initialize sets SIGPIPE back to its default (terminate) for the whole process,
    behind Python's back, which ignores it: a later write to a closed pipe (a worker pipe, a
    client that hung up) would then kill the process. Ignore it again, from any thread (libc's
    ``signal``, since Python's may only be called from the main thread)."""
    if not hasattr(signal, "SIGPIPE") or signal.getsignal(signal.SIGPIPE) != signal.SIG_IGN:
        return
    import ctypes

    libc = ctypes.CDLL(None)
    libc.signal.restype = ctypes.c_void_p
    libc.signal.argtypes = [ctypes.c_int, ctypes.c_void_p]
    libc.signal(int(signal.SIGPIPE), ctypes.c_void_p(1))  # SIG_IGN


@contextlib.contextmanager
def gmsh_session() -> Iterator:
    """The gmsh module, initialized quietly without signal handlers or config files, for one
    thread at a time (gmsh is one global state per process); finalized on exit."""
    import gmsh

    with _LOCK:
        gmsh.initialize(["-noenv"], readConfigFiles=False, interruptible=False)
        _keep_sigpipe_ignored()
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            yield gmsh
        finally:
            gmsh.finalize()
            _keep_sigpipe_ignored()


def cache_dir() -> Path:
    root = os.environ.get("FRDE_MESH_CACHE") or Path.home() / ".cache" / "frde" / "meshes"
    return Path(root)


def defined_numbers(text: str) -> list[str]:
    """The names a .geo text defines with DefineNumber (the parameters it offers)."""
    return sorted(set(_DEFINE.findall(text)))


def onelab_names(text: str) -> dict[str, str]:
    """Parameter key -> ONELAB name of each ``x = DefineNumber[..., Name "Group/key"]``: the
    key is the variable ``x`` and also the last part of the name (``key``)."""
    out = {}
    for var, name in _NAMED.findall(text):
        out[var] = name
        out.setdefault(name.rsplit("/", 1)[-1], name)
    return out


def check_parameters(geo: Path, parameters: dict[str, float]) -> None:
    """Every parameter must be a number the .geo reads (a typo would be silently ignored)."""
    text = geo.read_text()
    named = onelab_names(text)
    unknown = [
        k for k in parameters if k not in named and not re.search(rf"\b{re.escape(k)}\b", text)
    ]
    if unknown:
        offered = sorted(set(defined_numbers(text)) | set(named))
        raise GeoError(
            f"geometry.parameters.{unknown[0]}: {geo.name} has no number of that name "
            f"(it defines {offered or 'no DefineNumber'})"
        )


def geo_key(geo: Path, parameters: dict[str, float], size_factor: float) -> str:
    import gmsh

    payload = json.dumps(
        {"geo": geo.read_text(), "parameters": {k: float(v) for k, v in sorted(parameters.items())},
         "size_factor": float(size_factor), "gmsh": gmsh.__version__, "format": FORMAT},
        sort_keys=True,
    )  # fmt: skip
    return hashlib.sha256(payload.encode()).hexdigest()


def mesh_geo(geo: str | Path, parameters: dict[str, float] | None = None,
             size_factor: float = 1.0) -> Path:  # fmt: skip
    """The cached second-order mesh (.msh) of ``geo`` with these parameters."""
    geo = Path(geo)
    parameters = dict(parameters or {})
    if not geo.is_file():
        raise GeoError(f"geometry.geo_file: {geo}: no such file")
    try:
        import gmsh
    except ImportError:
        raise GeoError("geometry.geo_file needs the gmsh package: pip install gmsh") from None
    check_parameters(geo, parameters)
    out = cache_dir() / f"{geo_key(geo, parameters, size_factor)}.msh"
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with gmsh_session():
        # DefineNumber[..., Name "Parameters/x"] takes its value from the ONELAB
        # parameter of that name; DefineConstant and plain reads from the parser's number
        onelab = onelab_names(geo.read_text())
        for k, v in parameters.items():
            gmsh.parser.setNumber(k, [float(v)])
            if k in onelab:
                gmsh.onelab.setNumber(onelab[k], [float(v)])
        try:
            gmsh.open(str(geo))
            gmsh.option.setNumber("Mesh.MeshSizeFactor", float(size_factor))
            gmsh.option.setNumber("Mesh.SecondOrderIncomplete", 1)
            gmsh.option.setNumber("Mesh.ElementOrder", 2)
            gmsh.model.mesh.generate(3)
        except Exception as exc:  # noqa: BLE001 - gmsh raises plain Exceptions
            last = gmsh.logger.getLastError() if hasattr(gmsh, "logger") else ""
            raise GeoError(f"{geo.name}: gmsh cannot mesh it: {last or exc}") from None
        if len(gmsh.model.mesh.getElements(3)[0]) == 0:
            raise GeoError(f"{geo.name}: gmsh made no volume elements (is there a Volume?)")
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".msh", dir=out.parent)
        os.close(fd)
        try:
            gmsh.write(tmp)
            os.replace(tmp, out)
        finally:
            Path(tmp).unlink(missing_ok=True)
    return out
