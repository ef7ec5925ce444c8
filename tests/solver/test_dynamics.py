"""Transient dynamics (solver.fem.stepping.dynamic, solver.dynamics, [dynamics]).

Independent truths: a small clamped bar in free vibration of its lowest mode (small amplitude:
linear) against the modes solve and the schemes' own amplification matrices (built here from
the schemes' defining equations): Newmark average acceleration's discrete frequency
2 atan(Omega / 2) / dt and its exact conservation of kinetic + strain energy, generalized-alpha's
spectral radius and period at Omega = omega dt, Rayleigh damping's zeta = alpha / (2 omega) +
beta omega / 2; a bilayer under a voltage step settling to the static answer of the same case;
a slow sine drive's last-period amplitude against the static response; the one-line errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from frde.solver.case import CaseError
from frde.solver.fem.assembly import Assembler, MaterialRegion
from frde.solver.fem.constraints import Dirichlet, constant
from frde.solver.fem.mass import KG_M3_TO_T_MM3, element_masses
from frde.solver.fem.mesh import layered_box
from frde.solver.fem.modes import ModeSolver
from frde.solver.fem.stage import NewtonOptions, Stage
from frde.solver.fem.stepping import dynamic
from frde.solver.fem.stepping.run import SolveRun
from frde.solver.fem.system import SolveContext, StageSystem
from frde.solver.fem.time_loading import TimeLoading
from frde.solver.material import preset
from frde.solver.run import resolve_case, solve_case

RHO_T_MM3 = 1100 * KG_M3_TO_T_MM3
AMPLITUDE_MM = 1e-3  # the tip's initial displacement on a 10 mm bar: linear response
BULK_MPa = 1.0


class Bar:
    """A silicone bar 10 x 1 x 1 mm (hex20, ``n`` elements along X) clamped at X = 0, its
    lowest mode and the means to integrate it from that mode's shape at rest."""

    def __init__(self, n: int = 3):
        self.mesh = layered_box(np.linspace(0, 10, n + 1), np.linspace(0, 1, 2), [("b", [0, 1])])
        # compressible (K = 4 mu): a nearly incompressible body stores K theta^4 in the rotations
        # of a linear mode shape, nonlinear already at small amplitudes
        law = preset("silicone", bulk_modulus=BULK_MPa)
        reg = MaterialRegion(self.mesh.regions["b"], law, np.zeros(3))
        self.asm = Assembler(self.mesh, {"b": reg})
        self.Me = element_masses(self.asm, {"b": RHO_T_MM3})
        clamp = self.mesh.nodes_where(lambda x, y, z: np.isclose(x, 0.0))
        self.bcs = [Dirichlet(clamp, c, constant(0.0), "clamp") for c in range(3)]
        self.ctx = SolveContext(self.asm, NewtonOptions())
        static = StageSystem(self.ctx, Stage("rest", 1, self.bcs))
        modes = ModeSolver(self.asm, self.Me, count=1).solve(
            static.report(np.zeros(static.dm.n_red), 0.0, 0, 0)
        )
        self.omega = 2 * np.pi * float(modes.frequencies_Hz[0])  # rad/s
        self.shape = modes.shapes[0]  # (n_nodes, 3), max |u| = 1
        self.tip = self.mesh.node_at((10.0, 1.0, 1.0))

    def integrate(self, steps_per_period: int, periods: float, **settings):
        """Free vibration from AMPLITUDE_MM x the mode shape, at rest; one report a step.
        Returns (the tip's u_z per step from t = 0 (mm), the reports, dt)."""
        dt = 2 * np.pi / self.omega / steps_per_period
        n = int(round(periods * steps_per_period))
        tl = TimeLoading((0.0, n * dt), (0.0, 0.0), tuple(dt * np.arange(n + 1)))
        dyn = dynamic.DynamicSettings(self.Me, time_step_s=dt, **settings)
        system = StageSystem(self.ctx, Stage("free", n + 1, self.bcs, time=tl, dynamics=dyn))
        q0 = system.reduce_from(AMPLITUDE_MM * self.shape.ravel())
        run = SolveRun()
        out = dynamic.integrate(system, q0, run)
        assert out.status == "completed", out.message
        return np.array([r.u[self.tip, 2] for r in run.reports]), run.reports, dt


@pytest.fixture(scope="module")
def bar() -> Bar:
    return Bar()


def fit_recurrence(x: np.ndarray, skip: int = 8) -> tuple[float, float]:
    """(rho, Omega_h) of a sequence obeying x_{k+1} = 2 rho cos(Omega_h) x_k - rho^2 x_{k-1}
    (one damped discrete oscillation), by least squares after ``skip`` steps."""
    X = np.stack([x[1:-1], -x[:-2]], 1)[skip:]
    (p1, p2), *_ = np.linalg.lstsq(X, x[2:][skip:], rcond=None)
    rho = math.sqrt(p2)
    return rho, math.acos(p1 / (2 * rho))


def amplification(Omega: float, am: float, af: float, gamma: float, beta: float, zeta=0.0):
    """The one-step amplification matrix of (u, dt v, dt^2 a) for u'' + 2 zeta w u' + w^2 u = 0
    under M a_{n+1-am} + C v_{n+1-af} + K u_{n+1-af} = 0 with Newmark's updates (dt = 1,
    w = Omega): built column by column from the defining equations."""
    A = np.zeros((3, 3))
    for j in range(3):
        u0, v0, a0 = np.eye(3)[j]
        # unknown a1; u1, v1 linear in it
        u_c, u_a = u0 + v0 + (0.5 - beta) * a0, beta
        v_c, v_a = v0 + (1 - gamma) * a0, gamma
        lhs = (1 - am) + 2 * zeta * Omega * (1 - af) * v_a + Omega**2 * (1 - af) * u_a
        rhs = -(am * a0 + 2 * zeta * Omega * ((1 - af) * v_c + af * v0)
                + Omega**2 * ((1 - af) * u_c + af * u0))  # fmt: skip
        a1 = rhs / lhs
        A[:, j] = (u_c + u_a * a1, v_c + v_a * a1, a1)
    return A


def principal_root(A: np.ndarray) -> complex:
    lam = np.linalg.eigvals(A)
    return complex(lam[np.argmax(np.abs(lam.imag))])


# ---------------------------------------------------------------------- the oscillator
def test_newmark_period_elongation_and_energy(bar):
    """Average acceleration: the discrete frequency of the lowest mode is 2 atan(Omega/2)/dt
    (Omega = omega dt from the modes solve), no decay, and kinetic + strain energy constant."""
    z, reports, dt = bar.integrate(16, 4.0, scheme="newmark")
    Omega = bar.omega * dt
    rho, Om_h = fit_recurrence(z)
    assert abs(rho - 1.0) < 1e-6
    assert Om_h == pytest.approx(2 * math.atan(Omega / 2), rel=1e-5)
    assert abs(Om_h / Omega - 1) > 1e-2  # the elongation is resolved, not a coincidence
    energy = []
    for r in reports:
        v = r.velocity.ravel()
        kinetic = sum(0.5 * np.einsum("ei,eij,ej->", v[b.edof], M, v[b.edof])
                      for b, M in zip(bar.asm.blocks, bar.Me, strict=True))  # fmt: skip
        energy.append(kinetic + bar.asm.energy(r.u.ravel(), 0.0))
    energy = np.array(energy)
    # 3.7e-6 measured: the O(amplitude^2) nonlinearity of the bar (2.6e-4 at 10 x the
    # amplitude; at a tenth of it, round-off in the strain energy O(strain^2) takes over)
    assert energy[0] > 0 and np.ptp(energy) < 1e-5 * energy[0]


def test_generalized_alpha_decay_and_period_match_its_amplification_matrix(bar):
    """rho_inf = 0.6 at 8 steps a period: the measured decay per step and frequency equal the
    modulus and argument of the principal root of the scheme's amplification matrix."""
    z, _, dt = bar.integrate(8, 5.0, scheme="generalized_alpha", rho_inf=0.6)
    Omega = bar.omega * dt
    params = dynamic.scheme_parameters("generalized_alpha", 0.6)
    lam = principal_root(amplification(Omega, *params))
    rho, Om_h = fit_recurrence(z)
    assert abs(lam) ** 8 < 0.985  # visible numerical damping per period at this Omega
    assert rho == pytest.approx(abs(lam), abs=2e-5)
    assert Om_h == pytest.approx(abs(np.angle(lam)), rel=1e-4)
    # the amplitude after a period: rho^(steps per period), against the matrix's
    decay = abs(lam) ** (2 * np.pi / abs(np.angle(lam)))
    assert rho ** (2 * np.pi / Om_h) == pytest.approx(decay, rel=2e-4)


def test_scheme_parameters_are_second_order_and_newmark_is_the_limit():
    for r in (0.0, 0.5, 0.8, 1.0):
        am, af, g, b = dynamic.scheme_parameters("generalized_alpha", r)
        assert g == pytest.approx(0.5 - am + af) and b == pytest.approx(0.25 * (1 - am + af) ** 2)
        A = amplification(1e7, am, af, g, b)  # dt -> infinity: the spectral radius is rho_inf
        assert max(abs(np.linalg.eigvals(A))) == pytest.approx(r, abs=1e-3)
    assert dynamic.scheme_parameters("generalized_alpha", 1.0)[2:] == (0.5, 0.25)
    with pytest.raises(ValueError, match="scheme must be one of"):
        dynamic.scheme_parameters("hht")


def test_rayleigh_damping_decay(bar):
    """C = alpha M + beta K: the lowest mode decays with zeta = alpha/(2 w) + beta w / 2."""
    w = bar.omega
    alpha, beta = 0.04 * w, 0.04 / w  # zeta = 0.02 + 0.02
    z, _, dt = bar.integrate(40, 3.0, scheme="newmark", alpha_per_s=alpha, beta_s=beta)
    rho, Om_h = fit_recurrence(z)
    sigma = -math.log(rho)  # per step: exp((-zeta w +- i w_d) dt)
    zeta = sigma / math.hypot(sigma, Om_h)
    assert zeta == pytest.approx(alpha / (2 * w) + beta * w / 2, rel=1e-2)
    assert zeta > 0.035


# ---------------------------------------------------------------------- cases
COARSE = {"elements_length": 6, "elements_width": 2, "elements_per_layer": 1}


def _bilayer(voltage_V: float, **loading) -> dict:
    """A coarse bilayer without fibres (90-degree fibres sit at the switch of their
    tension-only law in a near-flat strip: a kink in the tangent, docs/dynamics.md)."""
    return {
        "problem": "bilayer",
        "mesh": COARSE,
        "loading": {"voltage_V": voltage_V, "increments": 2, **loading},
    }


def _first_frequency_Hz(case: dict) -> float:
    r = solve_case({**case, "loading": {"voltage_V": 0.0, "increments": 1}, "modes": {"count": 1}})
    return r["steps"][-1]["frequency_1_Hz"]


def _settles(voltage_V: float, periods: float) -> tuple[dict, dict]:
    static = solve_case(_bilayer(voltage_V))
    f1 = _first_frequency_Hz(_bilayer(voltage_V))
    T1 = 1.0 / f1
    dyn = _bilayer(voltage_V, ramp_s=0.0, hold_s=periods * T1)
    # mass-proportional damping at twice omega_1: every mode decays at least as exp(-w1 t)
    dyn["dynamics"] = {"rho_inf": 0.0, "alpha_per_s": 4 * np.pi * f1}
    return static, solve_case(dyn)


def test_voltage_step_settles_to_the_static_answer():
    static, dyn = _settles(1000.0, 2.5)
    assert dyn["status"] == "completed", dyn["message"]
    end, ref = dyn["steps"][-1]["tip_uz_mm"], static["steps"][-1]["tip_uz_mm"]
    assert abs(ref) > 1.0 and end == pytest.approx(ref, rel=1e-4)
    assert dyn["steps"][0]["time_s"] == 0.0 and dyn["steps"][0]["tip_uz_mm"] == 0.0  # at rest
    prov = dyn["provenance"]["dynamics"]["voltage"]
    assert prov["steps"] > 0 and prov["time_step_s"] == pytest.approx(
        1.0 / prov["lowest_frequency_Hz"] / 30
    )


@pytest.mark.slow
def test_large_voltage_step_settles_to_the_static_answer():
    static, dyn = _settles(3000.0, 3.0)
    assert dyn["status"] == "completed", dyn["message"]
    end, ref = dyn["steps"][-1]["tip_uz_mm"], static["steps"][-1]["tip_uz_mm"]
    assert abs(ref) > 10.0 and end == pytest.approx(ref, rel=1e-4)


def test_slow_sine_drive_amplitude_is_the_static_half_stroke():
    """lam = sin(2 pi f t), f = f1 / 20: the response is quasi-static and even in the voltage
    (the field enters squared: it runs at 2 f), so the last period's amplitude of the tip is
    half the static deflection at the full voltage; the start's small transient is damped
    (rho_inf = 0, Rayleigh zeta_1 = 1/2)."""
    V = 1000.0
    f1 = _first_frequency_Hz(_bilayer(V))
    f = f1 / 20
    wave = {"kind": "sine", "amplitude": 1.0, "frequency_Hz": f, "periods": 1}
    case = _bilayer(V, waveform=wave, increments=4)
    case["dynamics"] = {
        "rho_inf": 0.0, "alpha_per_s": 2 * np.pi * f1, "time_step_s": 1 / f / 16,
        "velocities": True,
    }  # fmt: skip
    r = solve_case(case)
    assert r["status"] == "completed", r["message"]
    last = r["steps"][-1]
    static = solve_case(_bilayer(V))["steps"][-1]["tip_uz_mm"]
    assert last["amplitude_tip_uz_mm"] == pytest.approx(abs(static) / 2, rel=2e-2)
    assert "tip_vz_mm_per_s" in last and "amplitude_tip_uz_mm" not in r["steps"][0]
    assert last["time_s"] == pytest.approx(1 / f)
    prov = r["provenance"]["dynamics"]["voltage"]
    assert prov["time_step_s"] == pytest.approx(1 / f / 16) and prov["steps"] >= 16


# ---------------------------------------------------------------------- bad input
SINE = {"kind": "sine", "amplitude": 1.0, "frequency_Hz": 20}
HELD = {"ramp_s": 0.0, "hold_s": 1.0}


@pytest.mark.parametrize(
    "patch, field, words",
    [
        ({"dynamics": {}}, "dynamics", "needs time"),
        (
            {"loading": {"waveform": {**SINE, "periods": 2}}, "dynamics": {"time_step_s": 0.01}},
            "dynamics.time_step_s",
            "1/8 of its period",
        ),
        ({"loading": HELD, "dynamics": {"rho_inf": 1.5}}, "dynamics.rho_inf", ""),
        ({"loading": HELD, "dynamics": {"scheme": "hht"}}, "dynamics.scheme", ""),
        ({"loading": {"waveform": {**SINE, "periods": 2}, "hold_s": 1.0}}, "loading", "not both"),
    ],
)
def test_bad_dynamics_input_is_one_line_naming_the_field(patch, field, words):
    with pytest.raises(CaseError) as err:
        resolve_case({"problem": "bilayer", **patch})
    msg = str(err.value)
    assert msg.startswith(field) and words in msg and "\n" not in msg


def test_a_sine_without_a_duration_lasts_ten_periods():
    """The contract's form {kind, offset, amplitude, frequency_Hz} (no periods, no hold_s)."""
    case = resolve_case({"problem": "bilayer", "loading": {"waveform": {**SINE, "offset": 0.5}}})
    assert case.loading.duration_s == pytest.approx(10 / 20)
    held = resolve_case({"problem": "bilayer", "loading": {"waveform": SINE, "hold_s": 0.3}})
    assert held.loading.duration_s == pytest.approx(0.3)


def test_dynamics_needs_a_density(monkeypatch):
    from frde.solver import modes

    monkeypatch.delitem(modes.PRESET_DENSITY_kg_m3, "silicone")
    case = {"problem": "bilayer", "loading": {"ramp_s": 0.0, "hold_s": 1.0}, "dynamics": {}}
    with pytest.raises(CaseError, match=r"passive.density_kg_m3: \[dynamics\] needs a density"):
        resolve_case(case)


def test_pure_shear_has_no_dynamics():
    with pytest.raises(CaseError, match="dynamics: unknown field"):
        resolve_case({"problem": "pure_shear", "dynamics": {}})


@pytest.mark.slow
def test_potential_model_step_settles_with_gauss_law_at_every_step():
    """electric.model = "potential", rho_inf = 0.8 (af > 0: the massless potentials are solved
    again at t_{n+1}): the tip and the electrode's charge settle to the static answer."""
    case = {**_bilayer(1000.0), "electric": {"model": "potential"}}
    static = solve_case(case)["steps"][-1]
    f1 = _first_frequency_Hz(case)
    dyn = {**_bilayer(1000.0, ramp_s=0.0, hold_s=3.0 / f1), "electric": {"model": "potential"}}
    dyn["dynamics"] = {"rho_inf": 0.8, "alpha_per_s": 4 * np.pi * f1}
    r = solve_case(dyn)
    assert r["status"] == "completed", r["message"]
    end = r["steps"][-1]
    assert end["tip_uz_mm"] == pytest.approx(static["tip_uz_mm"], rel=1e-4)
    assert end["charge_C"] == pytest.approx(static["charge_C"], rel=1e-5)


def test_velocities_in_steps_and_fields_obey_the_trapezoidal_rule(tmp_path):
    """Newmark's average acceleration makes (u_{n+1} - u_n) / dt = (v_n + v_{n+1}) / 2 at
    every node: the velocities written to fields.h5 (and the tip's step key) satisfy it."""
    from frde.solver.fem.io import read_results

    dt = 0.05
    case = _bilayer(1000.0, ramp_s=0.0, hold_s=4 * dt, increments=4)
    case["dynamics"] = {"scheme": "newmark", "time_step_s": dt, "velocities": True}
    r = solve_case(case, fields_path=tmp_path / "f.h5")
    assert r["status"] == "completed", r["message"]
    f = read_results(tmp_path / "f.h5")
    u, v = f["displacement_mm"], f["node_fields"]["velocity_mm_per_s"]
    assert u.shape == v.shape and len(u) == 5  # t = 0 and four steps
    assert np.abs(v[0]).max() == 0.0 and np.abs(v[1]).max() > 0  # at rest, then moving
    lhs, rhs = (u[1:] - u[:-1]) / dt, 0.5 * (v[1:] + v[:-1])
    assert np.abs(lhs - rhs).max() <= 1e-9 * np.abs(rhs).max()
    tip = [s["tip_vz_mm_per_s"] for s in r["steps"]]
    assert np.allclose(np.diff([s["tip_uz_mm"] for s in r["steps"]]) / dt,
                       0.5 * (np.array(tip[1:]) + tip[:-1]), rtol=1e-9, atol=0)  # fmt: skip


def test_mesh_case_reactions_carry_inertia_momentum_balance(tmp_path):
    """A mesh case (hex20 bar from a gmsh file, clamped at X = 0, a dead force on X = 10
    applied at t = 0): the reported clamp reaction includes inertia, so the momentum
    P_z = sum M v_z (the velocities of fields.h5, the mass built here) obeys Newmark's
    (P_{n+1} - P_n) / dt = ((F + R)_n + (F + R)_{n+1}) / 2 with R the clamp's reaction."""
    from frde.solver.fem.io import read_results
    from mesh_files import faces_on, write_gmsh

    mesh = layered_box(np.linspace(0, 10, 5), np.linspace(0, 1, 2), [("body", [0.0, 1.0])])
    path = write_gmsh(tmp_path / "bar.msh", mesh, {
        "x0": faces_on(mesh, lambda x, y, z: np.isclose(x, 0.0)),
        "x1": faces_on(mesh, lambda x, y, z: np.isclose(x, 10.0)),
    })  # fmt: skip
    F, dt = 1e-4, 2e-3
    case = {
        "problem": "mesh", "geometry": {"mesh_file": str(path)},
        "regions": {"body": {"material": "silicone", "bulk_modulus_MPa": 1.0}},
        "boundary": [{"set": "x0", "fix": ["x", "y", "z"]}, {"set": "x1", "force_N": {"z": F}}],
        "reaction": [{"name": "clamp", "set": "x0", "component": "z"}],
        "loading": {"ramp_s": 0.0, "hold_s": 10 * dt, "increments": 10},
        "dynamics": {"scheme": "newmark", "time_step_s": dt, "velocities": True},
    }  # fmt: skip
    r = solve_case(case, fields_path=tmp_path / "f.h5")
    assert r["status"] == "completed", r["message"]
    f = read_results(tmp_path / "f.h5")
    asm = Assembler(f["mesh"], {"body": MaterialRegion(f["mesh"].regions["body"], preset(
        "silicone"), np.zeros(3))})  # fmt: skip
    (Me,) = element_masses(asm, {"body": RHO_T_MM3})
    m_ab = Me[:, 0 : 3 * 20 : 3, 0 : 3 * 20 : 3]  # the scalar mass of each element
    weights = np.zeros(f["mesh"].n_nodes)
    np.add.at(weights, f["mesh"].cells, m_ab.sum(axis=1))  # sum_a m_ab: the row sums
    P = f["node_fields"]["velocity_mm_per_s"][:, :, 2] @ weights  # (n_steps,) t mm/s
    Pdot = F + np.array([s["clamp_N"] for s in r["steps"]])
    assert abs(P[-1]) > 0 and abs(Pdot).max() > 1e-3 * F  # it moves, inertia matters
    lhs, rhs = np.diff(P) / dt, 0.5 * (Pdot[1:] + Pdot[:-1])
    assert np.abs(lhs - rhs).max() <= 1e-6 * np.abs(rhs).max()


@pytest.mark.slow
def test_maxwell_branches_damp_and_relax_to_the_long_time_answer():
    """Both layers with a Maxwell branch (tau = 0.3 T1; no Rayleigh damping): the history is
    committed per time step, the branches damp the step response and, at 10 T1 >> tau, the
    tip is the relaxed elastic answer (branches = []) within 1 % (0.008 % measured with the
    default exponential branch update, 0.36 % with the first-order shutov one)."""
    f1 = _first_frequency_Hz(_bilayer(1000.0))
    branches = [{"mu_MPa": 0.1, "tau_s": 0.3 / f1}]
    relaxed = solve_case(_bilayer(1000.0))["steps"][-1]["tip_uz_mm"]
    case = _bilayer(1000.0, ramp_s=0.0, hold_s=10.0 / f1, increments=5)
    case.update(active={"branches": branches}, passive={"branches": branches})
    case["dynamics"] = {"rho_inf": 0.0}
    r = solve_case(case)
    assert r["status"] == "completed", r["message"]
    tips = np.array([s["tip_uz_mm"] for s in r["steps"]])
    assert tips[-1] == pytest.approx(relaxed, rel=1e-2)
    assert np.all(np.abs(tips[1:] / relaxed - 1) < 0.5)  # damped: no free ringing about 0
