"""Thermal field metrics, paper Eq. 19 and Section 3.2."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

__all__ = ["uniformity", "line_delta", "line_indices", "field_max", "edges", "TACC", "N_TACC"]


@jax.custom_jvp
def field_max(x):
    """``jnp.max(x)`` whose derivative is the derivative at one maximising node (the first).

    The same value and the same derivative almost everywhere (wherever the maximum is
    unique) as ``jnp.max``, but its linearisation is one gather instead of a full-size
    mask, count and division: the peak temperature is taken every thermal step, and with
    ``jnp.max`` its backward pass cost more than the heat equation's (measured in
    ``benchmarks/gradient_memory.py``)."""
    return jnp.max(x)


@field_max.defjvp
def _field_max_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    i = jnp.argmax(x.ravel())
    return x.ravel()[i], dx.ravel()[i]


@functools.partial(jax.custom_vjp, nondiff_argnums=(1, 2))
def edges(field, j_line, k_line):
    """The rows of ``field`` (Nr, Nz) the metrics read: the faces z = 0 and z = H_f (each
    (Nr,)), the axial line at radial node ``j_line`` (Nz,) and the radial line at axial node
    ``k_line`` (Nr,).

    Differentiating four slices the plain way pads each cotangent to a full field and adds
    them, pass after pass, every thermal step; here the backward pass builds the field's
    cotangent in one elementwise pass (measured in ``benchmarks/gradient_memory.py``)."""
    return field[:, 0], field[:, -1], field[j_line, :], field[:, k_line]


def _edges_fwd(field, j_line, k_line):
    return edges(field, j_line, k_line), jnp.zeros((), field.dtype)


def _edges_bwd(j_line, k_line, res, cts):
    c0, c1, ca, cr = cts
    nr, nz = c0.shape[0], ca.shape[0]
    r = jnp.arange(nr)[:, None]
    z = jnp.arange(nz)[None, :]
    zero = jnp.zeros((), c0.dtype) + res
    ct = jnp.where(z == 0, c0[:, None], zero) + jnp.where(z == nz - 1, c1[:, None], zero)
    ct = ct + jnp.where(r == j_line, ca[None, :], zero) + jnp.where(z == k_line, cr[:, None], zero)
    return (ct,)


edges.defvjp(_edges_fwd, _edges_bwd)


def uniformity(values_C):
    """Uniformity coefficient U_T = T_std / T_ave of node temperatures in °C (Eq. 19), with
    the sample standard deviation (n − 1). Dimensionless; 0 for a uniform line."""
    mean = jnp.mean(values_C)
    ss = jnp.sum((values_C - mean) ** 2) / (values_C.shape[0] - 1)
    # sqrt has an infinite slope at 0 (a uniform line: no heat yet), which would turn the
    # gradient into NaN; the guarded form has slope 0 there and is exact elsewhere.
    positive = ss > 0
    std = jnp.where(positive, jnp.sqrt(jnp.where(positive, ss, 1.0)), 0.0)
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
