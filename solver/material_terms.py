"""The terms of the fibre-reinforced dielectric-elastomer energy, each with its own energy,
stress and tangent, that ``solver.material.FiberDE`` adds up.

Energy per reference volume, MPa (= N/mm^2 = mJ/mm^3), as a function of C = F^T F and the
nominal field E (V/mm, E = -Grad phi in the reference configuration)::

    MooneyRivlin     C10 (I1b - 3) + C01 (I2b - 3)                      isochoric invariants
    FiberFamilies    sum_f k1/(2 k2) [exp(k2 (I_f - 1)^2) - 1], I_f > 1  tension only, total C
    VolumePenalty    K/2 (J - 1)^2
    IdealDielectric  -eps/2 J C^-1 : (E (x) E)                          the electric part

Every term gives ``energy(k)`` (...,), ``stress(k)`` S = 2 dW/dC (..., 3, 3) and adds its
tangent 2 dS/dC to a ``TangentSum``. The tangents of most terms share the structure
2 X (x) C^-1 + 2 C^-1 (x) Y + s (C^-1_ik C^-1_jl + C^-1_il C^-1_jk): a term adds its X, Y, s
(3x3 and scalar fields, cheap) and only terms of other shapes add a 4th-order array, so the
sum is formed in one pass over the 81 components. ``IdealDielectric`` also gives the
electric derivatives: the nominal electric displacement D0 = -dW/dE, the coupling dS/dE and
the permittivity dD0/dE. ``k`` is the ``Kinematics`` of one batch of states: leading axes of
F and E broadcast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SWITCH_ROUNDOFF = 1e-12
"""Below the fibre switch I_f = 1 by less than this (round-off), the tangent already takes the
tension branch: an unstretched fibre (a flat start, where I_f = 1 up to round-off) then
stiffens the first Newton step. Energy and stress are unchanged (dpsi/dI_f = 0 at I_f = 1)."""

I3 = np.eye(3)
_II_MINUS_ISYM = I3[:, :, None, None] * I3[None, None, :, :] - 0.5 * (
    I3[:, None, :, None] * I3[None, :, None, :] + I3[:, None, None, :] * I3[None, :, :, None]
)
"""I (x) I - I^sym, the constant 4th-order tensor of the C01 term's second derivative."""


def outer(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(A (x) B)_ijkl = A_ij B_kl for batches of 3x3 tensors."""
    return A[..., :, :, None, None] * B[..., None, None, :, :]


def inverse_symmetric(C: np.ndarray) -> np.ndarray:
    """Inverse of a batch of symmetric 3x3 matrices by cofactors (faster than a batched LU)."""
    c00, c01, c02 = C[..., 0, 0], C[..., 0, 1], C[..., 0, 2]
    c11, c12, c22 = C[..., 1, 1], C[..., 1, 2], C[..., 2, 2]
    a00 = c11 * c22 - c12 * c12
    a01 = c02 * c12 - c01 * c22
    a02 = c01 * c12 - c02 * c11
    a11 = c00 * c22 - c02 * c02
    a12 = c01 * c02 - c00 * c12
    a22 = c00 * c11 - c01 * c01
    det = c00 * a00 + c01 * a01 + c02 * a02
    adj = np.stack([a00, a01, a02, a01, a11, a12, a02, a12, a22], axis=-1)
    return (adj / det[..., None]).reshape(C.shape)


@dataclass
class Kinematics:
    """What every term needs of one batch of states: F (..., 3, 3), the nominal field E
    (..., 3) in V/mm, C = F^T F, J = det F, C^-1 and the invariants I1, I2 (...,)."""

    F: np.ndarray
    E: np.ndarray
    C: np.ndarray
    J: np.ndarray
    Ci: np.ndarray
    I1: np.ndarray
    I2: np.ndarray

    @classmethod
    def of(cls, F: np.ndarray, E: np.ndarray | None, J: np.ndarray | None = None) -> Kinematics:
        """The kinematics of F and E; ``J``: det F of that F when the caller has it already
        (``np.linalg.det(F)`` of the same array: the same numbers), else computed here."""
        F = np.asarray(F, dtype=float)
        if F.shape[-2:] != (3, 3):
            raise ValueError(f"F must have shape (..., 3, 3), got {F.shape}")
        E = np.zeros(3) if E is None else np.asarray(E, dtype=float)
        if E.shape[-1:] != (3,):
            raise ValueError(f"E must have shape (..., 3), got {E.shape}")
        shape = np.broadcast_shapes(F.shape[:-2], E.shape[:-1])
        F = np.broadcast_to(F, shape + (3, 3))
        E = np.broadcast_to(E, shape + (3,))
        C = np.swapaxes(F, -1, -2) @ F
        I1 = np.trace(C, axis1=-2, axis2=-1)
        I2 = 0.5 * (I1**2 - (C * C).sum(axis=(-2, -1)))  # tr(C C) of the symmetric C
        if J is None or np.shape(J) != shape:
            J = np.linalg.det(F)
        return cls(F, E, C, J, inverse_symmetric(C), I1, I2)

    def expand(self, a: np.ndarray) -> np.ndarray:
        """A (...,) field as (..., 1, 1), to scale 3x3 tensors."""
        return a[..., None, None]


class TangentSum:
    """Accumulates 2 dS/dC = 2 X (x) C^-1 + 2 C^-1 (x) Y + s (C^-1_ik C^-1_jl + C^-1_il
    C^-1_jk) + (4th-order arrays the terms add with ``add_dense``), MPa."""

    def __init__(self, k: Kinematics):
        self.k = k
        self.X: np.ndarray | float = 0.0
        self.Y: np.ndarray | float = 0.0
        self.s: np.ndarray | float = 0.0
        self._dense: list = []

    def add_dense(self, add) -> None:
        """``add(D)`` adds a 4th-order contribution into D (..., 3, 3, 3, 3) in place."""
        self._dense.append(add)

    def array(self) -> np.ndarray:
        """The sum, (..., 3, 3, 3, 3)."""
        Ci = self.k.Ci
        shape = Ci.shape
        D = outer(np.broadcast_to(2 * self.X, shape), Ci)
        D += outer(Ci, np.broadcast_to(2 * self.Y, shape))
        # s (Ci_ik Ci_jl + Ci_il Ci_jk): the second product is the first with k <-> l
        sC = np.broadcast_to(self.s, shape[:-2])[..., None, None] * Ci
        t = sC[..., :, None, :, None] * Ci[..., None, :, None, :]
        D += t
        D += np.swapaxes(t, -1, -2)
        for add in self._dense:
            add(D)
        return D


@dataclass(frozen=True)
class MooneyRivlin:
    """C10 (I1b - 3) + C01 (I2b - 3) with I1b = J^-2/3 I1, I2b = J^-4/3 I2 (MPa)."""

    c10: float
    c01: float

    def energy(self, k: Kinematics) -> np.ndarray:
        return self.c10 * (k.J ** (-2 / 3) * k.I1 - 3) + self.c01 * (k.J ** (-4 / 3) * k.I2 - 3)

    def _parts(self, k: Kinematics):
        # dI1b/dC = J^-2/3 (I - I1/3 C^-1), dI2b/dC = J^-4/3 (I1 I - C - 2/3 I2 C^-1)
        I1e, I2e = k.expand(k.I1), k.expand(k.I2)
        G1 = I3 - I1e / 3 * k.Ci
        G2 = I1e * I3 - k.C - 2 / 3 * I2e * k.Ci
        a1 = 2 * self.c10 * k.expand(k.J ** (-2 / 3))
        a2 = 2 * self.c01 * k.expand(k.J ** (-4 / 3))
        return G1, G2, a1, a2

    def stress(self, k: Kinematics) -> np.ndarray:
        G1, G2, a1, a2 = self._parts(k)
        return a1 * G1 + a2 * G2

    def add_tangent(self, k: Kinematics, t: TangentSum) -> None:
        G1, G2, a1, a2 = self._parts(k)
        I1e, I2e = k.expand(k.I1), k.expand(k.I2)
        Ib = np.broadcast_to(I3, k.C.shape)
        t.X = t.X - a1 / 3 * G1 - 2 / 3 * a2 * G2
        t.Y = t.Y - a1 / 3 * Ib - 2 / 3 * a2 * (I1e * Ib - k.C)
        t.s = t.s + (a1 * I1e / 3 + 2 / 3 * a2 * I2e)[..., 0, 0]
        if self.c01:
            t.add_dense(lambda D: D.__iadd__((2 * a2)[..., None, None] * _II_MINUS_ISYM))


@dataclass(frozen=True)
class FiberFamilies:
    """sum over the families A_f (unit reference directions, (n, 3)) of
    k1/(2 k2) [exp(k2 (I_f - 1)^2) - 1] where I_f = A_f . C A_f > 1 (tension only), MPa."""

    k1: float | np.ndarray
    k2: float
    directions: tuple[tuple[float, float, float], ...] | np.ndarray

    def _dyads(self) -> list[np.ndarray]:
        """A (x) A per family: (3, 3), or (..., 3, 3) for a fibre layout (directions
        (..., n_families, 3) per point, k1 then (...) too)."""
        d = self.directions
        if isinstance(d, np.ndarray) and d.ndim > 2:
            return [d[..., f, :, None] * d[..., f, None, :] for f in range(d.shape[-2])]
        return [np.outer(A, A) for A in d]

    def _families(self, k: Kinematics):
        """Per family: (A (x) A, I_f - 1, dpsi/dI_f, d2psi/dI_f2); dpsi/dI_f is zero where
        I_f <= 1, d2psi/dI_f2 where I_f < 1 - SWITCH_ROUNDOFF (the tension side's value at
        the kink: both one-sided derivatives are valid there, and the tension side makes the
        first Newton step from an unstretched state see the fibres it is about to stretch)."""
        out = []
        for AA in self._dyads():
            x = (k.C * AA).sum(axis=(-2, -1)) - 1.0
            ex = np.exp(self.k2 * x**2)
            d1 = np.where(x > 0.0, self.k1 * x * ex, 0.0)
            d2 = np.where(x > -SWITCH_ROUNDOFF, self.k1 * ex * (1.0 + 2.0 * self.k2 * x**2), 0.0)
            out.append((AA, x, d1, d2))
        return out

    def energy(self, k: Kinematics) -> np.ndarray:
        W = np.zeros(k.J.shape)
        for _AA, x, _d1, _d2 in self._families(k):
            W = W + np.where(x > 0, self.k1 / (2 * self.k2) * np.expm1(self.k2 * x**2), 0.0)
        return W

    def stress(self, k: Kinematics) -> np.ndarray:
        S = np.zeros(k.C.shape)
        for AA, _x, d1, _d2 in self._families(k):
            S = S + 2 * d1[..., None, None] * AA
        return S

    def add_tangent(self, k: Kinematics, t: TangentSum) -> None:
        for AA, _x, _d1, d2 in self._families(k):
            t.add_dense(lambda D, AA=AA, d2=d2: D.__iadd__(
                (4 * d2)[..., None, None, None, None] * outer(AA, AA)))  # fmt: skip


@dataclass(frozen=True)
class VolumePenalty:
    """K/2 (J - 1)^2, MPa (K the bulk modulus)."""

    bulk: float

    def energy(self, k: Kinematics) -> np.ndarray:
        return 0.5 * self.bulk * (k.J - 1.0) ** 2

    def stress(self, k: Kinematics) -> np.ndarray:
        Je = k.expand(k.J)
        return self.bulk * Je * (Je - 1) * k.Ci

    def add_tangent(self, k: Kinematics, t: TangentSum) -> None:
        Je = k.expand(k.J)
        vol = self.bulk * Je
        t.X = t.X + vol * (2 * Je - 1) / 2 * k.Ci
        t.s = t.s - (vol * (Je - 1))[..., 0, 0]


@dataclass(frozen=True)
class IdealDielectric:
    """-eps/2 J C^-1 : (E (x) E), MPa, for the permittivity eps = eps_r eps0 (MPa mm^2/V^2)
    and the nominal field E (V/mm). Its electric derivatives: ``displacement`` D0 = -dW/dE =
    eps J C^-1 E (..., 3) in MPa mm/V (= mC/mm^2), ``coupling`` dS/dE (..., 3, 3, 3) and
    ``permittivity`` dD0/dE = eps J C^-1 (..., 3, 3)."""

    eps: float

    @staticmethod
    def _b(k: Kinematics):
        b = (k.Ci @ k.E[..., None])[..., 0]  # C^-1 E
        return b, (k.E * b).sum(axis=-1)

    def energy(self, k: Kinematics) -> np.ndarray:
        _b, q = self._b(k)
        return -0.5 * self.eps * k.J * q

    def stress(self, k: Kinematics) -> np.ndarray:
        # -eps J [1/2 (E . C^-1 E) C^-1 - (C^-1 E) (x) (C^-1 E)]
        b, q = self._b(k)
        bb = b[..., :, None] * b[..., None, :]
        return -self.eps * k.expand(k.J) * (0.5 * k.expand(q) * k.Ci - bb)

    def add_tangent(self, k: Kinematics, t: TangentSum) -> None:
        if not np.any(k.E):
            return
        b, q = self._b(k)
        qe = k.expand(q)
        bb = b[..., :, None] * b[..., None, :]
        elJ = self.eps * k.expand(k.J)
        t.X = t.X - elJ / 2 * (0.5 * qe * k.Ci - bb)
        t.Y = t.Y + elJ / 2 * bb
        t.s = t.s + (elJ * qe / 2)[..., 0, 0]

        def add(D):
            # -elJ/2 (Ci_ik b_j b_l + Ci_il b_j b_k + b_i Ci_jk b_l + b_i Ci_jl b_k), doubled
            tt = (-elJ * k.Ci)[..., :, None, :, None] * bb[..., None, :, None, :]
            D += tt
            D += np.swapaxes(tt, -1, -2)
            tt = np.swapaxes(tt, -4, -3)
            D += tt
            D += np.swapaxes(tt, -1, -2)

        t.add_dense(add)

    def displacement(self, k: Kinematics) -> np.ndarray:
        """D0 = eps J C^-1 E, (..., 3), MPa mm/V (= mC/mm^2)."""
        b, _q = self._b(k)
        return self.eps * k.J[..., None] * b

    def coupling(self, k: Kinematics) -> np.ndarray:
        """dS_IJ/dE_K = -eps J [b_K C^-1_IJ - C^-1_IK b_J - b_I C^-1_JK], (..., 3, 3, 3)."""
        b, _q = self._b(k)
        Ci = k.Ci
        out = b[..., None, None, :] * Ci[..., :, :, None]
        out -= Ci[..., :, None, :] * b[..., None, :, None]
        out -= b[..., :, None, None] * Ci[..., None, :, :]
        return -self.eps * k.J[..., None, None, None] * out

    def permittivity(self, k: Kinematics) -> np.ndarray:
        """dD0/dE = eps J C^-1, (..., 3, 3), MPa mm^2/V^2."""
        return self.eps * k.expand(k.J) * k.Ci


# ---------------------------------------------------------------------- Arruda-Boyce
AB_SERIES = (1 / 2, 1 / 20, 11 / 1050, 19 / 7000, 519 / 673750)
"""The five coefficients of the Arruda-Boyce series sum_i c_i / lambda_L^(2i-2) (I1b^i - 3^i)."""


@dataclass(frozen=True)
class ArrudaBoyce:
    """Eight-chain (Arruda-Boyce) network on the isochoric I1b, five-term series, MPa:
    mu_s sum_i c_i / lambda_lock^(2i-2) (I1b^i - 3^i), with mu_s chosen so that the initial
    shear modulus is ``mu`` (MPa); ``lambda_lock`` (-) is the chain locking stretch."""

    mu: float
    lambda_lock: float

    def _coefficients(self) -> list[float]:
        n = self.lambda_lock**2
        raw = [c / n**i for i, c in enumerate(AB_SERIES)]
        # initial shear modulus of sum_i a_i (I1b^i - 3^i) is 2 sum_i i a_i 3^(i-1)
        scale = self.mu / (2 * sum((i + 1) * a * 3**i for i, a in enumerate(raw)))
        return [scale * a for a in raw]

    def _derivatives(self, k: Kinematics):
        """I1b, dW/dI1b, d2W/dI1b2 (...,)."""
        I1b = k.J ** (-2 / 3) * k.I1
        a = self._coefficients()
        d1 = sum((i + 1) * ai * I1b**i for i, ai in enumerate(a))
        d2 = sum((i + 1) * i * ai * I1b ** (i - 1) for i, ai in enumerate(a) if i)
        return I1b, d1, d2

    def energy(self, k: Kinematics) -> np.ndarray:
        I1b = k.J ** (-2 / 3) * k.I1
        return sum(
            ai * (I1b ** (i + 1) - 3 ** (i + 1)) for i, ai in enumerate(self._coefficients())
        )

    def stress(self, k: Kinematics) -> np.ndarray:
        _I1b, d1, _d2 = self._derivatives(k)
        return MooneyRivlin(1.0, 0.0).stress(k) * k.expand(d1)

    def add_tangent(self, k: Kinematics, t: TangentSum) -> None:
        _I1b, d1, d2 = self._derivatives(k)
        # the c10 term with c10 -> dW/dI1b, plus 4 d2W/dI1b2 (dI1b/dC) (x) (dI1b/dC)
        G1, _G2, a1, _a2 = MooneyRivlin(1.0, 0.0)._parts(k)
        a1 = a1 * k.expand(d1)
        I1e = k.expand(k.I1)
        t.X = t.X - a1 / 3 * G1
        t.Y = t.Y - a1 / 3 * np.broadcast_to(I3, k.C.shape)
        t.s = t.s + (a1 * I1e / 3)[..., 0, 0]
        g = k.expand(k.J ** (-2 / 3)) * G1
        t.add_dense(lambda D: D.__iadd__((4 * d2)[..., None, None, None, None] * outer(g, g)))


# ---------------------------------------------------------------------- Maxwell branch
def det_symmetric(A: np.ndarray) -> np.ndarray:
    """Determinant of a batch of 3x3 matrices, (...,)."""
    return (
        A[..., 0, 0] * (A[..., 1, 1] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 1])
        - A[..., 0, 1] * (A[..., 1, 0] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 0])
        + A[..., 0, 2] * (A[..., 1, 0] * A[..., 2, 1] - A[..., 1, 1] * A[..., 2, 0])
    )


def _box_sym(A: np.ndarray) -> np.ndarray:
    """1/2 (A_ik A_jl + A_il A_jk), (..., 3, 3, 3, 3)."""
    t = A[..., :, None, :, None] * A[..., None, :, None, :]
    return 0.5 * (t + np.swapaxes(t, -1, -2))


UPDATES = ("exponential", "shutov")
"""The discrete updates of a Maxwell branch (``MaxwellBranch.scheme``)."""


def _exp_weights(D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(c0, a, b) = (e^-D, int_0^1 e^-D(1-s) s ds, int_0^1 e^-D(1-s) (1-s) ds) * D: the
    weights of Cv_n, Cbar_{n+1} and Cbar_n in the exponential update (D = dt lambda_n >= 0;
    b by its series below 1e-3, where the closed form cancels)."""
    c0 = np.exp(-D)
    one = -np.expm1(-D)  # 1 - e^-D
    Ds = np.maximum(D, 1e-3)
    b = np.where(
        D < 1e-3, D * (0.5 - D * (1 / 3 - D * (1 / 8 - D / 30))), (one - Ds * np.exp(-Ds)) / Ds
    )
    return c0, one - b, b


def interpolation_weight(D: np.ndarray) -> np.ndarray:
    """g(D) = int_0^1 e^-Du u (1 - u) du (1/6 at D = 0, ~ 1/D^2 for D >> 1): the weight of
    the quadratic part of Cbar(t) over a step in the exponential update (step control)."""
    D = np.asarray(D, dtype=float)
    Ds = np.maximum(D, 0.05)
    return np.where(
        D < 0.05,
        1 / 6 - D * (1 / 12 - D * (1 / 40 - D * (1 / 180 - D / 1008))),
        (Ds - 2 + np.exp(-Ds) * (Ds + 2)) / Ds**3,
    )


@dataclass(frozen=True)
class MaxwellBranch:
    """A non-equilibrium neo-Hookean branch on the isochoric C, MPa:
    psi_B = mu/2 (tr(Cbar Cv^-1) - 3), Cbar = J^-2/3 C, with the internal variable Cv
    (symmetric, det Cv = 1, (..., 3, 3)) and the relaxation time ``tau`` (s).

    Evolution (Shutov, Landgraf & Ihlemann 2013): dCv/dt = (Cbar - tr(Cbar Cv^-1)/3 Cv)/tau.
    It keeps det Cv = 1, so its solution is Cv(t) = unimodular(Cv_n + int w(s) Cbar(s) ds/tau),
    unimodular(A) = det(A)^-1/3 A, with a positive scalar weight w. Two discrete updates
    (``scheme``), both explicit in Cbar of the new step (the algorithmic stress depends on
    C_{n+1} and the history only) and both exactly unimodular:

    - "shutov" (theirs, first order): Cv_{n+1} = unimodular(Cv_n + dt/tau Cbar_{n+1});
    - "exponential" (second order): w(s) = exp(lambda_n (s - t_n)) with the rate
      lambda_n = tr(Cbar_n Cv_n^-1)/(3 tau) of the committed state and Cbar linear in time
      over the step, Cv_{n+1} = unimodular(e^-D Cv_n + (a Cbar_{n+1} + b Cbar_n)/r),
      r = lambda_n tau, D = r dt/tau, a and b of ``_exp_weights``. It needs Cbar_n (the
      ``Cbar_n`` argument) and is exact for the small-strain Maxwell branch under a strain
      linear in time over the step.

    ``energy``/``stress``/``add_tangent`` take the fixed Cv (the stored energy, its
    derivative S = 2 dpsi/dC and 2 dS/dC at fixed Cv); ``update`` is the step;
    ``algorithmic`` gives the updated stress and adds the consistent tangent
    2 dS_{n+1}/dC_{n+1} at fixed history (the fixed-Cv part plus the part through Cv_{n+1})."""

    mu: float
    tau: float
    scheme: str = "shutov"

    def __post_init__(self) -> None:
        if self.scheme not in UPDATES:
            raise ValueError(f"scheme must be one of {UPDATES}, got {self.scheme!r}")

    @staticmethod
    def _a(k: Kinematics) -> np.ndarray:
        return k.expand(k.J ** (-2 / 3))

    def energy(self, k: Kinematics, Cv: np.ndarray) -> np.ndarray:
        G = inverse_symmetric(Cv)
        return 0.5 * self.mu * (k.J ** (-2 / 3) * (k.C * G).sum(axis=(-2, -1)) - 3.0)

    def _stress_parts(self, k: Kinematics, G: np.ndarray):
        a = self.mu * self._a(k)
        g = k.expand((G * k.C).sum(axis=(-2, -1)))
        return a, g, a * (G - g / 3 * k.Ci)

    def stress(self, k: Kinematics, Cv: np.ndarray) -> np.ndarray:
        """S = mu J^-2/3 (Cv^-1 - (Cv^-1 : C)/3 C^-1) at fixed Cv, (..., 3, 3), MPa."""
        return self._stress_parts(k, inverse_symmetric(Cv))[2]

    def _add_fixed(self, k: Kinematics, t: TangentSum, G: np.ndarray) -> None:
        a, g, S = self._stress_parts(k, G)
        t.X = t.X - S / 3
        t.Y = t.Y - a / 3 * G
        t.s = t.s + (a * g / 3)[..., 0, 0]

    def add_tangent(self, k: Kinematics, t: TangentSum, Cv: np.ndarray) -> None:
        """Adds 2 dS/dC at fixed Cv."""
        self._add_fixed(k, t, inverse_symmetric(Cv))

    def _A(self, k: Kinematics, Cv_n: np.ndarray, dt_s: float, Cbar_n: np.ndarray | None):
        """(A, h): Cv_{n+1} = unimodular(A), h (scalar or (..., 1, 1)) the factor of
        Cbar_{n+1} in A."""
        Jm = self._a(k)
        if self.scheme == "shutov":
            h = dt_s / self.tau
            return Cv_n + h * Jm * k.C, h
        if Cbar_n is None:
            raise ValueError("the exponential update needs Cbar_n (the committed Cbar)")
        r = (Cbar_n * inverse_symmetric(Cv_n)).sum(axis=(-2, -1)) / 3  # lambda_n tau >= 1
        c0, a, b = _exp_weights(r * (dt_s / self.tau))
        c0, h, b = (np.asarray(x)[..., None, None] for x in (c0, a / r, b / r))
        return c0 * Cv_n + h * (Jm * k.C) + b * Cbar_n, h

    def update(
        self, k: Kinematics, Cv_n: np.ndarray, dt_s: float, Cbar_n: np.ndarray | None = None
    ) -> np.ndarray:
        """Cv_{n+1} of the branch's ``scheme`` (see the class doc), (..., 3, 3)."""
        A, _h = self._A(k, Cv_n, dt_s, Cbar_n)
        return A * k.expand(det_symmetric(A) ** (-1 / 3))

    def algorithmic(
        self,
        k: Kinematics,
        Cv_n: np.ndarray,
        dt_s: float,
        t: TangentSum | None = None,
        Cbar_n: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(S_{n+1}, Cv_{n+1}): the stress at the updated Cv; with ``t`` also adds the
        consistent tangent 2 dS_{n+1}/dC_{n+1} (Cv_n, Cbar_n fixed) into it."""
        Jm = self._a(k)
        A, h = self._A(k, Cv_n, dt_s, Cbar_n)
        d = det_symmetric(A)
        Cv = A * k.expand(d ** (-1 / 3))
        G = inverse_symmetric(Cv)
        a, g, S = self._stress_parts(k, G)
        if t is None or self.mu == 0.0:
            return S, Cv
        self._add_fixed(k, t, G)
        if dt_s == 0.0:
            return S, Cv
        Ai = inverse_symmetric(A)
        coef = 2 * a * h * Jm * k.expand(d ** (1 / 3))  # (..., 1, 1)
        C, Ci = k.C, k.Ci

        def add(D):
            # dG = d^1/3 M : dA, M = 1/3 Ai (x) Ai - Ai [box] Ai; dA = h J^-2/3 Q : dC,
            # Q = I^sym - 1/3 C (x) Ci; dS = a P : dG, P = I^sym - 1/3 Ci (x) C
            M = outer(Ai, Ai) / 3 - _box_sym(Ai)
            MC = np.einsum("...ijkl,...kl->...ij", M, C)
            T = M - outer(MC, Ci) / 3
            CT = np.einsum("...ij,...ijkl->...kl", C, T)
            T -= outer(Ci, CT) / 3
            D += coef[..., None, None] * T

        t.add_dense(add)
        return S, Cv
