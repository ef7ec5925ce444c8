"""Time as a load parameter: a stage's load factor as a piecewise-linear function of time.

A ``TimeLoading`` gives the load factor lam(t) of a stage over its own time t in
[0, duration_s] (s): the breakpoints ``times_s`` and the factors there (linear in between),
the times at which the stage reports, and the step control of the time stepper
(``solver.fem.stepping.time``, or ``solver.fem.stepping.dynamic`` with inertia). A factor
that is not 0 at t = 0 is a step: it is applied at once (the state at 0+, with the
viscoelastic branches still undeformed) and reported at t = 0.

``from_fields`` builds one from the case fields ``ramp_s`` (linear ramp to the full load in
that time, 0 = a step), ``hold_s`` (the load held afterwards), ``waveform`` ([[t_s, factor],
...], instead of the ramp) and ``report_spacing`` ("linear": equal intervals; "log": a
geometric sequence from 1e-3 of the duration to the end, because creep is logarithmic).

A harmonic drive (``sine`` = (offset, amplitude, frequency_Hz)) replaces the piecewise-linear
function by lam(t) = offset + amplitude sin(2 pi frequency_Hz t) over [0, duration]; its
breakpoints are then just 0 and the duration (the steppers step between reports and
evaluate lam at every step), its factors the values there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

DEFAULT_TIME_RTOL = {"exponential": 1e-3, "shutov": 4e-4}
"""Default tolerance of the time step control per branch update (``FiberDE.branch_update``):
the local error of the branches, weighted by their share of the shear modulus, relative to the
strain and its change in the step (``solver.fem.stepping.time``). docs/viscoelasticity.md says
how they were chosen (the film's creep stroke, ramped and held, and the B3a-size bilayer's tip
within 0.1 % of the time-converged answers)."""

LOG_SPAN = 1e-3
"""Log report spacing: the first report at this fraction of the duration."""


@dataclass(frozen=True)
class TimeLoading:
    """lam(t) = interp(t, times_s, factors) over t in [0, times_s[-1]] (s); reports at
    ``report_times_s`` (increasing, in [0, duration]); ``rtol`` the step control's tolerance
    (``solver.fem.stepping.time``; None: ``DEFAULT_TIME_RTOL`` of the branches' update);
    ``fixed_step_s``: uniform steps instead of the error control (tests); ``sine`` = (offset,
    amplitude, frequency_Hz): lam(t) = offset + amplitude sin(2 pi f t) instead of the
    interpolation (``times_s`` = (0, duration))."""

    times_s: tuple[float, ...]
    factors: tuple[float, ...]
    report_times_s: tuple[float, ...]
    rtol: float | None = None
    fixed_step_s: float | None = None
    sine: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.times_s, float)
        if len(t) < 1 or t[0] != 0.0 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise ValueError("times_s must start at 0 and increase strictly")
        if len(self.factors) != len(t) or not np.all(np.isfinite(self.factors)):
            raise ValueError("factors must be finite, one per time")
        r = np.asarray(self.report_times_s, float)
        if len(r) < 1 or np.any(np.diff(r) <= 0) or r[0] < 0 or r[-1] > t[-1] * (1 + 1e-12):
            raise ValueError("report_times_s must increase strictly within [0, duration]")
        if self.sine is not None and (
            len(self.sine) != 3 or not np.all(np.isfinite(self.sine)) or self.sine[2] <= 0
        ):
            raise ValueError("sine must be (offset, amplitude, frequency_Hz > 0), finite")

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    @property
    def step_at_start(self) -> bool:
        """True when the load jumps at t = 0 (a step: the 0+ state is solved at once)."""
        return self.factors[0] != 0.0

    @property
    def period_s(self) -> float | None:
        """The period of a harmonic drive (s); None for a piecewise-linear one."""
        return None if self.sine is None else 1.0 / self.sine[2]

    def factor(self, t_s: float) -> float:
        """The load factor at stage time t_s (s)."""
        if self.sine is not None:
            offset, amplitude, f = self.sine
            t = min(max(float(t_s), 0.0), self.duration_s)
            return float(offset + amplitude * np.sin(2.0 * np.pi * f * t))
        return float(np.interp(t_s, self.times_s, self.factors))

    @classmethod
    def from_fields(
        cls,
        n_reports: int,
        ramp_s: float | None = None,
        hold_s: float = 0.0,
        waveform: Sequence[Sequence[float]] | None = None,
        report_spacing: str = "linear",
        rtol: float | None = None,
        sine: tuple[float, float, float] | None = None,
    ) -> TimeLoading:
        """From the case fields (see the module doc); ``n_reports`` reports over the
        duration, plus one at t = 0 for a step. ``sine`` (offset, amplitude, frequency_Hz):
        a harmonic drive lasting ``hold_s``."""
        if sine is not None:
            T = float(hold_s)
            w = 2.0 * np.pi * sine[2]
            times, factors = [0.0, T], [sine[0], sine[0] + sine[1] * float(np.sin(w * T))]
            hold_s = 0.0
        elif waveform is not None:
            times = [float(p[0]) for p in waveform]
            factors = [float(p[1]) for p in waveform]
        elif ramp_s is not None and ramp_s > 0:
            times, factors = [0.0, float(ramp_s)], [0.0, 1.0]
        else:
            times, factors = [0.0], [1.0]
        if hold_s > 0:
            times.append(times[-1] + float(hold_s))
            factors.append(factors[-1])
        T = times[-1]
        if T <= 0:
            reports = [0.0]
        elif report_spacing == "log":
            reports = list(T * np.geomspace(LOG_SPAN, 1.0, n_reports))
        else:
            reports = list(T * np.arange(1, n_reports + 1) / n_reports)
        if factors[0] != 0.0 and T > 0:
            reports = [0.0, *reports]
        reports[-1] = T
        return cls(tuple(times), tuple(factors), tuple(reports), rtol=rtol, sine=sine)
