"""Thermal field metrics, paper Eq. 19 and Section 3.2."""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["uniformity", "line_delta", "line_indices", "TACC", "N_TACC"]


def uniformity(values_C):
    """Uniformity coefficient U_T = T_std / T_ave of node temperatures in °C (Eq. 19), with
    the sample standard deviation (n − 1). Dimensionless; 0 for a uniform line."""
    mean = jnp.mean(values_C)
    std = jnp.sqrt(jnp.sum((values_C - mean) ** 2) / (values_C.shape[0] - 1))
    return std / mean


def line_delta(values_C):
    """Largest temperature difference along a line of nodes [K] (the paper's "maximum
    temperature gradient", quoted in °C)."""
    return jnp.max(values_C) - jnp.min(values_C)


def line_indices(config):
    """Zero-based node indices (radial node of the axial line, axial node of the radial
    line) for ``config`` (the paper's nodes (398, :) and (:, 60) on its 401 × 61 grid)."""
    j = int(round(config.axial_line_r_fraction * (config.n_radial - 1)))
    k = int(round(config.radial_line_z_fraction * (config.n_axial - 1)))
    return j, k


# Accumulated thermal metrics, carried through the scan.
TACC = (
    "peak_temperature_C",
    "peak_temperature_time_s",
    "max_axial_delta_C",
    "max_axial_delta_time_s",
    "max_radial_delta_C",
    "max_radial_delta_time_s",
    "uniformity_radial_max",
    "uniformity_radial_max_time_s",
    "uniformity_axial_max",
    "uniformity_axial_max_time_s",
    "smooth_shift_C",
    "smooth_sum",
    "heat_in_J",
    "convective_loss_J",
)
N_TACC = len(TACC)
