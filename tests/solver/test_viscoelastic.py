"""Viscoelasticity at the material level: the Maxwell branch (both discrete updates: the
first-order Shutov-Landgraf-Ihlemann one and the second-order exponential one) and the
Arruda-Boyce network against finite differences, the updates against the exact relaxation ODE
at a held stretch and the exact small-strain Maxwell response, and the free equal-biaxial film
in time against the ODE of its homogeneous state (solved here with scipy's solve_ivp: an
independent truth) and the numbers of issue 23."""

from __future__ import annotations

import numpy as np
import pytest
from frde.solver.homogeneous import biaxial_field
from frde.solver.homogeneous_time import film_history, held_stretch_history
from frde.solver.material import FiberDE, preset
from frde.solver.material_terms import (
    ArrudaBoyce,
    Kinematics,
    MaxwellBranch,
    TangentSum,
    _exp_weights,
    interpolation_weight,
    inverse_symmetric,
)
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

RNG = np.random.default_rng(23)
F0 = np.eye(3) + 0.25 * RNG.standard_normal((4, 3, 3))
_B = np.eye(3) + 0.2 * RNG.standard_normal((4, 3, 3))
CV0 = _B @ np.swapaxes(_B, -1, -2)
CV0 = CV0 / np.linalg.det(CV0)[:, None, None] ** (1 / 3)  # a random admissible history
_B = np.eye(3) + 0.2 * RNG.standard_normal((4, 3, 3))
CBN0 = _B @ np.swapaxes(_B, -1, -2)
CBN0 = CBN0 / np.linalg.det(CBN0)[:, None, None] ** (1 / 3)  # a committed Cbar_n
SCHEMES = ["shutov", "exponential"]
PAIRS = [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)]

MU_A = 0.01536  # MPa
RATIO = 26.06 / 15.36  # mu_B / mu_A of the issue ("1.697")
TAU = 1.0  # s


def _k_of_C(C):
    """Kinematics of a symmetric C itself (the terms use C, J, C^-1, I1, I2; not F)."""
    I1 = np.trace(C, axis1=-2, axis2=-1)
    I2 = 0.5 * (I1**2 - (C * C).sum(axis=(-2, -1)))
    E = np.zeros(C.shape[:-1])
    return Kinematics(None, E, C, np.sqrt(np.linalg.det(C)), inverse_symmetric(C), I1, I2)


def _fd_tangent(S_of_C, C, h=1e-6):
    """2 dS/dC by central differences of a symmetric perturbation, (..., 3, 3, 3, 3)."""
    D = np.zeros(C.shape + (3, 3))
    for i, j in PAIRS:
        dC = np.zeros((3, 3))
        dC[i, j] += 0.5 * h
        dC[j, i] += 0.5 * h
        col = 2 * (S_of_C(C + dC) - S_of_C(C - dC)) / (2 * h)
        D[..., i, j] = D[..., j, i] = col
    return D


def _film_material(tau_s=TAU, ratio=RATIO, bulk_ratio=1e5, update="exponential"):
    """Neo-Hookean network mu_A + one branch mu_B, nearly incompressible (K = 1e5 mu_A)."""
    return FiberDE(
        c10=MU_A / 2, c01=0.0, eps_r=4.8, bulk_modulus=bulk_ratio * MU_A,
        branches=((ratio * MU_A, tau_s),), branch_update=update,
    )  # fmt: skip


def _cbar_n(scheme):
    """The committed Cbar_n argument of a branch update (the exponential one needs it)."""
    return CBN0 if scheme == "exponential" else None


# ---------------------------------------------------------------------- the terms
def test_branch_stress_is_twice_its_energy_derivative_at_fixed_Cv():
    term = MaxwellBranch(0.7, 0.5)
    C = Kinematics.of(F0, None).C
    S = term.stress(_k_of_C(C), CV0)
    h = 1e-6
    for i, j in PAIRS:
        dC = np.zeros((3, 3))
        dC[i, j] = dC[j, i] = h
        dW = (term.energy(_k_of_C(C + dC), CV0) - term.energy(_k_of_C(C - dC), CV0)) / (2 * h)
        assert np.allclose(dW, S[:, i, j] * (0.5 if i == j else 1.0), rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("dt_s", [0.0, 1e-4, 0.3, 5.0])
def test_branch_tangent_is_the_derivative_of_the_updated_stress(dt_s, scheme):
    term = MaxwellBranch(0.7, 0.5, scheme)
    C = Kinematics.of(F0, None).C
    k = _k_of_C(C)
    acc = TangentSum(k)
    term.algorithmic(k, CV0, dt_s, acc, Cbar_n=_cbar_n(scheme))
    D = acc.array()
    fd = _fd_tangent(
        lambda Cm: term.algorithmic(_k_of_C(Cm), CV0, dt_s, Cbar_n=_cbar_n(scheme))[0], C
    )
    assert np.abs(D - fd).max() <= 1e-7 * np.abs(D).max()
    # the update's own part is not zero: fixed-Cv tangent differs once dt > 0
    acc0 = TangentSum(k)
    term.add_tangent(k, acc0, term.update(k, CV0, dt_s, Cbar_n=_cbar_n(scheme)))
    assert (np.abs(acc0.array() - D).max() > 1e-5 * np.abs(D).max()) == (dt_s > 0)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_update_is_unimodular_symmetric_and_has_the_right_limits(scheme):
    term = MaxwellBranch(0.7, 0.5, scheme)
    k = Kinematics.of(F0, None)
    cb = _cbar_n(scheme)
    for dt in (0.0, 1e-5, 0.01, 1.0, 1e3):
        Cv = term.update(k, CV0, dt, Cbar_n=cb)
        assert np.allclose(np.linalg.det(Cv), 1.0, rtol=0, atol=1e-13)
        assert np.allclose(Cv, np.swapaxes(Cv, -1, -2), rtol=0, atol=1e-14)
    assert np.allclose(term.update(k, CV0, 0.0, Cbar_n=cb), CV0, rtol=1e-14)
    # dt >> tau: Cv -> Cbar and the branch stress vanishes (it has relaxed)
    Cbar = k.J[:, None, None] ** (-2 / 3) * k.C
    Cv = term.update(k, CV0, 1e9, Cbar_n=cb)
    assert np.allclose(Cv, Cbar, rtol=1e-7)
    s9 = np.abs(term.algorithmic(k, CV0, 1e9, Cbar_n=cb)[0]).max()
    s10 = np.abs(term.algorithmic(k, CV0, 1e10, Cbar_n=cb)[0]).max()
    assert s9 <= 1e-5 * 0.7 and s10 < 0.2 * s9  # decays like tau / dt


def test_exponential_weights_on_both_sides_of_their_series():
    """_exp_weights (series below D = 1e-3) and interpolation_weight (below 0.05) against
    their closed forms in extended precision, and a + b = 1 - e^-D."""
    D = np.array([1e-9, 1e-6, 9.99e-4, 1e-3, 1.001e-3, 0.01, 0.0499, 0.05, 0.0501, 1.0, 50.0])
    c0, a, b = _exp_weights(D)
    x = D.astype(np.longdouble)
    b_ref = (1 - np.exp(-x) * (1 + x)) / x
    ok = D >= 1e-4  # the extended-precision closed form itself cancels below
    assert np.allclose(b[ok], b_ref[ok].astype(float), rtol=1e-12, atol=0)
    assert np.allclose(a + b, -np.expm1(-D), rtol=1e-14) and np.allclose(c0, np.exp(-D))
    g_ref = (x - 2 + np.exp(-x) * (x + 2)) / x**3
    ok = D >= 1e-3
    assert np.allclose(interpolation_weight(D)[ok], g_ref[ok].astype(float), rtol=1e-9)
    assert abs(interpolation_weight(np.array(0.0)) - 1 / 6) < 1e-15


def test_exponential_update_is_exact_for_a_small_strain_maxwell_branch():
    """Small simple shear gamma(t) = g t: the linear Maxwell branch has the viscous strain
    eps_v = g/2 (t - tau (1 - e^-t/tau)) exactly; the exponential update meets it with
    steps of tau (to the O(gamma^2) of finite strain), the first-order one does not."""
    tau, g = 0.5, 1e-6
    t = np.arange(0.0, 6 * tau + 1e-12, tau)
    F = np.broadcast_to(np.eye(3), (len(t), 3, 3)).copy()
    F[:, 0, 1] = g * t
    exact = g / 2 * (t - tau * (1 - np.exp(-t / tau)))
    for update, rel in (("exponential", 1e-5), ("shutov", None)):
        m = FiberDE(c10=0.1, c01=0.0, branches=((0.3, tau),), branch_update=update)
        eps_v = held_stretch_history(m, F, t)[:, 0, 0, 1] / 2  # Cv = I + 2 eps_v
        err = np.abs(eps_v - exact).max() / np.abs(exact).max()
        if rel is not None:
            assert err < rel
        else:
            assert err > 1e-2


def test_arruda_boyce_stress_tangent_and_shear_modulus():
    term = ArrudaBoyce(0.01536, 5.9)
    C = Kinematics.of(F0 + 0.3 * np.eye(3), None).C
    S = term.stress(_k_of_C(C))
    h = 1e-6
    for i, j in PAIRS:
        dC = np.zeros((3, 3))
        dC[i, j] = dC[j, i] = h
        dW = (term.energy(_k_of_C(C + dC)) - term.energy(_k_of_C(C - dC))) / (2 * h)
        assert np.allclose(dW, S[:, i, j] * (0.5 if i == j else 1.0), rtol=1e-6, atol=1e-12)
    acc = TangentSum(_k_of_C(C))
    term.add_tangent(_k_of_C(C), acc)
    D = acc.array()
    fd = _fd_tangent(lambda Cm: term.stress(_k_of_C(Cm)), C)
    assert np.abs(D - fd).max() <= 1e-7 * np.abs(D).max()
    # small simple shear: sigma12 = mu gamma (the initial shear modulus is mu)
    g = 1e-5
    F = np.eye(3)
    F[0, 1] = g
    assert abs(term.stress(Kinematics.of(F, None))[0, 1] / g - 0.01536) <= 1e-9
    # stiffer than neo-Hookean at large stretch (locking), equal as lambda_lock -> inf
    F = np.diag([3.0, 1 / np.sqrt(3), 1 / np.sqrt(3)])
    k = Kinematics.of(F, None)
    nh = MaxwellBranch(0.01536, 1.0).stress(k, np.eye(3))  # neo-Hookean with Cv = I
    assert ArrudaBoyce(0.01536, 3.0).stress(k)[0, 0] > 1.1 * nh[0, 0]
    assert nh[0, 0] < term.stress(k)[0, 0] < 1.1 * nh[0, 0]
    assert np.allclose(ArrudaBoyce(0.01536, 1e4).stress(k), nh, rtol=1e-6)


# ---------------------------------------------------------------------- the material
def test_history_free_path_is_unchanged_and_branches_add_up():
    E = np.array([0.0, 0.0, 3000.0])
    elastic = FiberDE(c10=0.1, c01=0.01, eps_r=3.0)
    visco = FiberDE(c10=0.1, c01=0.01, eps_r=3.0, branches=((0.05, 0.4), (0.02, 7.0)))
    S0, D0 = elastic.pk2_and_tangent(F0, E)
    S1, D1 = visco.pk2_and_tangent(F0, E)  # no history: relaxed branches, the same arrays
    assert np.array_equal(S0, S1) and np.array_equal(D0, D1)
    assert visco.history_slots == 3  # two Cv and Cbar_n (the exponential update)
    H = np.stack([CV0, np.linalg.inv(CV0), CBN0], axis=1)  # (4, 3, 3, 3)
    dt = 0.2
    S, D, Hn = visco.pk2_and_tangent(F0, E, history=H, dt_s=dt)
    assert Hn.shape == (4, 3, 3, 3)
    k = Kinematics.of(F0, E)
    assert np.allclose(Hn[:, 2], k.J[:, None, None] ** (-2 / 3) * k.C, rtol=1e-14)
    Sb = sum(
        b.algorithmic(k, H[:, i], dt, Cbar_n=CBN0)[0] for i, b in enumerate(visco.branch_terms)
    )
    assert np.allclose(S, S0 + Sb, rtol=1e-13, atol=1e-15)

    def S_of_C(Cm):  # the full algorithmic stress with the field, as a function of C
        w, v = np.linalg.eigh(Cm)
        U = v @ (np.sqrt(w)[..., None] * np.swapaxes(v, -1, -2))
        return visco.pk2_and_tangent(U, E, history=H, dt_s=dt, tangent=False)[0]

    w, v = np.linalg.eigh(k.C)
    U = v @ (np.sqrt(w)[..., None] * np.swapaxes(v, -1, -2))  # same C as F0
    D_U = visco.pk2_and_tangent(U, E, history=H, dt_s=dt)[1]
    assert np.abs(D_U - _fd_tangent(S_of_C, k.C)).max() <= 1e-6 * np.abs(D_U).max()
    out = visco.coupled(F0, E, history=H, dt_s=dt)
    assert np.allclose(out["S"], S) and np.allclose(out["history"], Hn)
    # the stored energy at the updated history: its derivative is the algorithmic stress
    W = visco.energy(F0, E, history=Hn)
    assert np.all(np.isfinite(W))


def test_bad_branches_name_the_field():
    with pytest.raises(ValueError, match=r"branches\[1\]\.tau_s \(= -1.0\) must be > 0"):
        FiberDE(c10=0.1, c01=0.0, branches=((0.1, 1.0), (0.1, -1.0)))
    with pytest.raises(ValueError, match=r"branches\[0\]\.mu_MPa"):
        FiberDE(c10=0.1, c01=0.0, branches=((-0.1, 1.0),))
    with pytest.raises(ValueError, match=r"branches\[0\] must be a pair"):
        FiberDE(c10=0.1, c01=0.0, branches=((0.1,),))
    with pytest.raises(ValueError, match="dt_s"):
        FiberDE(c10=0.1, c01=0.0, branches=((0.1, 1.0),)).pk2_and_tangent(
            np.eye(3), history=np.eye(3)[None], dt_s=-1.0
        )


def test_vhb4910_preset_and_vhb4905_unchanged():
    m = preset("vhb4910")
    assert m.branches == ((0.02606, 0.6074), (0.02653, 6.56), (0.01083, 61.25))
    assert m.lambda_lock == 5.9 and m.eps_r == 4.8
    assert abs(m.shear_modulus - 0.01536) < 1e-15
    assert abs(m.instantaneous_shear_modulus - (0.01536 + 0.02606 + 0.02653 + 0.01083)) < 1e-15
    assert [type(t).__name__ for t in m.mechanical_terms] == ["ArrudaBoyce", "VolumePenalty"]
    old = preset("vhb4905")
    assert (old.c10, old.c01, old.eps_r, old.branches, old.lambda_lock) == (
        0.016, 0.0073, 4.7, (), None
    )  # fmt: skip


# ---------------------------------------------------------------------- relaxation
def _z_exact(t_s, z0, tau_s):
    sol = solve_ivp(
        lambda _t, z: (1 - z**3) / (3 * tau_s), (0, t_s[-1]), [z0], t_eval=t_s,
        rtol=1e-12, atol=1e-14,
    )  # fmt: skip
    return sol.y[0]


@pytest.mark.parametrize("scheme", SCHEMES)
def test_relaxation_at_held_equal_biaxial_stretch_follows_the_exact_ode(scheme):
    """Incompressible equal-biaxial F = diag(l, l, l^-2) held from t = 0: z = (xi/l)^2 with
    Cv = diag(xi^2, xi^2, xi^-4) obeys dz/dt = (1 - z^3)/(3 tau); the Shutov update is first
    order, the exponential one second order (its rate lambda_n is that of the step's start)."""
    lam, tau = 1.4, 0.8
    m = FiberDE(c10=0.1, c01=0.0, branches=((0.3, tau),), branch_update=scheme)
    F = np.diag([lam, lam, lam**-2])
    errs = []
    for n in (40, 80, 160):
        t = np.linspace(0.0, 3 * tau, n + 1)
        Cv = held_stretch_history(m, F, t)[:, 0]
        assert np.allclose(Cv[:, 0, 1], 0.0) and np.allclose(Cv[:, 0, 0], Cv[:, 1, 1])
        assert np.allclose(Cv[:, 2, 2], Cv[:, 0, 0] ** -2, rtol=1e-12)
        z = Cv[:, 0, 0] / lam**2
        errs.append(np.abs(z - _z_exact(t, lam**-2, tau)).max())
    if scheme == "shutov":
        assert errs[-1] < 3e-3
        # first order: halving dt halves the error
        assert 1.8 < errs[0] / errs[1] < 2.2 and 1.8 < errs[1] / errs[2] < 2.2
    else:
        assert errs[-1] < 5e-6
        # second order: halving dt quarters the error
        assert 3.6 < errs[0] / errs[1] < 4.4 and 3.6 < errs[1] / errs[2] < 4.4


# ---------------------------------------------------------------------- the film
def _film_residual(lam, w, e, r):
    """Free incompressible equal-biaxial film, normalised by mu_A: sigma11 - sigma33 of the
    network and the branch (elastic stretch l/xi, w = xi^2) minus the Maxwell stress e^2 l^4
    (e = E sqrt(eps/mu_A), true field E l^2)."""
    return (lam**2 - lam**-4) + r * (lam**2 / w - w**2 / lam**4) - e**2 * lam**4


def _film_stretch(w, e, r):
    """The stable root: the first sign change from below of the residual in l."""
    ls = np.linspace(0.9, 3.0, 4001)
    v = _film_residual(ls, w, e, r)
    i = np.flatnonzero((v[:-1] < 0) & (v[1:] >= 0))[0]
    return brentq(_film_residual, ls[i], ls[i + 1], args=(w, e, r), xtol=1e-15, rtol=1e-15)


def _film_ode(times_s, e, r=RATIO, tau_s=TAU):
    """In-plane stretch of the film at ``times_s`` from dw/dt = (l^2 - w^3/l^4)/(3 tau)."""

    def rhs(_t, y):
        lam = _film_stretch(y[0], e, r)
        return [(lam**2 - y[0] ** 3 / lam**4) / (3 * tau_s)]

    sol = solve_ivp(rhs, (0, times_s[-1]), [1.0], t_eval=times_s, rtol=1e-11, atol=1e-13)
    return np.array([_film_stretch(w, e, r) for w in sol.y[0]])


def test_film_ode_reproduces_the_numbers_of_the_issue():
    t = np.array([0.0, 1.0, 5.0, 10.0])
    lam = _film_ode(t, 0.5)
    assert np.allclose(lam, [1.0169401, 1.0267960, 1.0468926, 1.0538690], rtol=0, atol=1e-7)
    assert abs(brentq(_film_residual, 1.01, 1.5, args=(1.0, 0.5, 0.0)) - 1.0559773) < 1e-7


@pytest.mark.parametrize("scheme", SCHEMES)
def test_film_creep_of_the_discrete_update_converges_to_the_ode(scheme):
    mat = _film_material(update=scheme)
    E = 0.5 * np.sqrt(MU_A / mat.eps)
    probe = np.array([0.0, 1.0, 5.0, 10.0])
    ref = _film_ode(probe, 0.5)
    runs = {}
    n1, n2 = (25, 50) if scheme == "shutov" else (5, 10)  # steps per tau
    for n in (n1, n2):
        t = np.linspace(0.0, 10.0, 10 * n + 1)
        res = film_history(mat, t, E)
        assert res.status == "completed"
        runs[n] = np.interp(probe, res.time_s, res.stretch)
        # the branch's viscous stretch creeps towards the network stretch, never beyond
        assert np.all(np.diff(res.viscous_stretch[:, 0]) > 0)
        assert np.all(res.viscous_stretch[:, 0] < res.stretch)
    e1, e2 = np.abs(runs[n1] - ref), np.abs(runs[n2] - ref)
    assert e2[0] < 3e-7  # 0+: no time error, only the K = 1e5 mu compressibility
    if scheme == "shutov":
        assert e2.max() < 6e-5 and 1.7 < e1[1:].max() / e2[1:].max() < 2.3  # first order
        richardson = 2 * runs[n2] - runs[n1]
        assert np.abs(richardson - ref).max() < 1e-6
    else:  # second order: 10 steps per tau within 4e-6, a quarter of 5 steps per tau's
        assert e2.max() < 4e-6 and 3.5 < e1[1:].max() / e2[1:].max() < 4.7
        richardson = (4 * runs[n2] - runs[n1]) / 3
        assert np.abs(richardson - ref).max() < 3e-7
    assert np.allclose(richardson, [1.0169401, 1.0267960, 1.0468926, 1.0538690], atol=1.2e-6)


@pytest.mark.parametrize("limit", ["tau_to_zero", "tau_to_infinity"])
def test_film_limits_are_the_two_elastic_answers(limit):
    tau = 1e-9 if limit == "tau_to_zero" else 1e12
    mat = _film_material(tau_s=tau, bulk_ratio=100.0)
    mu = MU_A if limit == "tau_to_zero" else MU_A * (1 + RATIO)
    elastic = FiberDE(c10=mu / 2, c01=0.0, eps_r=4.8, bulk_modulus=100.0 * MU_A)
    E = 0.5 * np.sqrt(MU_A / mat.eps)
    res = film_history(mat, [0.0, 0.5, 1.0, 2.0], E)
    lam_elastic = brentq(lambda x: biaxial_field(elastic, x)[0][0] - E, 1.0001, 1.3, xtol=1e-14)
    if limit == "tau_to_zero":  # relaxed after the first step (0+ is still instantaneous)
        assert np.allclose(res.stretch[1:], lam_elastic, rtol=0, atol=1e-9)
    else:
        assert np.allclose(res.stretch, lam_elastic, rtol=0, atol=1e-9)


def _fold_time_ode(e, r=RATIO, tau_s=TAU):
    """Time at which the creeping film reaches its fold: w grows by dw/dt = g(w, l(w)); the
    fold is where w(l) (unique for each l) has its maximum w*. Integrated in l, as
    dt/dl = (dw/dl) / g with dw/dl = -(dR/dl)/(dR/dw), from the 0+ state to the fold."""

    def w_of(lam):
        return brentq(lambda w: _film_residual(lam, w, e, r), 1e-6, 1e6, xtol=1e-15, rtol=1e-15)

    lam0 = _film_stretch(1.0, e, r)
    fold = minimize_scalar(lambda x: -w_of(x), bounds=(lam0, 3.0), method="bounded",
                           options={"xatol": 1e-12})  # fmt: skip
    lam_star = fold.x

    def dtdl(lam, _y):
        w = w_of(lam)
        dRdl = 2 * lam + 4 * lam**-5 + r * (2 * lam / w + 4 * w**2 / lam**5) - 4 * e**2 * lam**3
        dRdw = r * (-(lam**2) / w**2 - 2 * w / lam**4)
        return [(-dRdl / dRdw) / ((lam**2 - w**3 / lam**4) / (3 * tau_s))]

    sol = solve_ivp(dtdl, (lam0, lam_star), [0.0], rtol=1e-11, atol=1e-12)
    return sol.y[0, -1], lam_star


@pytest.mark.parametrize("scheme", SCHEMES)
def test_delayed_pull_in_time_matches_the_ode(scheme):
    mat = _film_material(update=scheme)
    E = 0.8 * np.sqrt(MU_A / mat.eps)
    t_fold, lam_star = _fold_time_ode(0.8)
    assert 2.0 < t_fold < 10.0  # "after a few tau"
    times = {}
    for n in (25, 50) if scheme == "shutov" else (5, 10):
        res = film_history(mat, np.linspace(0.0, 20.0, 20 * n + 1), E, min_step_s=1e-4)
        assert res.status == "limit_point" and "fold in time" in res.message
        times[n] = res.limit_time_s
        assert res.stiffness_MPa[-1] < 0.1 * res.stiffness_MPa[0]
        assert abs(res.stretch[-1] - lam_star) < 0.05
    if scheme == "shutov":
        assert abs(times[50] - t_fold) < 0.01 * t_fold
        assert abs(2 * times[50] - times[25] - t_fold) < 2e-3 * t_fold
    else:  # 5 and 10 steps per tau
        assert abs(times[5] - t_fold) < 2.5e-3 * t_fold
        assert abs(times[10] - t_fold) < 1e-3 * t_fold


# ---------------------------------------------------------------------- case fields
def test_case_fields_branches_and_their_errors():
    from frde.solver.case import CaseError, MaterialSpec, parse_case

    base = {"problem": "pure_shear", "material": {"material": "vhb4910"}}
    with pytest.raises(CaseError, match=r"material\.branches: the pure_shear problem cannot"):
        parse_case(base)
    relaxed = parse_case({**base, "material": {"material": "vhb4910", "branches": []}})
    mat = relaxed.material.build()
    assert mat.branches == () and mat.lambda_lock == 5.9
    bad = {"material": "silicone", "branches": [{"mu_MPa": 0.02, "tau_s": -1.0}]}
    with pytest.raises(CaseError) as err:
        parse_case({**base, "material": bad})
    assert err.value.errors[0]["field"] == "material.branches.0.tau_s"
    assert "greater than 0" in err.value.errors[0]["message"]
    custom = {"material": "silicone", "branches": [{"mu_MPa": 0.02, "tau_s": 3.0}]}
    assert MaterialSpec(**custom).build().branches == ((0.02, 3.0),)
    film = {"problem": "film", "material": {"material": "vhb4910"}}
    with pytest.raises(CaseError, match=r"material\.branches: .* give time, loading\.ramp_s"):
        parse_case(film)
    timed = parse_case({**film, "loading": {"ramp_s": 0.0, "hold_s": 10.0}})
    assert timed.material.build().has_history
    assert MaterialSpec(material="silicone").build().branches == ()
