"""Friction law and clutch torque, paper Eq. 3, 4, 5.

All functions take an array module ``xp`` (``jax.numpy`` by default, ``numpy`` for the
hard-switching reference) and are written so that gradients stay finite at zero slip.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

__all__ = ["stribeck_mu", "torque_factor_m3", "effective_radius_m", "sliding_torque_Nm", "capacity_Nm", "smooth_clip"]


def stribeck_mu(clutch, slip_rad_s, xp=jnp):
    """Stribeck friction coefficient f_c(ω_rel), Eq. 4:
    ``u_c + (u_s − u_c)·exp(−(|ω_rel|/γ1)^γ2)``. Dimensionless.

    |ω_rel|^γ2 is written as (ω_rel²)^(γ2/2) with a guarded base, so the value and its
    gradient are finite at exactly zero slip (γ2 ≥ 1 is enforced by validation)."""
    x = (slip_rad_s / clutch.stribeck_speed_rad_s) ** 2
    positive = x > 0
    safe = xp.where(positive, x, 1.0)
    power = xp.where(positive, safe ** (0.5 * clutch.stribeck_exponent), 0.0)
    return clutch.mu_coulomb + (clutch.mu_static - clutch.mu_coulomb) * xp.exp(-power)


def torque_factor_m3(clutch):
    """(2π/3)·N·(r2³ − r1³) [m³], so that T_c = f_c·P·factor (Eq. 3, uniform pressure)."""
    return (2.0 * math.pi / 3.0) * clutch.n_pairs * (clutch.radius_outer_m**3 - clutch.radius_inner_m**3)


def effective_radius_m(clutch):
    """R = 2(r2³ − r1³) / (3(r2² − r1²)) [m] (Eq. 5)."""
    r1, r2 = clutch.radius_inner_m, clutch.radius_outer_m
    return 2.0 * (r2**3 - r1**3) / (3.0 * (r2**2 - r1**2))


def sliding_torque_Nm(clutch, pressure_Pa, slip_rad_s, xp=jnp):
    """Sliding friction torque magnitude T_c = f_c(ω_rel)·P·(2π/3)·N·(r2³ − r1³) [N·m] (Eq. 3, 4)."""
    return stribeck_mu(clutch, slip_rad_s, xp) * pressure_Pa * torque_factor_m3(clutch)


def capacity_Nm(clutch, pressure_Pa):
    """Static torque capacity T_cmax = N·u_s·F_n·R [N·m] (Eq. 5) at the current pressure,
    F_n = P·π(r2² − r1²); this equals the sliding torque at zero slip."""
    return clutch.mu_static * pressure_Pa * torque_factor_m3(clutch)


def smooth_clip(x, limit, width, xp=jnp):
    """Smooth clip of ``x`` to ``[−limit, limit]`` with corner width ``width`` (same units):
    ``(sqrt((x + L)² + w²) − sqrt((x − L)² + w²)) / 2``.

    Inside the band it deviates from ``x`` by a relative ``w²/(2(L² − x²))``; outside it
    tends to ±L. With ``limit = 0`` it returns exactly 0. ``width`` must be > 0."""
    return 0.5 * (xp.sqrt((x + limit) ** 2 + width**2) - xp.sqrt((x - limit) ** 2 + width**2))
