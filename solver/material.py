"""The fibre-reinforced dielectric-elastomer law (Ahmadi & Asgari 2020, Eqs. 16, 19, 20).

Energy per reference volume, in MPa (= N/mm^2 = mJ/mm^3), for deformation gradients
``F`` of shape ``(..., 3, 3)`` and nominal fields ``E`` of shape ``(..., 3)`` in V/mm::

    W = C10 (I1b - 3) + C01 (I2b - 3)                               Mooney-Rivlin, isochoric
      + sum_f k1/(2 k2) [exp(k2 (I_f - 1)^2) - 1]   (only I_f > 1)  fibres, on the total C
      + K/2 (J - 1)^2                                               penalty volume term
      - eps/2 J C^-1 : (E (x) E)                                    electric term
      + sum_B mu_B/2 (tr(Cbar Cv_B^-1) - 3)                         Maxwell branches

With ``lambda_lock`` the C10 part is an Arruda-Boyce network of the same initial shear
modulus 2 C10. The Maxwell branches (``branches``, viscoelasticity) need the history of their
internal variables Cv: ``pk2_and_tangent(F, E, history=H_n, dt_s=dt)`` returns the updated
history too. The history H holds the Cv of every branch and, with the default second-order
``branch_update = "exponential"``, one more slot: Cbar of the committed state
(``history_slots``); ``branch_update = "shutov"`` is the first-order update of Shutov,
Landgraf & Ihlemann (Cv only). Without a history the branches are taken as relaxed (they carry
no stress): the elastic path is then exactly the one of a material without branches, at no
extra cost.

Every kernel is pure and batch-first: leading axes of ``F`` and ``E`` broadcast.
All derivatives are taken with the nominal field ``E`` held fixed. The four parts are the
terms of ``solver.material_terms`` (each with its own energy, stress and tangent): FiberDE
adds them up, and the electric term also gives D0 = -dW/dE and its derivatives, which the
potential formulation needs (``coupled``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from frde.solver.material_terms import (
    I3,
    SWITCH_ROUNDOFF,
    UPDATES,
    ArrudaBoyce,
    FiberFamilies,
    IdealDielectric,
    Kinematics,
    MaxwellBranch,
    MooneyRivlin,
    TangentSum,
    VolumePenalty,
)
from frde.solver.permittivity import maxwell_garnett

__all__ = ["FiberDE", "SWITCH_ROUNDOFF", "EPS0_MPA_MM2_PER_V2", "preset", "push_forward"]

EPS0_MPA_MM2_PER_V2 = 8.854187e-12
"""Vacuum permittivity in MPa mm^2 / V^2, so that eps * E^2 is in MPa for E in V/mm."""


def _sym_product(A: np.ndarray, B: np.ndarray | None = None) -> np.ndarray:
    """1/2 (A_ik B_jl + A_il B_jk), the symmetrised box product (A = B = I: 4th-order I^sym)."""
    if B is None:
        B = A
    t1 = A[..., :, None, :, None] * B[..., None, :, None, :]
    t2 = A[..., :, None, None, :] * B[..., None, :, :, None]
    return 0.5 * (t1 + t2)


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
    local_fibers: Any = field(default=None, compare=False, repr=False)
    """A fibre layout at some quadrature points (``solver.fiber_layout.LocalFibers``:
    directions (n, nq, 2, 3), k1 (n, nq)): it replaces the constant pair, and the law then
    takes states of shape (n, nq, ...)."""
    # viscoelasticity (issue 23): equilibrium network and Maxwell branches
    lambda_lock: float | None = None
    branches: tuple[tuple[float, float], ...] = ()
    branch_update: str = "exponential"
    """The branches' discrete update (``material_terms.UPDATES``): "exponential" (second
    order, needs Cbar_n in the history) or "shutov" (first order, the issue's)."""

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
        if self.lambda_lock is not None:
            lk = self.lambda_lock
            need(math.isfinite(lk) and lk > 1, f"lambda_lock (= {lk})", "> 1")
        norm = []
        for i, b in enumerate(self.branches):
            try:
                mu_b, tau_b = (float(x) for x in b)
            except (TypeError, ValueError):
                raise ValueError(f"branches[{i}] must be a pair (mu_MPa, tau_s)") from None
            need(math.isfinite(mu_b) and mu_b >= 0, f"branches[{i}].mu_MPa (= {mu_b})", ">= 0")
            need(math.isfinite(tau_b) and tau_b > 0, f"branches[{i}].tau_s (= {tau_b})", "> 0")
            norm.append((mu_b, tau_b))
        object.__setattr__(self, "branches", tuple(norm))
        need(self.branch_update in UPDATES, f"branch_update (= {self.branch_update!r})",
             f"one of {UPDATES}")  # fmt: skip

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

    # ------------------------------------------------------------------ the terms
    @property
    def mechanical_terms(self) -> tuple:
        """The strain-energy terms: Mooney-Rivlin, the fibre families (if any), the penalty."""
        if self.lambda_lock is None:
            terms: list = [MooneyRivlin(self.c10, self.c01)]
        else:
            terms = [ArrudaBoyce(2.0 * self.c10, self.lambda_lock)]
            if self.c01:
                terms.append(MooneyRivlin(0.0, self.c01))
        if self.local_fibers is not None:
            lf = self.local_fibers
            terms.append(FiberFamilies(lf.k1, self.k2, lf.directions))
        elif self.has_fibers:
            dirs = tuple(tuple(map(float, a)) for a in self.fiber_directions())
            terms.append(FiberFamilies(self.k1, self.k2, dirs))
        terms.append(VolumePenalty(self.bulk))
        return tuple(terms)

    @property
    def dielectric(self) -> IdealDielectric:
        """The electric term -eps/2 J C^-1 : (E (x) E)."""
        return IdealDielectric(self.eps)

    @property
    def terms(self) -> tuple:
        """Every term of the energy; W, S and 2 dS/dC are their sums."""
        return (*self.mechanical_terms, self.dielectric)

    @property
    def branch_terms(self) -> tuple[MaxwellBranch, ...]:
        """The Maxwell branches (empty for an elastic material)."""
        return tuple(MaxwellBranch(mu, tau, self.branch_update) for mu, tau in self.branches)

    @property
    def has_history(self) -> bool:
        """True when the material has Maxwell branches (internal variables to carry)."""
        return bool(self.branches)

    @property
    def instantaneous_shear_modulus(self) -> float:
        """mu + sum mu_B, MPa: the initial shear modulus of a step load (unrelaxed branches)."""
        return self.shear_modulus + sum(mu for mu, _tau in self.branches)

    @property
    def history_slots(self) -> int:
        """3x3 slots of the history per point: the branches' Cv, then (exponential update,
        with branches) Cbar of the committed state."""
        nb = len(self.branches)
        return nb + 1 if nb and self.branch_update == "exponential" else nb

    def initial_history(self, shape: tuple[int, ...] = ()) -> np.ndarray:
        """The undeformed history: Cv = I for every branch (and Cbar = I), shape
        (*shape, history_slots, 3, 3)."""
        return np.broadcast_to(I3, (*shape, self.history_slots, 3, 3)).copy()

    def _updated(self, k: Kinematics, history: np.ndarray, dt_s: float, acc=None, stress=True):
        """(sum of the branches' algorithmic S, the updated history) from the history of
        shape (..., history_slots, 3, 3); with ``acc`` (a TangentSum) adds their tangent;
        ``stress`` False: the update alone (S is 0)."""
        if not (math.isfinite(dt_s) and dt_s >= 0):
            raise ValueError(f"dt_s (= {dt_s}) must be a finite number >= 0")
        history = np.asarray(history, dtype=float)
        if history.shape[-3:] != (self.history_slots, 3, 3):
            raise ValueError(
                f"history must have shape (..., {self.history_slots}, 3, 3), got {history.shape}"
            )
        nb = len(self.branches)
        Cbar_n = history[..., nb, :, :] if self.history_slots > nb else None
        S, new = 0.0, []
        for b, term in enumerate(self.branch_terms):
            if not stress:
                new.append(term.update(k, history[..., b, :, :], dt_s, Cbar_n))
                continue
            Sb, Cv = term.algorithmic(k, history[..., b, :, :], dt_s, acc, Cbar_n=Cbar_n)
            S = S + Sb
            new.append(Cv)
        if Cbar_n is not None:
            new.append(k.expand(k.J ** (-2 / 3)) * k.C)
        shape = np.broadcast_shapes(k.J.shape, history.shape[:-3])
        new_history = (
            np.stack([np.broadcast_to(c, (*shape, 3, 3)) for c in new], axis=-3)
            if new
            else np.zeros((*shape, 0, 3, 3))
        )
        return S, new_history

    def updated_history(self, F: np.ndarray, history: np.ndarray, dt_s: float) -> np.ndarray:
        """The history a step to F (..., 3, 3) with the time increment dt_s (s) commits from
        ``history`` (the update the FE solver and the material point share)."""
        return self._updated(Kinematics.of(F, None), history, dt_s, stress=False)[1]

    # ------------------------------------------------------------------ energy and stresses
    def energy(
        self, F: np.ndarray, E: np.ndarray | None = None, history: np.ndarray | None = None
    ) -> np.ndarray:
        """Strain + electric energy per reference volume W, shape (...), MPa; with
        ``history`` (..., history_slots, 3, 3) the branches' energy at that fixed Cv is
        added."""
        k = Kinematics.of(F, E)
        W = sum(t.energy(k) for t in self.terms)
        if history is not None:
            for b, term in enumerate(self.branch_terms):
                W = W + term.energy(k, history[..., b, :, :])
        return W

    def pk2(self, F: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        """Second Piola-Kirchhoff stress S = 2 dW/dC, shape (..., 3, 3), MPa."""
        return self.pk2_and_tangent(F, E, tangent=False)[0]

    def material_tangent(self, F: np.ndarray, E: np.ndarray | None = None) -> np.ndarray:
        """Material tangent 4 d2W/dC dC = 2 dS/dC, shape (..., 3, 3, 3, 3), MPa."""
        return self.pk2_and_tangent(F, E)[1]

    def pk2_and_tangent(
        self,
        F: np.ndarray,
        E: np.ndarray | None = None,
        tangent: bool = True,
        history: np.ndarray | None = None,
        dt_s: float = 0.0,
        J: np.ndarray | None = None,
    ):
        """S (..., 3, 3) and 2 dS/dC (..., 3, 3, 3, 3) in one pass (None when tangent=False).

        With ``history`` (the committed H_n, (..., history_slots, 3, 3): the branches' Cv_n
        and, exponential update, Cbar_n) and the time step ``dt_s`` (s, >= 0; 0 = an
        instantaneous step): (S, 2 dS/dC, H_{n+1}), the algorithmic stress of the updated
        branches and its consistent tangent at fixed H_n. ``J``: ``np.linalg.det(F)`` when
        the caller has it (the assembly, which checks it).
        """
        k = Kinematics.of(F, E, J)
        if history is None:
            return self._stress_and_tangent(k, tangent)
        return self._stress_and_tangent(k, tangent, history, dt_s)

    def _stress_and_tangent(self, k: Kinematics, tangent: bool, history=None, dt_s=0.0):
        terms = self.terms if np.any(k.E) else self.mechanical_terms
        S = sum(t.stress(k) for t in terms)
        acc = TangentSum(k) if tangent else None
        if history is not None:
            Sb, new_history = self._updated(k, history, dt_s, acc)
            S = S + Sb
        if not tangent:
            return (S, None) if history is None else (S, None, new_history)
        for t in terms:
            t.add_tangent(k, acc)
        CC = acc.array()
        return (S, CC) if history is None else (S, CC, new_history)

    def electric_displacement(self, F: np.ndarray, E: np.ndarray) -> np.ndarray:
        """Nominal electric displacement D0 = -dW/dE, shape (..., 3), MPa mm/V (= mC/mm^2)."""
        return self.dielectric.displacement(Kinematics.of(F, E))

    def coupled(
        self,
        F: np.ndarray,
        E: np.ndarray,
        tangent: bool = True,
        history: np.ndarray | None = None,
        dt_s: float = 0.0,
    ) -> dict:
        """Everything the potential formulation needs at once: "S" (..., 3, 3), "D0"
        (..., 3) and, with ``tangent``, "CC" = 2 dS/dC (..., 3, 3, 3, 3), "dS_dE"
        (..., 3, 3, 3) and "dD0_dE" (..., 3, 3) (units as the terms'); with ``history``
        (see ``pk2_and_tangent``) also "history", the updated Cv (the branches are purely
        mechanical: D0 and the electric derivatives do not depend on them)."""
        k = Kinematics.of(F, E)
        out = self._stress_and_tangent(k, tangent, history, dt_s)
        S, CC = out[0], out[1]
        el = self.dielectric
        out = {"S": S, "D0": el.displacement(k)} | (
            {"history": out[2]} if history is not None else {}
        )
        if tangent:
            out.update(CC=CC, dS_dE=el.coupling(k), dD0_dE=el.permittivity(k))
        return out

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
    # Wang, Decker, Henann & Chester 2016 (J. Mech. Phys. Solids 95): Arruda-Boyce
    # equilibrium G0 = 15.36 kPa, lambda_L ~ 5.9, three Maxwell branches (mu_MPa, tau_s)
    "vhb4910": dict(
        c10=0.01536 / 2,
        c01=0.0,
        eps_r=4.8,
        lambda_lock=5.9,
        branches=((0.02606, 0.6074), (0.02653, 6.56), (0.01083, 61.25)),
    ),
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
    """A named material: "cotton-silicone", "silicone" or "vhb4905" (paper Secs. 3, 4.2, 5),
    or the viscoelastic "vhb4910" (Arruda-Boyce equilibrium and three Maxwell branches).

    For "cotton-silicone" k1 follows the fibre angle (Table 2 and the complementary-angle rule)
    and eps_r the Maxwell-Garnett estimate; ``overrides`` (c10, c01, k1, k2, eps_r,
    bulk_modulus, lambda_lock, branches, branch_update) replace any preset value.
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
    known = {
        "c10", "c01", "k1", "k2", "eps_r", "bulk_modulus", "lambda_lock", "branches",
        "branch_update",
    }  # fmt: skip
    unknown = set(overrides) - known
    if unknown:
        raise ValueError(f"unknown material parameter(s): {sorted(unknown)}")
    params.update({k: v for k, v in overrides.items() if v is not None})
    return FiberDE(fiber_angle_deg=fiber_angle_deg, name=name, **params, **frame)
