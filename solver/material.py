"""The fibre-reinforced dielectric-elastomer law (Ahmadi & Asgari 2020, Eqs. 16, 19, 20).

Energy per reference volume, in MPa (= N/mm^2 = mJ/mm^3), for deformation gradients
``F`` of shape ``(..., 3, 3)`` and nominal fields ``E`` of shape ``(..., 3)`` in V/mm::

    W = C10 (I1b - 3) + C01 (I2b - 3)                               Mooney-Rivlin, isochoric
      + sum_f k1/(2 k2) [exp(k2 (I_f - 1)^2) - 1]   (only I_f > 1)  fibres, on the total C
      + K/2 (J - 1)^2                                               penalty volume term
      - eps/2 J C^-1 : (E (x) E)                                    electric term

Every kernel is pure and batch-first: leading axes of ``F`` and ``E`` broadcast.
All derivatives are taken with the nominal field ``E`` held fixed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from solver.permittivity import maxwell_garnett

EPS0_MPA_MM2_PER_V2 = 8.854187e-12
"""Vacuum permittivity in MPa mm^2 / V^2, so that eps * E^2 is in MPa for E in V/mm."""

SWITCH_ROUNDOFF = 1e-12
"""Below the fibre switch I_f = 1 by less than this (round-off), the tangent already takes the
tension branch: an unstretched fibre (a flat start, where I_f = 1 up to round-off) then
stiffens the first Newton step. Energy and stress are unchanged (dpsi/dI_f = 0 at I_f = 1)."""

I3 = np.eye(3)
_II_MINUS_ISYM = I3[:, :, None, None] * I3[None, None, :, :] - 0.5 * (
    I3[:, None, :, None] * I3[None, :, None, :] + I3[:, None, None, :] * I3[None, :, :, None]
)
"""I (x) I - I^sym, the constant 4th-order tensor of the C01 term's second derivative."""


def _outer(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(A (x) B)_ijkl = A_ij B_kl for batches of 3x3 tensors."""
    return A[..., :, :, None, None] * B[..., None, None, :, :]


def _sym_product(A: np.ndarray, B: np.ndarray | None = None) -> np.ndarray:
    """1/2 (A_ik B_jl + A_il B_jk), the symmetrised box product (A = B = I: 4th-order I^sym)."""
    if B is None:
        B = A
    t1 = A[..., :, None, :, None] * B[..., None, :, None, :]
    t2 = A[..., :, None, None, :] * B[..., None, :, :, None]
    return 0.5 * (t1 + t2)


def _inverse_symmetric(C: np.ndarray) -> np.ndarray:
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


def push_forward(CC: np.ndarray, F: np.ndarray) -> np.ndarray:
    """F_mi F_nj F_rk F_sl CC_ijkl (no 1/J factor)."""
    return np.einsum("...mi,...nj,...rk,...sl,...ijkl->...mnrs", F, F, F, F, CC, optimize=True)


@dataclass(frozen=True)
class FiberDE:
    """Mooney-Rivlin matrix + two tension-only fibre families at +-theta + penalty + electric term.

    Parameters (MPa unless stated): ``c10``, ``c01`` Mooney-Rivlin constants; ``k1`` fibre
    stiffness; ``k2`` (dimensionless) fibre exponent; ``fiber_angle_deg`` angle of the pair from
    the X axis in the X-Y plane (None: no fibres); ``bulk_modulus`` K (None: 100 mu with
    mu = 2 (c10 + c01)); ``eps_r`` relative permittivity (-).
    """

    c10: float
    c01: float
    k1: float = 0.0
    k2: float = 0.1
    fiber_angle_deg: float | None = None
    bulk_modulus: float | None = None
    eps_r: float = 1.0
    name: str = field(default="custom", compare=False)
    fiber_reference_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    fiber_plane_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        def need(ok: bool, what: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"{what} must be {allowed}")

        for nm in ("c10", "c01", "k1", "k2", "eps_r"):
            v = getattr(self, nm)
            need(isinstance(v, int | float) and math.isfinite(v), nm, "a finite number")
        need(self.c10 >= 0, f"c10 (= {self.c10} MPa)", ">= 0")
        need(self.c01 >= 0, f"c01 (= {self.c01} MPa)", ">= 0")
        need(self.c10 + self.c01 > 0, f"c10 + c01 (= {self.c10 + self.c01} MPa)", "> 0")
        need(self.k1 >= 0, f"k1 (= {self.k1} MPa)", ">= 0")
        need(self.k2 > 0, f"k2 (= {self.k2})", "> 0")
        need(self.eps_r >= 1, f"eps_r (= {self.eps_r})", ">= 1")
        if self.fiber_angle_deg is not None:
            a = self.fiber_angle_deg
            need(math.isfinite(a) and 0 <= a <= 90, f"fiber_angle_deg (= {a})", "in [0, 90]")
        if self.bulk_modulus is not None:
            K = self.bulk_modulus
            need(math.isfinite(K) and K > 0, f"bulk_modulus (= {K} MPa)", "> 0")

    # ------------------------------------------------------------------ derived constants
    @property
    def shear_modulus(self) -> float:
        """Initial shear modulus mu = 2 (c10 + c01), MPa."""
        return 2.0 * (self.c10 + self.c01)

    @property
    def bulk(self) -> float:
        """Bulk modulus K in MPa (100 mu unless given)."""
        return self.bulk_modulus if self.bulk_modulus is not None else 100.0 * self.shear_modulus

    @property
    def eps(self) -> float:
        """Permittivity eps_r eps0 in MPa mm^2/V^2."""
        return self.eps_r * EPS0_MPA_MM2_PER_V2

    @property
    def has_fibers(self) -> bool:
        return self.fiber_angle_deg is not None and self.k1 > 0

    def fiber_directions(self) -> np.ndarray:
        """Unit reference directions A1, A2 of the two families, shape (2, 3): at +-angle from
        ``fiber_reference_axis`` (its part normal to ``fiber_plane_normal``) in the plane
        normal to ``fiber_plane_normal``; the defaults give (cos, +-sin, 0) in the X-Y plane."""
        t = math.radians(self.fiber_angle_deg or 0.0)
        if self.fiber_reference_axis == (1.0, 0.0, 0.0) and self.fiber_plane_normal == (
            0.0, 0.0, 1.0
        ):  # fmt: skip
            return np.array([[math.cos(t), math.sin(t), 0.0], [math.cos(t), -math.sin(t), 0.0]])
        n = np.asarray(self.fiber_plane_normal, float)
        n = n / np.linalg.norm(n)
        a = np.asarray(self.fiber_reference_axis, float)
        e1 = a - (a @ n) * n
        if np.linalg.norm(e1) < 1e-9 * np.linalg.norm(a):
            raise ValueError("fiber_reference_axis must not be parallel to fiber_plane_normal")
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        return np.array([math.cos(t) * e1 + math.sin(t) * e2, math.cos(t) * e1 - math.sin(t) * e2])

    # ------------------------------------------------------------------ kinematics
    def _state(self, F: np.ndarray, E: np.ndarray | None):
        F = np.asarray(F, dtype=float)
        if F.shape[-2:] != (3, 3):
            raise ValueError(f"F must have shape (..., 3, 3), got {F.shape}")
        if E is None:
            E = np.zeros(3)
        E = np.asarray(E, dtype=float)
        if E.shape[-1:] != (3,):
            raise ValueError(f"E must have shape (..., 3), got {E.shape}")
        shape = np.broadcast_shapes(F.shape[:-2], E.shape[:-1])
        F = np.broadcast_to(F, shape + (3, 3))
        E = np.broadcast_to(E, shape + (3,))
        C = np.swapaxes(F, -1, -2) @ F
        J = np.linalg.det(F)
        Ci = _inverse_symmetric(C)
        I1 = np.trace(C, axis1=-2, axis2=-1)
        I2 = 0.5 * (I1**2 - (C * C).sum(axis=(-2, -1)))  # tr(C C) of the symmetric C
        return F, E, C, J, Ci, I1, I2

    def _fiber_terms(self, C: np.ndarray):
        """Per family: (A (x) A, I_f, dpsi/dI_f, d2psi/dI_f2); dpsi/dI_f is zero where I_f <= 1,
        d2psi/dI_f2 where I_f < 1 - SWITCH_ROUNDOFF (the tension side's value at the kink)."""
        out = []
        if not self.has_fibers:
            return out
        for A in self.fiber_directions():
            AA = np.outer(A, A)
            If = (C * AA).sum(axis=(-2, -1))
            x = If - 1.0
            on = x > 0.0
            ex = np.exp(self.k2 * x**2)
            d1 = np.where(on, self.k1 * x * ex, 0.0)
            # the tangent takes the tension branch down to I_f = 1 (to round-off): at the kink
            # both one-sided derivatives are valid, and the tension side makes the first Newton
            # step from an unstretched state (I_f = 1) see the fibres it is about to stretch
            d2 = np.where(
                x > -SWITCH_ROUNDOFF, self.k1 * ex * (1.0 + 2.0 * self.k2 * x**2), 0.0
            )
            out.append((AA, If, d1, d2))
        return out

    # ------------------------------------------------------------------ energy and stresses
    def energy(self, F: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        """Strain + electric energy per reference volume W, shape (...), MPa."""
        F, E, C, J, Ci, I1, I2 = self._state(F, E)
        W = self.c10 * (J ** (-2 / 3) * I1 - 3) + self.c01 * (J ** (-4 / 3) * I2 - 3)
        for _AA, If, _d1, _d2 in self._fiber_terms(C):
            x = If - 1.0
            W = W + np.where(x > 0, self.k1 / (2 * self.k2) * np.expm1(self.k2 * x**2), 0.0)
        W = W + 0.5 * self.bulk * (J - 1.0) ** 2
        W = W - 0.5 * self.eps * J * np.einsum("...i,...ij,...j->...", E, Ci, E)
        return W

    def pk2(self, F: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        """Second Piola-Kirchhoff stress S = 2 dW/dC, shape (..., 3, 3), MPa."""
        return self.pk2_and_tangent(F, E, tangent=False)[0]

    def material_tangent(self, F: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        """Material tangent 4 d2W/dC dC = 2 dS/dC, shape (..., 3, 3, 3, 3), MPa."""
        return self.pk2_and_tangent(F, E)[1]

    def pk2_and_tangent(self, F: np.ndarray, E: np.ndarray | None = None, tangent: bool = True):
        """S (..., 3, 3) and 2 dS/dC (..., 3, 3, 3, 3) in one pass (None when tangent=False)."""
        F, E, C, J, Ci, I1, I2 = self._state(F, E)
        Jm23 = (J ** (-2 / 3))[..., None, None]
        Jm43 = (J ** (-4 / 3))[..., None, None]
        I1e = I1[..., None, None]
        I2e = I2[..., None, None]
        Je = J[..., None, None]
        # isochoric Mooney-Rivlin: dI1b/dC = J^-2/3 (I - I1/3 C^-1),
        #                           dI2b/dC = J^-4/3 (I1 I - C - 2/3 I2 C^-1)
        G1 = I3 - I1e / 3 * Ci
        G2 = I1e * I3 - C - 2 / 3 * I2e * Ci
        S = 2 * self.c10 * Jm23 * G1 + 2 * self.c01 * Jm43 * G2
        # volumetric penalty: K J (J - 1) C^-1
        S = S + self.bulk * Je * (Je - 1) * Ci
        # electric: -eps J [1/2 (E.C^-1 E) C^-1 - (C^-1 E) (x) (C^-1 E)]
        b = (Ci @ E[..., None])[..., 0]
        q = (E * b).sum(axis=-1)[..., None, None]
        bb = b[..., :, None] * b[..., None, :]
        S = S - self.eps * Je * (0.5 * q * Ci - bb)
        fib = self._fiber_terms(C)
        for AA, _If, d1, _d2 in fib:
            S = S + 2 * d1[..., None, None] * AA
        if not tangent:
            return S, None

        # dS/dC collected by tensor structure (one pass, few 4th-order temporaries):
        #   dS = X (x) C^-1 + C^-1 (x) Y + s I_{C^-1} + k (I (x) I - I^sym) + c_b B + fibres,
        # I_{C^-1} = 1/2 (Ci_ik Ci_jl + Ci_il Ci_jk), B = the symmetrised Ci (x) b (x) b term.
        a1 = 2 * self.c10 * Jm23  # isochoric C10 part
        k2 = 2 * self.c01 * Jm43  # isochoric C01 part
        Ib = np.broadcast_to(I3, C.shape)
        vol = self.bulk * Je
        elJ = self.eps * Je
        X = -a1 / 3 * G1 - 2 / 3 * k2 * G2 + vol * (2 * Je - 1) / 2 * Ci
        Y = -a1 / 3 * Ib - 2 / 3 * k2 * (I1e * Ib - C)
        sc = a1 * I1e / 3 + 2 / 3 * k2 * I2e - vol * (Je - 1)
        electric = bool(np.any(E))
        if electric:
            X = X - elJ / 2 * (0.5 * q * Ci - bb)
            Y = Y + elJ / 2 * bb
            sc = sc + elJ * q / 2
        # D = 2 dS/dC, built in place: each term one product pass and its additions
        D = _outer(2 * X, Ci)
        D += _outer(Ci, 2 * Y)
        # s (Ci_ik Ci_jl + Ci_il Ci_jk): the second product is the first with k <-> l
        t = (sc * Ci)[..., :, None, :, None] * Ci[..., None, :, None, :]
        D += t
        D += np.swapaxes(t, -1, -2)
        if self.c01:
            D += (2 * k2)[..., None, None] * _II_MINUS_ISYM
        if electric:
            # -elJ/2 (Ci_ik b_j b_l + Ci_il b_j b_k + b_i Ci_jk b_l + b_i Ci_jl b_k), doubled
            bb = b[..., :, None] * b[..., None, :]
            t = (-elJ * Ci)[..., :, None, :, None] * bb[..., None, :, None, :]
            D += t
            D += np.swapaxes(t, -1, -2)
            t = np.swapaxes(t, -4, -3)
            D += t
            D += np.swapaxes(t, -1, -2)
        for AA, _If, _d1, d2 in fib:
            D += (4 * d2)[..., None, None, None, None] * _outer(AA, AA)
        return S, D

    def cauchy(self, F: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        """Cauchy stress sigma = F S F^T / J (paper Eq. 29), shape (..., 3, 3), MPa."""
        F = np.asarray(F, dtype=float)
        S = self.pk2(F, E)
        F = np.broadcast_to(F, S.shape)
        J = np.linalg.det(F)[..., None, None]
        return np.einsum("...mi,...ij,...nj->...mn", F, S, F) / J

    def jaumann_tangent(self, F: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        """Tangent of the Jaumann rate of Kirchhoff stress / J (Abaqus DDSDDE), (..., 3,3,3,3), MPa.

        C_mnrs = F_mi F_nj F_rk F_sl (2 dS/dC)_ijkl / J
                 + 1/2 (sigma_mr d_ns + sigma_ns d_mr + sigma_ms d_nr + sigma_nr d_ms),
        so that tau(F_hat) - tau(F) ~ J C : d_eps for F_hat = (I + d_eps) F, d_eps symmetric.
        """
        F = np.asarray(F, dtype=float)
        S, CC = self.pk2_and_tangent(F, E)
        F = np.broadcast_to(F, S.shape)
        J = np.linalg.det(F)
        sig = np.einsum("...mi,...ij,...nj->...mn", F, S, F) / J[..., None, None]
        c = push_forward(CC, F) / J[..., None, None, None, None]
        Ib = np.broadcast_to(I3, sig.shape)
        return c + _sym_product(sig, Ib) + _sym_product(Ib, sig)


# ---------------------------------------------------------------------- presets
K1_TABLE_MPA = {0.0: 78.93, 15.0: 12.08, 30.0: 3.07, 45.0: 1.88}
"""The paper's Table 2: k1 (MPa) of cotton-reinforced silicone by fibre angle (k2 = 0.1)."""

PRESETS = {
    "cotton-silicone": dict(c10=0.12780, c01=0.00139, k2=0.1),
    "silicone": dict(c10=0.12780, c01=0.00139, eps_r=3.3),
    "vhb4905": dict(c10=0.016, c01=0.0073, eps_r=4.7),
}


def cotton_silicone_eps_r() -> float:
    """Maxwell-Garnett permittivity of silicone (3.3) with 51.8 % cotton (3.18): about 3.23."""
    return maxwell_garnett(eps_matrix=3.3, eps_inclusion=3.18, volume_fraction=0.518)


def k1_for_angle(angle_deg: float) -> float:
    """k1 (MPa) of cotton-silicone at a fibre angle in [0, 90] degrees.

    Table 2 at 0/15/30/45 deg; angles > 45 use k1(90 - angle) (the paper's complementary-angle
    rule); between table angles log k1 is interpolated linearly (k1 spans two decades).
    """
    if not (0.0 <= angle_deg <= 90.0):
        raise ValueError(f"fiber_angle_deg (= {angle_deg}) must be in [0, 90]")
    a = 90.0 - angle_deg if angle_deg > 45.0 else angle_deg
    xs = np.array(sorted(K1_TABLE_MPA))
    ys = np.log([K1_TABLE_MPA[x] for x in xs])
    return float(np.exp(np.interp(a, xs, ys)))


def preset(name: str, fiber_angle_deg: float | None = None, **overrides) -> FiberDE:
    """A named material: "cotton-silicone", "silicone" or "vhb4905" (paper Secs. 3, 4.2, 5).

    For "cotton-silicone" k1 follows the fibre angle (Table 2 and the complementary-angle rule)
    and eps_r the Maxwell-Garnett estimate; ``overrides`` (c10, c01, k1, k2, eps_r,
    bulk_modulus) replace any preset value.
    """
    if name not in PRESETS:
        raise ValueError(f"material must be one of {sorted(PRESETS)}, got {name!r}")
    params = dict(PRESETS[name])
    if name == "cotton-silicone":
        params["eps_r"] = cotton_silicone_eps_r()
        if fiber_angle_deg is not None:
            params["k1"] = k1_for_angle(fiber_angle_deg)
    elif fiber_angle_deg is not None and overrides.get("k1") is None:
        raise ValueError(
            f"material {name!r} has no fibres: give k1_MPa to add fibres at {fiber_angle_deg} deg"
        )
    frame = {
        k: tuple(float(x) for x in overrides.pop(k))
        for k in ("fiber_reference_axis", "fiber_plane_normal")
        if overrides.get(k) is not None
    }
    unknown = set(overrides) - {"c10", "c01", "k1", "k2", "eps_r", "bulk_modulus"}
    if unknown:
        raise ValueError(f"unknown material parameter(s): {sorted(unknown)}")
    params.update({k: v for k, v in overrides.items() if v is not None})
    return FiberDE(fiber_angle_deg=fiber_angle_deg, name=name, **params, **frame)
