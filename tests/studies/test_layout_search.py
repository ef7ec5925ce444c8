"""Layout search: the entries of ``fiber_angle_table.deg`` as optimisation variables, a search
with a known maximiser, and the shipped best-fibre-layout study against the uniform one."""

from __future__ import annotations

import concurrent.futures as cf
import tomllib
from pathlib import Path

import pytest
from frde.solver.case import parse_case
from frde.solver.run import resolve_case
from frde.studies.optimize import CaseEvaluator, Searcher, search_of, trial_cases
from frde.studies.results import ResultStore
from frde.studies.spec import StudyError, parse_study

REPO = Path(__file__).resolve().parents[2]
TARGET_DEG = (80.0, 55.0, 70.0)  # the handmade objective's maximiser


def layout_task(case_data, case_key, out_dir, fields):
    """A bilayer 'solve' from a smooth formula of the table's angles d (deg): blocking force
    10 - sum ((d_i - TARGET_DEG_i) / 45)^2 uN (blocked tip), free tip at -70 mm."""
    case = parse_case(case_data)
    deg = case.active.fiber_angle_table.deg
    step = {"voltage_V": case.loading.voltage_V, "tip_uz_mm": -70.0}
    if case.loading.tip == "blocked":
        miss = sum(((d - t) / 45.0) ** 2 for d, t in zip(deg, TARGET_DEG, strict=True))
        step = {**step, "tip_uz_mm": 0.0, "blocking_force_N": 10.0 - miss}
    result = {"status": "completed", "message": "", "case": case_data, "steps": [step],
              "provenance": {}}  # fmt: skip
    ResultStore(out_dir).put(case_key, result)
    return result


def layout_study(variables, trials=40) -> dict:
    return {
        "name": "layout",
        "base": {
            "problem": "bilayer",
            "active": {
                "fiber_angle_table": {
                    "axis": "x",
                    "at_mm": [0.0, 50.0, 100.0],
                    "deg": [90.0, 90.0, 90.0],
                }
            },  # fmt: skip
        },
        "optimize": {
            "objective": "maximize blocking_force_N at voltage_V = 4000",
            "variables": {"active.fiber_angle_table.deg": variables},
            "constraints": {"tip_uz_mm at voltage_V = 4000": [-1e9, -61.30]},
            "trials": trials,
            "seed": 0,
        },
    }


def test_a_list_variable_is_one_bounded_variable_per_entry():
    search = search_of(parse_study(layout_study([[0.0, 90.0], [10.0, 80.0], [0.0, 90.0]])))
    assert [(v.path, v.kind, v.low, v.high) for v in search.variables] == [
        ("active.fiber_angle_table.deg[0]", "float", 0.0, 90.0),
        ("active.fiber_angle_table.deg[1]", "float", 10.0, 80.0),
        ("active.fiber_angle_table.deg[2]", "float", 0.0, 90.0),
    ]
    params = {v.path: 30.0 + i for i, v in enumerate(search.variables)}
    cases, _ = trial_cases(search, params)
    for case in cases.values():
        assert case.active.fiber_angle_table.deg == [30.0, 31.0, 32.0]


@pytest.mark.parametrize(
    "variables, words",
    [
        ([[0.0, 95.0], [0.0, 90.0], [0.0, 90.0]], "not in [0, 90]"),
        ([[0.0, 90.0], [0.0, 90.0]], "same length"),
        ([[90.0, 0.0], [0.0, 90.0], [0.0, 90.0]], "bounds reversed"),
    ],
)
def test_bad_list_variables_name_the_variable(variables, words):
    with pytest.raises(StudyError) as exc:
        search_of(parse_study(layout_study(variables)))
    msg = str(exc.value)
    assert 'optimize.variables."active.fiber_angle_table.deg"' in msg and words in msg


def search_layouts(tmp_path, trials: int):
    """TPE (seed 0) over three table entries in [0, 90] with the handmade task, in memory."""
    search = search_of(parse_study(layout_study([[0.0, 90.0]] * 3, trials=trials)))
    with cf.ThreadPoolExecutor(2) as pool:
        ev = CaseEvaluator(search, ResultStore(tmp_path), executor=pool, task=layout_task)
        s = Searcher(search, "layout", None, ev, workers=2)
        s.run()
    done = [t for t in s.study.trials if t.state.name == "COMPLETE"]
    assert len(done) == trials and all(t.values[0] <= 10.0 for t in done)
    best = max(done, key=lambda t: t.values[0])
    return best, [best.params[f"active.fiber_angle_table.deg[{i}]"] for i in range(3)]


def test_layout_search_finds_a_known_maximiser(tmp_path):
    """Within 25 trials the best layout of the handmade objective (maximiser (80, 55, 70)
    deg, maximum 10) is within 1 % of the maximum and every entry within 8 deg of its
    target."""
    best, got = search_layouts(tmp_path, 25)
    assert best.values[0] >= 10.0 * (1 - 0.01)
    assert all(abs(g - t) <= 8.0 for g, t in zip(got, TARGET_DEG, strict=True)), got


def test_layout_search_converges_with_more_trials(tmp_path):
    """With 80 trials: within 0.2 % of the maximum, every entry within 4 deg."""
    best, got = search_layouts(tmp_path, 80)
    assert best.values[0] >= 10.0 * (1 - 0.002)
    assert all(abs(g - t) <= 4.0 for g, t in zip(got, TARGET_DEG, strict=True)), got


def test_shipped_layout_study_contains_the_uniform_layouts():
    """best-fibre-layout.toml asks what best-blocking-angle.toml asks (same base loading,
    objective and constraint) over 3 to 5 segments; a uniform layout at any angle in
    [22.5, 90] (the uniform study's optimum, 90 deg, and every uniform angle that can meet the
    stroke constraint) is one of its points, and solves the uniform case on the same mesh
    (also below 37.5 deg, where the default meshes are finer)."""
    lay = parse_study(tomllib.loads((REPO / "studies/best-fibre-layout.toml").read_text()))
    uni = parse_study(tomllib.loads((REPO / "studies/best-blocking-angle.toml").read_text()))
    s_lay, s_uni = search_of(lay), search_of(uni)
    assert [m.text for m in s_lay.objectives] == [m.text for m in s_uni.objectives]
    assert s_lay.directions == s_uni.directions
    assert [(m.text, lo, hi) for m, lo, hi in s_lay.constraints] == [
        (m.text, lo, hi) for m, lo, hi in s_uni.constraints
    ]
    assert lay.base["loading"] == uni.base["loading"]
    assert 3 <= len(s_lay.variables) - 1 <= 5  # segments between the table's knots
    for angle in (22.5, 30.0, 45.0, 57.5, 75.0, 90.0):
        assert all(v.low <= angle <= v.high for v in s_lay.variables)
        cases, _ = trial_cases(s_lay, {v.path: angle for v in s_lay.variables})
        ref, _ = trial_cases(s_uni, {"active.fiber_angle_deg": angle})
        for got, want in zip(cases.values(), ref.values(), strict=True):
            got, want = resolve_case(got), resolve_case(want)
            assert got.loading == want.loading and got.mesh == want.mesh
            assert got.active.build() == want.active.build()
            assert got.active.fiber_layout("active") is None  # the constant law's path
