"""A stand-in for ``studies.spec`` / ``studies.store`` / ``studies.table`` with the interface the
service calls (tests only; used while ``studies/`` has not landed on this branch):
``parse_study(dict) -> Study`` (ValueError with ``.errors``), ``expand(study) ->
[ExpandedCase(label, params, case)]``, ``CaseOutcome(label, params, case, hash, result, error)``,
``write_table(outcomes, path)``."""

from __future__ import annotations

import csv
import itertools
import sys
import types
from dataclasses import dataclass
from typing import Any, NamedTuple

from pydantic import BaseModel, ConfigDict

from solver.case import parse_case


class StudyError(ValueError):
    def __init__(self, errors):
        self.errors = errors
        super().__init__("; ".join(f"{e['field']}: {e['message']}" for e in errors))


class Study(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    base: dict[str, Any] = {}
    sweep: dict[str, list[Any]] = {}


class ExpandedCase(NamedTuple):
    label: str
    params: dict[str, Any]
    case: BaseModel


@dataclass
class CaseOutcome:
    label: str
    params: dict[str, Any]
    case: BaseModel
    hash: str
    result: dict[str, Any] | None = None
    error: str | None = None


def parse_study(data):
    try:
        study = Study.model_validate(data)
    except Exception as exc:  # noqa: BLE001
        errors = getattr(exc, "errors", None)
        raise StudyError(
            [{"field": ".".join(map(str, e["loc"])), "message": e["msg"]} for e in errors()]
            if callable(errors)
            else [{"field": "(study)", "message": str(exc)}]
        ) from None
    if any(p.count(".") != 1 for p in study.sweep):
        raise StudyError([{"field": "sweep", "message": "axes are 'section.field'"}])
    return study


def expand(study):
    axes = list(study.sweep.items())
    out = []
    for values in itertools.product(*(v for _, v in axes)):
        data = {k: dict(v) if isinstance(v, dict) else v for k, v in study.base.items()}
        params = {}
        for (path, _), value in zip(axes, values, strict=True):
            section, key = path.split(".")
            if not isinstance(data.get(section, {}), dict):
                raise StudyError([{"field": f"sweep.{path}", "message": "not a table"}])
            data[section] = {**data.get(section, {}), key: value}
            params[path] = value
        label = " ".join(f"{p}={v}" for p, v in params.items()) or "base"
        try:
            out.append(ExpandedCase(label, params, parse_case(data)))
        except ValueError as exc:
            raise StudyError([{"field": f"sweep ({label})", "message": str(exc)}]) from None
    return out


def write_table(outcomes, path):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case", "step", "voltage_V"])
        for o in outcomes:
            for i, s in enumerate((o.result or {}).get("steps", []), start=1):
                w.writerow([o.label, i, s["voltage_V"]])
    return path


def install(monkeypatch) -> None:
    """Put the stand-ins in sys.modules unless the real studies package provides them."""
    try:
        import studies.spec  # noqa: F401
        import studies.store  # noqa: F401
        import studies.table  # noqa: F401
    except ImportError:
        for name, attrs in {
            "studies.spec": {"parse_study": parse_study, "expand": expand},
            "studies.store": {"CaseOutcome": CaseOutcome},
            "studies.table": {"write_table": write_table},
        }.items():
            mod = types.ModuleType(name)
            mod.__dict__.update(attrs)
            monkeypatch.setitem(sys.modules, name, mod)
