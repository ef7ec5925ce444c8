"""table.csv and the plots, from hand-made result dicts (test data, see handmade_results.py)."""

import csv
import sys
import types

import numpy as np
import pytest
from frde.studies.plots import angle_label, write_plots
from frde.studies.results import CaseOutcome
from frde.studies.table import write_table
from handmade_results import bilayer_steps, handmade_outcome

PATHS = ["active.fiber_angle_deg", "loading.tip"]


def bilayer_outcomes(tip, angles=(0.0, 45.0, 90.0), n=4):
    out = []
    for a in angles:
        active = {} if a is None else {"fiber_angle_deg": a}
        case = {"active": active, "loading": {"voltage_V": 1000.0 * n, "increments": n, "tip": tip}}
        label = "no fibres" if a is None else f"fiber_angle_deg={a:g} tip={tip}"
        params = {"active.fiber_angle_deg": a, "loading.tip": tip}
        out.append(
            handmade_outcome(label, case, bilayer_steps(n, tip, 1 + (a or 0) / 90), params=params)
        )
    return out


def read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_one_row_per_case_and_step_and_one_for_a_case_without_steps(tmp_path):
    outcomes = bilayer_outcomes("free", n=4) + bilayer_outcomes("blocked", (None,), n=2)
    failed = handmade_outcome(
        "failed one",
        {"active": {"fiber_angle_deg": 30.0}},
        [],
        status="failed",
        message="Newton did not converge",
        params={"active.fiber_angle_deg": 30.0, "loading.tip": "free"},
    )
    crashed = CaseOutcome(
        "crashed",
        {"active.fiber_angle_deg": 15.0, "loading.tip": "free"},
        failed.case,
        "h",
        None,
        error="BrokenProcessPool: worker died",
    )
    path = write_table([*outcomes, failed, crashed], tmp_path / "table.csv", PATHS)
    rows = read(path)
    assert len(rows) == 3 * 4 + 2 + 1 + 1
    header = list(rows[0])
    assert header[:7] == ["case", "case_hash", "problem", *PATHS, "status", "message"]
    assert header[7:] == [
        "step",
        "voltage_V",
        "tip_ux_mm",
        "tip_uz_mm",
        "newton_iterations",
        "blocking_force_N",
    ]
    first = rows[0]
    assert first["active.fiber_angle_deg"] == "0.0" and first["step"] == "1"
    assert float(first["voltage_V"]) == 1000.0 and first["blocking_force_N"] == ""
    blocked = [r for r in rows if r["loading.tip"] == "blocked"]
    assert [r["active.fiber_angle_deg"] for r in blocked] == ["", ""]  # no fibres: empty
    assert blocked[1]["tip_uz_mm"] == "" and float(blocked[1]["blocking_force_N"]) == 8e-5
    assert rows[-2]["status"] == "failed" and rows[-2]["step"] == ""
    assert rows[-2]["message"] == "Newton did not converge"
    assert rows[-1]["status"] == "error" and "worker died" in rows[-1]["message"]
    assert {r["case_hash"] for r in rows[:12]} == {o.hash for o in outcomes[:3]}
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def is_png(path):
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_bilayer_plots_per_angle_and_against_angle(tmp_path):
    free = bilayer_outcomes("free", (None, 0.0, 15.0, 30.0, 90.0))
    blocked = bilayer_outcomes("blocked", (None, 0.0, 45.0, 90.0))
    files = write_plots(free + blocked, tmp_path, "t")
    names = sorted(p.name for p in files)
    assert names == [
        "blocking-force-vs-angle.png",
        "blocking-force-vs-voltage.png",
        "tip-deflection-vs-angle.png",
        "tip-deflection-vs-voltage.png",
    ]
    assert all(is_png(p) for p in files)


def test_few_angles_give_no_against_angle_plot_and_no_results_no_plots(tmp_path):
    files = write_plots(bilayer_outcomes("free", (None, 90.0)), tmp_path / "a")
    assert [p.name for p in files] == ["tip-deflection-vs-voltage.png"]
    assert write_plots(bilayer_outcomes("free", ())[:0], tmp_path / "b") == []


def test_pure_shear_plot(tmp_path):
    steps = [
        {"voltage_V": 1000.0 * i, "stretch_vertical": 2.36 + 0.1 * i * i, "dead_load_N": 0.3}
        for i in range(6)
    ]
    o = handmade_outcome("base", {"problem": "pure_shear"}, steps, status="limit_point")
    files = write_plots([o], tmp_path)
    assert [p.name for p in files] == ["pure-shear-stretch-vs-voltage.png"] and is_png(files[0])


def tensile_outcomes():
    out = []
    for a in (0.0, 15.0, 30.0, 45.0):
        lam = np.linspace(1.05, 1.3, 6)
        steps = [
            {
                "stretch": float(x),
                "nominal_stress_MPa": float(0.5 * (x - 1) * (1 + a / 10)),
                "force_N": 1.0,
            }
            for x in lam
        ]
        case = {"problem": "tensile", "material": {"fiber_angle_deg": a}}
        out.append(
            handmade_outcome(
                f"fiber_angle_deg={a:g}", case, steps, params={"material.fiber_angle_deg": a}
            )
        )
    return out


def test_tensile_plot_without_the_homogeneous_module(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "frde.solver.homogeneous", None)  # import fails
    files = write_plots(tensile_outcomes(), tmp_path)
    assert [p.name for p in files] == ["tensile-stress-vs-stretch.png"] and is_png(files[0])


def test_tensile_plot_draws_the_homogeneous_overlays_when_available(tmp_path, monkeypatch):
    calls = []

    def uniaxial(mat, stretch):  # a stand-in module for the overlay code path (test data)
        calls.append(("exact", mat.fiber_angle_deg))
        return types.SimpleNamespace(nominal_stress=np.asarray(stretch) - 1.0)

    def uniaxial_eq47(mat, stretch):
        calls.append(("eq47", mat.fiber_angle_deg))
        return 1.1 * (np.asarray(stretch) - 1.0)

    fake = types.ModuleType("frde.solver.homogeneous")
    fake.uniaxial, fake.uniaxial_eq47 = uniaxial, uniaxial_eq47
    monkeypatch.setitem(sys.modules, "frde.solver.homogeneous", fake)
    write_plots(tensile_outcomes(), tmp_path)
    assert sorted(calls) == sorted((k, a) for k in ("exact", "eq47") for a in (0, 15, 30, 45))


@pytest.mark.parametrize(
    "angle, text", [(None, "no fibres"), (0.0, "0°"), (90.0, "90°"), (15.0, "±15°")]
)
def test_angle_labels(angle, text):
    assert angle_label(angle) == text


def test_curves_start_from_the_unloaded_state():
    """Every bilayer curve starts at 0 V, 0 mm / 0 N (a state the solver starts from and does
    not report as a step); tensile curves at stretch 1, stress 0; pure shear reports its own
    0 V step and gets nothing added."""
    from frde.studies.plots import _series

    for tip, key in (("free", "tip_uz_mm"), ("blocked", "blocking_force_N")):
        o = bilayer_outcomes(tip, (90.0,), n=2)[0]
        xs, ys = _series(o, "voltage_V", key)
        steps = o.result["steps"]
        assert xs.tolist() == [0.0] + [s["voltage_V"] for s in steps]
        assert ys.tolist() == [0.0] + [s[key] for s in steps]
    shear = handmade_outcome(
        "vhb", {"problem": "pure_shear"},
        [{"voltage_V": 0.0, "stretch_vertical": 2.36}, {"voltage_V": 1e3, "stretch_vertical": 2.4}],
    )  # fmt: skip
    assert _series(shear, "voltage_V", "stretch_vertical")[0].tolist() == [0.0, 1e3]
    empty = handmade_outcome("none", {}, [])
    assert len(_series(empty, "voltage_V", "tip_uz_mm")[0]) == 0


def test_film_plots_from_solved_film_cases(tmp_path):
    """The film plots draw from real (tiny) film results: the curves and the pull-in map."""
    from frde.solver.case import parse_case
    from frde.solver.homogeneous import pull_in
    from frde.solver.run import solve_case

    outcomes = []
    for angle, ps in ((None, 1.0), (None, 1.25), (45.0, 1.0)):
        mat = {"material": "cotton-silicone"}
        if angle is not None:
            mat["fiber_angle_deg"] = angle
        data = {
            "problem": "film",
            "material": mat,
            "prestretch": {"biaxial": ps},
            "loading": {"voltage_V": 40000.0, "increments": 8},
            "solver": {"continuation": "arc_length", "max_steps": 40},
        }
        res = solve_case(data)
        params = {"material.fiber_angle_deg": angle, "prestretch.biaxial": ps}
        outcomes.append(CaseOutcome(f"{angle} {ps}", params, parse_case(data), "h", res))
    free = outcomes[0].result["limit_points"][0]
    p = pull_in(outcomes[0].case.material.build())
    assert free["field_V_per_mm"] == pytest.approx(p.field_V_per_mm, rel=1e-6)
    assert outcomes[2].result["limit_points"] == []  # the fibres remove the peak
    files = {f.name for f in write_plots(outcomes, tmp_path, "films")}
    assert {"film-field-vs-stretch.png", "pull-in-vs-fibre-angle.png"} <= files
    assert "tip-deflection-vs-voltage.png" not in files


def test_curves_of_a_swept_number_are_ordered_by_its_value_not_its_label():
    """7600 V before 11400 V before 15200 V in a plot's legend (a sort of the labels gives
    11400, 15200, 7600); a parameter that is not a number sorts after the numbers."""
    from frde.studies.plots import _sorted_by_angle

    volts = [11400.0, 15200.0, 7600.0]
    outcomes = [
        handmade_outcome(
            f"voltage_V={v:g}",
            {"loading": {"voltage_V": v, "increments": 2}},
            bilayer_steps(2, 0.0),
            params={"loading.voltage_V": v},
        )
        for v in volts
    ]
    odd = handmade_outcome(
        "voltage_V=list",
        {"loading": {"voltage_V": 100.0, "increments": 2}},
        bilayer_steps(2, 0.0),
        params={"loading.voltage_V": [1, 2]},
    )
    order = [o.params["loading.voltage_V"] for o in _sorted_by_angle([odd, *outcomes])]
    assert order == [7600.0, 11400.0, 15200.0, [1, 2]]
