"""Homogeneous (material-point) states in time of a viscoelastic ``FiberDE`` material.

- ``held_stretch_history``: the branches' internal variables Cv at a prescribed homogeneous
  deformation F held (or varied) over a list of times (relaxation at a held stretch).
- ``film_history``: the free equal-biaxial film (F = diag(l, l, l3)) under a history of the
  nominal field E3 (V/mm) through its thickness: creep under a held voltage and the delayed
  pull-in, with the same discrete update (the material's ``branch_update``, see
  ``solver.material_terms.MaxwellBranch``) that the FE solver uses at each quadrature point.

Each state at time t_{n+1} is the equilibrium of the algorithmic stress with the history Cv_n
of the previous state and dt = t_{n+1} - t_n; the first time carries dt = 0 (the response at
0+ of a step, with the branches still undeformed). Units: MPa, V/mm, s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from frde.solver.material import FiberDE


def _as_times(times_s) -> np.ndarray:
    t = np.atleast_1d(np.asarray(times_s, dtype=float))
    if t.ndim != 1 or len(t) < 1 or not np.all(np.isfinite(t)):
        raise ValueError("times_s must be a finite 1-D sequence of times (s)")
    if np.any(np.diff(t) <= 0):
        raise ValueError("times_s must be strictly increasing")
    return t


def held_stretch_history(mat: FiberDE, F: np.ndarray, times_s: Sequence[float]) -> np.ndarray:
    """The history at each time for the homogeneous deformation ``F`` ((3, 3), or
    (n, 3, 3) one per time) applied at the first time from the undeformed history.
    Returns (n, history_slots, 3, 3): the branches' Cv (then Cbar, exponential update)."""
    t = _as_times(times_s)
    F = np.asarray(F, dtype=float)
    Fs = np.broadcast_to(F, (len(t), 3, 3))
    Cv = mat.initial_history()
    out = []
    for i, Fi in enumerate(Fs):
        dt = 0.0 if i == 0 else t[i] - t[i - 1]
        Cv = mat.updated_history(Fi, Cv, dt)
        out.append(Cv)
    return np.array(out)


@dataclass
class FilmHistoryResult:
    """The free equal-biaxial film in time (n states reached).

    ``time_s`` (n,); ``field_V_per_mm`` (n,) the nominal field E3; ``stretch`` (n,) the
    in-plane stretch l; ``thickness_stretch`` (n,) l3; ``viscous_stretch`` (n, n_branches):
    sqrt(Cv_11), the in-plane stretch of each branch's viscous part; ``stiffness_MPa`` (n,):
    d(S11)/dl with the thickness condensed (> 0 on the stable branch, -> 0 at a fold);
    ``status`` "completed" | "limit_point"; ``limit_time_s``: with "limit_point", the time
    bracketed to ``min_step_s`` beyond which the film has no nearby equilibrium (a fold in
    time: delayed pull-in), else nan; ``steps``: the number of updates taken (cut-backs
    included); ``message`` says why when not completed.
    """

    time_s: np.ndarray
    field_V_per_mm: np.ndarray
    stretch: np.ndarray
    thickness_stretch: np.ndarray
    viscous_stretch: np.ndarray
    stiffness_MPa: np.ndarray
    status: str = "completed"
    limit_time_s: float = float("nan")
    steps: int = 0
    message: str = ""


def _film_state(mat: FiberDE, lam: float, l3: float, E3: float, Cv_n: np.ndarray, dt: float):
    """Residual (S11, S33) in MPa, its Jacobian by (l, l3), and the updated history."""
    F = np.diag([lam, lam, l3])
    E = np.array([0.0, 0.0, E3])
    S, CC, Cv = mat.pk2_and_tangent(F, E, history=Cv_n, dt_s=dt)
    # dC_jj = 2 F_jj dF_jj and dS/dC = CC / 2: dS_ii/dl = l (CC_ii00 + CC_ii11)
    A = np.array(
        [
            [lam * (CC[0, 0, 0, 0] + CC[0, 0, 1, 1]), l3 * CC[0, 0, 2, 2]],
            [lam * (CC[2, 2, 0, 0] + CC[2, 2, 1, 1]), l3 * CC[2, 2, 2, 2]],
        ]
    )
    return np.array([S[0, 0], S[2, 2]]), A, Cv


def film_history(
    mat: FiberDE,
    times_s: Sequence[float],
    field_V_per_mm: Callable[[float], float] | Sequence[float] | float,
    min_step_s: float | None = None,
    tol_rel: float = 1e-12,
    max_stretch_jump: float = 0.05,
) -> FilmHistoryResult:
    """The free equal-biaxial film under a history of the nominal field E3 (V/mm): the
    discrete states at ``times_s`` (s, strictly increasing; the first with dt = 0).

    ``field_V_per_mm``: a number (a step held from the first time), an array (one value per
    time) or a function of time. Each state solves S11 = S33 = 0 (the free film: every total
    stress vanishes) by Newton on (l, l3) from the previous state. A step that does not
    converge to a nearby stable state (positive condensed stiffness, stretch change below
    ``max_stretch_jump`` relative) is cut in half; when a cut falls below ``min_step_s``
    (default 1e-6 of the time span) the film has reached a fold in time: status
    "limit_point" and ``limit_time_s`` (the last converged state is the last one reported).
    """
    t = _as_times(times_s)
    if callable(field_V_per_mm):
        field = field_V_per_mm
    else:
        vals = np.broadcast_to(np.asarray(field_V_per_mm, dtype=float), t.shape)

        def field(x: float) -> float:
            return float(np.interp(x, t, vals))

    span = max(t[-1] - t[0], 1.0)
    min_step = 1e-6 * span if min_step_s is None else float(min_step_s)
    tol = tol_rel * mat.instantaneous_shear_modulus + 1e-14 * mat.bulk

    def solve(lam, l3, E3, Cv_n, dt):
        x = np.array([lam, l3])
        for _ in range(50):
            r, A, Cv = _film_state(mat, x[0], x[1], E3, Cv_n, dt)
            if np.abs(r).max() <= tol:
                k = A[0, 0] - A[0, 1] * A[1, 0] / A[1, 1]
                return x[0], x[1], Cv, k
            try:
                d = np.linalg.solve(A, -r)
            except np.linalg.LinAlgError:
                return None
            a = min(1.0, 0.1 * x[0] / max(abs(d[0]), 1e-300), 0.5 * x[1] / max(abs(d[1]), 1e-300))
            x = x + a * d
            if not np.all(np.isfinite(x)) or np.any(x <= 0):
                return None
        return None

    Cv = mat.initial_history()
    lam, l3 = 1.0, 1.0
    first = solve(lam, l3, field(t[0]), Cv, 0.0)
    if first is None:
        raise RuntimeError(f"no equilibrium of the film at t = {t[0]} s (0+)")
    lam, l3, Cv, k = first
    out = {"t": [t[0]], "E": [field(t[0])], "l": [lam], "l3": [l3], "xi": [Cv], "k": [k]}
    status, limit_time, message, steps = "completed", float("nan"), "", 1
    now = t[0]
    for target in t[1:]:
        dt = target - now
        while now < target:
            step = min(dt, target - now)
            sol = solve(lam, l3, field(now + step), Cv, step)
            steps += 1
            if sol is not None and sol[3] > 0 and abs(sol[0] - lam) <= max_stretch_jump * lam:
                lam, l3, Cv, k = sol
                now = target if target - (now + step) <= 1e-12 * span else now + step
                dt = 2 * step
                continue
            dt = step / 2
            if dt < min_step:
                status, limit_time = "limit_point", now + step
                message = (
                    f"no equilibrium of the film beyond t = {now:.6g} s (stretch {lam:.6g}, "
                    f"stiffness {k:.3g} MPa): a fold in time (delayed pull-in)"
                )
                break
        if now > out["t"][-1]:
            out["t"].append(now)
            out["E"].append(field(now))
            out["l"].append(lam)
            out["l3"].append(l3)
            out["xi"].append(Cv)
            out["k"].append(k)
        if status != "completed":
            break
    xi = (
        np.sqrt(np.array(out["xi"])[:, : len(mat.branches), 0, 0])
        if mat.has_history
        else np.zeros((len(out["t"]), 0))
    )
    return FilmHistoryResult(
        time_s=np.array(out["t"]),
        field_V_per_mm=np.array(out["E"]),
        stretch=np.array(out["l"]),
        thickness_stretch=np.array(out["l3"]),
        viscous_stretch=xi,
        stiffness_MPa=np.array(out["k"]),
        status=status,
        limit_time_s=limit_time,
        steps=steps,
        message=message,
    )
