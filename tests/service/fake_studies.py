"""A stand-in for ``studies.spec`` / ``studies.table`` with the interface the service calls
(tests only, used while ``studies/`` has not landed on this branch):
``parse_study(dict) -> study`` (ValueError with ``.errors`` on bad input),
``expand(study) -> list[case dict]``, ``table_csv(results) -> str``."""

from __future__ import annotations

import itertools
import sys
import types


def _error(field, message):
    err = ValueError(f"{field}: {message}")
    err.errors = [{"field": field, "message": message}]
    return err


def parse_study(data):
    if not isinstance(data.get("name"), str):
        raise _error("name", "required, a string")
    if not isinstance(data.get("base"), dict):
        raise _error("base", "required, a case table")
    sweep = data.get("sweep", {})
    if not isinstance(sweep, dict) or not all(
        isinstance(k, str) and k.count(".") == 1 and isinstance(v, list) and v
        for k, v in sweep.items()
    ):
        raise _error("sweep", "axes 'section.field' = [values]")
    return types.SimpleNamespace(name=data["name"], base=data["base"], sweep=sweep)


def expand(study):
    axes = list(study.sweep.items())
    cases = []
    for values in itertools.product(*(v for _, v in axes)):
        case = {k: dict(v) if isinstance(v, dict) else v for k, v in study.base.items()}
        for (path, _), value in zip(axes, values, strict=True):
            section, key = path.split(".")
            if not isinstance(case.get(section, {}), dict):
                raise _error(path, f"{section} is not a table")
            case[section] = {**case.get(section, {}), key: value}
        cases.append(case)
    return cases


def table_csv(results):
    return "voltage_V\n" + "".join(f"{s['voltage_V']}\n" for r in results for s in r["steps"])


def install(monkeypatch) -> None:
    """Put the stand-ins in sys.modules unless the real studies package provides them."""
    try:
        import studies.spec  # noqa: F401
        import studies.table  # noqa: F401
    except ImportError:
        spec = types.ModuleType("studies.spec")
        spec.parse_study, spec.expand = parse_study, expand
        table = types.ModuleType("studies.table")
        table.table_csv = table_csv
        monkeypatch.setitem(sys.modules, "studies.spec", spec)
        monkeypatch.setitem(sys.modules, "studies.table", table)
