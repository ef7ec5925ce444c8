"""Effective permittivity of a fibre-filled elastomer (Maxwell-Garnett, paper Eq. 50)."""

from __future__ import annotations


def maxwell_garnett(eps_matrix: float, eps_inclusion: float, volume_fraction: float) -> float:
    """Effective relative permittivity (-) of inclusions in a matrix.

    Solves (e - em)/(e + 2 em) = d (ei - em)/(ei + 2 em) for e, with d the inclusion
    volume fraction in [0, 1]. d = 0 gives em, d = 1 gives ei.
    """
    for nm, v in (("eps_matrix", eps_matrix), ("eps_inclusion", eps_inclusion)):
        if not v > 0:
            raise ValueError(f"{nm} (= {v}) must be > 0")
    if not 0.0 <= volume_fraction <= 1.0:
        raise ValueError(f"volume_fraction (= {volume_fraction}) must be in [0, 1]")
    em, ei, d = eps_matrix, eps_inclusion, volume_fraction
    r = d * (ei - em) / (ei + 2 * em)
    return em * (1 + 2 * r) / (1 - r)
