"""The shipped frequency-response study (studies/bilayer-frequency-response.toml): its
frequencies bracket the first bending mode of its own base case (a modes solve), a short
representative case runs, the plot code draws amplitude against frequency, and (slow) the
whole study peaks at the drive frequency nearest that mode."""

from __future__ import annotations

import numpy as np
import pytest
from frde.solver.run import solve_case
from frde.studies.plots import write_plots
from frde.studies.spec import expand, load_study

from tests.studies.handmade_results import handmade_outcome

STUDY = "bilayer-frequency-response.toml"


def _first_frequency_Hz(case) -> float:
    data = case.model_dump(mode="json")
    data.pop("dynamics")
    data["loading"] = {"voltage_V": 0.0, "increments": 1}
    data["modes"] = {"count": 1}
    return solve_case(data)["steps"][-1]["frequency_1_Hz"]


@pytest.fixture(scope="module")
def study_cases():
    return expand(load_study(STUDY))


def test_frequencies_bracket_the_first_bending_mode(study_cases):
    freqs = [c.params["loading.waveform.frequency_Hz"] for c in study_cases]
    assert len(freqs) == 7 and freqs == sorted(freqs)
    f1 = _first_frequency_Hz(study_cases[0].case)
    assert freqs[0] < 0.7 * f1 and freqs[-1] > 1.4 * f1
    assert freqs[int(np.argmin(np.abs(np.array(freqs) - f1)))] == 0.208
    for c in study_cases:
        assert c.case.dynamics is not None and c.case.loading.sine.periods == 8


def test_a_short_case_of_the_study_reports_its_amplitude(study_cases):
    """The resonant case over one period (the study runs eight): it completes and its last
    step carries the amplitudes of the tip over that period."""
    data = study_cases[3].case.model_dump(mode="json")
    data["loading"]["waveform"]["periods"] = 1
    data["loading"]["increments"] = 2
    r = solve_case(data)
    assert r["status"] == "completed", r["message"]
    last = r["steps"][-1]
    assert last["time_s"] == pytest.approx(1 / 0.208)
    assert last["amplitude_tip_uz_mm"] > 0 and last["amplitude_tip_ux_mm"] >= 0
    tips = [s["tip_uz_mm"] for s in r["steps"]]  # the reports are a subset of the steps
    assert last["amplitude_tip_uz_mm"] >= (max(tips) - min(tips)) / 2 * (1 - 1e-12)


def test_amplitude_against_frequency_is_plotted(tmp_path):
    wave = {"kind": "sine", "amplitude": 1.0, "periods": 2}
    outcomes = []
    for f, amp in [(0.1, 1.0), (0.2, 3.0), (0.3, 0.5)]:
        case = {"problem": "bilayer", "loading": {"waveform": {**wave, "frequency_Hz": f}},
                "dynamics": {}}  # fmt: skip
        steps = [{"time_s": 0.0, "tip_uz_mm": 0.0}, {"time_s": 2 / f, "tip_uz_mm": 0.1,
                                                      "amplitude_tip_uz_mm": amp}]  # fmt: skip
        outcomes.append(handmade_outcome(f"f={f}", case, steps,
                                         params={"loading.waveform.frequency_Hz": f}))  # fmt: skip
    files = write_plots(outcomes, tmp_path, "fr")
    assert tmp_path / "amplitude-vs-frequency.png" in files
    plain = handmade_outcome("static", {"problem": "bilayer"}, [{"voltage_V": 1.0, "tip_uz_mm": 1}])
    assert not any("amplitude" in f.name for f in write_plots([plain], tmp_path / "b"))


@pytest.mark.slow
def test_the_study_peaks_at_the_first_bending_mode(tmp_path, study_cases):
    from frde.studies.sweep import run_study

    run_study(load_study(STUDY), tmp_path, workers=2, fields=False)
    from frde.studies.sweep import plan

    outcomes = plan(load_study(STUDY), tmp_path)
    assert all(o.status == "completed" for o in outcomes)
    amp = np.array([o.result["steps"][-1]["amplitude_tip_uz_mm"] for o in outcomes])
    peak = int(np.argmax(amp))
    assert outcomes[peak].params["loading.waveform.frequency_Hz"] == 0.208
    assert amp[peak] > 2 * amp[0] and amp[peak] > 2 * amp[-1]
    assert (tmp_path / "amplitude-vs-frequency.png").is_file()
