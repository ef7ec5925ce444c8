"""Transient response of a case (``[dynamics]``): inertia in the stages that run in time.

The case level of ``solver.fem.stepping.dynamic``: each material's density (as for
``[modes]``, ``solver.modes``), the consistent mass of the built problem, the scheme and
Rayleigh damping of ``[dynamics]`` attached to every stage with time loading, a trace of the
step outputs at every time step, and from it, under a sine drive, ``amplitude_KEY`` =
(max - min) / 2 of every displacement and force output over the last full period of the drive
(on the last step; None when the run ended early or lasted less than a period).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from frde.solver.fem.mass import KG_M3_TO_T_MM3, element_masses
from frde.solver.fem.stage import DeferredStage, Report, Stage
from frde.solver.fem.stepping.dynamic import DynamicSettings
from frde.solver.modes import check_densities, density_kg_m3
from frde.solver.problems.problem import AMPLITUDE_UNITS

LAST_PERIOD_SLACK = 1e-9
"""The last period's window starts this fraction of a period early (round-off in t)."""


class CaseDynamics:
    """The dynamics of one built case: its stages' settings, the trace of every time step."""

    def __init__(self, case, setup, assembler):
        from frde.solver.margins import region_specs

        check_densities(case)
        spec = case.dynamics
        specs = region_specs(case, assembler.regions)
        rho = {k: density_kg_m3(s) * KG_M3_TO_T_MM3 for k, s in specs.items()}
        self.masses = element_masses(assembler, rho)
        self.spec, self.setup = spec, setup
        self.sine = getattr(case.loading, "sine", None)
        self.settings: dict[str, DynamicSettings] = {}
        self.trace: list[dict] = []  # per time step: time_s and the numeric outputs
        setup.stages = [self._attach(s) for s in setup.stages]

    def _settings(self, name: str) -> DynamicSettings:
        # [dynamics]'s fields are DynamicSettings' own (same names and meaning)
        self.settings[name] = DynamicSettings(self.masses, **self.spec.model_dump())
        return self.settings[name]

    def _attach(self, stage):
        """The stage with inertia when it runs in time (a deferred one when it is built)."""
        if isinstance(stage, DeferredStage):
            return DeferredStage(
                stage.name, stage.n_reports, lambda reports, b=stage.build: self._attach(b(reports))
            )
        if isinstance(stage, Stage) and stage.time is not None:
            return replace(stage, dynamics=self._settings(stage.name))
        return stage

    def on_step(self, rep: Report) -> None:
        """Keep the numeric outputs of one accepted time step."""
        row = self.setup.step_values(rep)
        if row is None:
            return
        keep = {k: float(v) for k, v in row.items() if isinstance(v, int | float)}
        self.trace.append({**keep, "time_s": float(rep.values["time_s"])})

    def amplitudes(self, completed: bool) -> dict:
        """``amplitude_KEY`` over the last full period of a sine drive ({} without one)."""
        if self.sine is None or not self.trace:
            return {}
        keys = [k for k in self.trace[-1] if k.endswith(AMPLITUDE_UNITS)]
        t = np.array([r["time_s"] for r in self.trace])
        period = self.sine.period_s
        start = t[-1] - period * (1 + LAST_PERIOD_SLACK)
        if not completed or t[-1] - t[0] < period * (1 - LAST_PERIOD_SLACK):
            return {f"amplitude_{k}": None for k in keys}
        window = [r for r, tt in zip(self.trace, t, strict=True) if tt >= start]
        out = {}
        for k in keys:
            v = np.array([r.get(k, np.nan) for r in window])
            out[f"amplitude_{k}"] = float(0.5 * (np.nanmax(v) - np.nanmin(v)))
        return out

    def provenance(self) -> dict:
        """Per dynamic stage: the scheme, the time step taken, the lowest frequency found at
        its start (when the step was chosen from it), the steps and failed steps."""
        out = {}
        for name, st in self.settings.items():
            info = {k: (float(v) if isinstance(v, np.floating) else v) for k, v in st.info.items()}
            out[name] = {
                **info,
                "rho_inf": st.rho_inf if st.scheme == "generalized_alpha" else None,
                "alpha_per_s": st.alpha_per_s,
                "beta_s": st.beta_s,
            }
        return out


def dynamics_for(case, setup, assembler) -> CaseDynamics | None:
    """The dynamics of a built case, attached to its stages (None without ``[dynamics]``)."""
    if getattr(case, "dynamics", None) is None:
        return None
    return CaseDynamics(case, setup, assembler)


__all__ = ["CaseDynamics", "dynamics_for"]
