"""The exact modal solver of the disc's temperature field (paper Eq. 9–15 on the grid of
:mod:`clutchjax.model.thermal`), for pressed phases and coasts alike.

The finite-volume operator of the disc is a Kronecker sum, C⁻¹L = M_r ⊕ M_z
(:func:`clutchjax.model.thermal.cooling_operator`), so in the eigen-coordinates of its two
factors, ``T − T_amb = R · c · Zᵀ``, conduction is one decay per mode (i, m) at the rate
λ_i + μ_m. What else acts on the disc is, in those coordinates:

- the face heat: both faces receive the same flux of one fixed radial shape (∝ r, Eq. 11)
  times the step's power, so only the axial modes that are even about the mid-plane are
  excited (m = 0, 2, 4, …: 31 of the paper's 61) and each mode's forcing is a fixed number
  per watt;
- the rim convection (Eq. 13–14): a sink on the two rim rows, at the same rate at every
  height, so it is diagonal in the axial modes and of rank 2 in the radial ones, with the
  speed-dependent h(ω) taken afresh every macro step.

Each kept mode is integrated exactly over a macro step for the step's constant face power
(the explicit solver holds it constant too) with the rim sink held at its start-of-step value
(exponential Euler; the sink is slow: it moves the rim temperature by millikelvin per
second). Of the radial modes only the K slowest are integrated (:func:`~clutchjax.model.thermal.choose_modes`); the
others relax within milliseconds to the quasi-static response to the current face power and
rim sinks, and are added back as that response (the "quasi-static correction"), so that the
truncation costs nothing in steady shape and only the lag of the fast modes. The rim rows
that set the sink include that correction (a 2 × 2 solve per axial mode, since the rim sink
acts back on itself through the fast modes).

The metrics read the field only on a few lines (the faces, the axial and the radial line, the
mid-plane and the rims): each is a matrix product of the mode amplitudes, done for a block
of macro steps at once; the whole field only at snapshots and at the end. The heat content
sits in mode (0, 0) alone, which is always kept, so the heat balance closes to round-off.

Geometry (r1, r2, H_f) and material enter through the radial chain's symmetric
eigen-decomposition (``jnp.linalg.eigh``, differentiable) and the axial chain's closed-form
modes (:func:`clutchjax.model.thermal.cooling_operator`), so every parameter may be traced.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp

from .pytree import pytree_dataclass
from .thermal import cooling_operator, even_axial_modes, make_grid

__all__ = [
    "ModalOperator",
    "ModalState",
    "modal_operator",
    "modal_factors",
    "initial_modes",
    "modal_step",
    "sink_gain",
    "advance",
    "convective_loss_J",
    "face_features",
    "rows_from_features",
    "axial_line",
    "axial_amplitudes",
    "full_field",
    "face_mean_C",
]


@pytree_dataclass
class ModalOperator:
    """The disc's operator in its kept modes: K radial × M even axial (static shapes).

    Attributes:
        rate_per_s: (K, M) decay rate λ_i + μ_m of each kept mode [1/s].
        source_per_W: (K, M) each kept mode's forcing per watt entering each face [K/(s·W)].
        rim_rate_per_h: (2,) rim sink rate on the inner and outer rim row per unit h
            [1/s per W/(m²·K)]: the sink is h·rim_rate·(T_rim − T_amb).
        rim_from: (2, K) the rim rows' excess from the kept radial amplitudes.
        rim_to: (K, 2) each kept radial mode's forcing per unit sink rate on a rim row.
        rim_qs_per_W: (2, M) the dropped modes' quasi-static rim excess per watt [K/W].
        rim_qs_per_sink: (2, 2, M) the same per unit sink rate on each rim [K per K/s].
        face_weights: (K + 1 + 2M, Nr) the face row (z = 0, equal to z = H_f) from
            :func:`face_features`; line_weights: the same for the radial line's row;
            mid_weights: for the mid-plane row.
        axial_from: (K, M) the axial line's node from the kept radial amplitudes;
            axial_qs: (3, M) its quasi-static part per watt and per unit rim sink.
        from_r: (Nr, Nr) radial modes to nodes; to_r: its inverse (all modes, for the
            whole field); from_z: (Nz, M) the even axial modes to heights; to_z: (M, Nz).
        rate_all_per_s: (Nr, M) the rates of every radial mode, for the whole field.
        source_all_per_W: (Nr, M) the forcing of every radial mode per watt; rim_to_all:
            (Nr, 2) per unit rim sink.
        rim_loss_J_per_K: (2, M) the heat the rim sinks remove per unit sink rate and
            time, Σ_k capacity·from_z [J/K].
        face_mean_weights: (K + 1 + 2M,) the friction face's mean temperature excess
            (weighted ∝ r, as the face heat) from :func:`face_features` [K].
    """

    rate_per_s: Any
    source_per_W: Any
    rim_rate_per_h: Any
    rim_from: Any
    rim_to: Any
    rim_qs_per_W: Any
    rim_qs_per_sink: Any
    face_weights: Any
    line_weights: Any
    mid_weights: Any
    axial_from: Any
    axial_qs: Any
    from_r: Any
    to_r: Any
    from_z: Any
    to_z: Any
    rate_all_per_s: Any
    source_all_per_W: Any
    rim_to_all: Any
    rim_loss_J_per_K: Any
    face_mean_weights: Any


@pytree_dataclass
class ModalState:
    """The field during a modal run: the kept amplitudes ``coeffs`` (K, M) [K], and the
    face power ``face_heat_W`` [W] and rim sinks ``rim_sink_K_s`` (2, M) [K/s] of the last
    step (the quasi-static part of the dropped modes follows them)."""

    coeffs: Any
    face_heat_W: Any
    rim_sink_K_s: Any


def _row_weights(kept, drop_w, drop_in, drop_out, z_row):
    """(K + 1 + 2M, Nr) weights of one row at fixed height from the features of
    :func:`face_features` (computed at the row's own height ``z_row``, (M,)): ``kept``
    (K, Nr) the kept radial modes, and the dropped modes' quasi-static rows per watt
    (Nr, M) and per unit sink on each rim (Nr, M), before the row's height is applied."""
    per_w = drop_w @ z_row
    return jnp.concatenate([kept, per_w[None, :], -(drop_in * z_row[None, :]).T, -(drop_out * z_row[None, :]).T], axis=0)


def modal_operator(params, n_radial: int, n_axial: int, n_modes: int, lines) -> ModalOperator:
    """The :class:`ModalOperator` of the ``n_radial × n_axial`` grid with the ``n_modes``
    slowest radial modes kept (static), for the line nodes ``lines`` = (j_line, k_line)."""
    cool = cooling_operator(params, n_radial, n_axial)
    grid = make_grid(params.clutch, params.thermal, n_radial, n_axial)
    even = jnp.asarray(even_axial_modes(n_axial))
    from_r, to_r = cool.from_modes_r, cool.to_modes_r
    from_z, to_z = cool.from_modes_z[:, even], cool.to_modes_z[even, :]
    rate = cool.rate_r_per_s[:, None] + cool.rate_z_per_s[even][None, :]
    face_z = jnp.zeros((n_axial,), from_r.dtype).at[0].set(1.0).at[-1].set(1.0)
    source = (to_r @ (grid.face_weight * grid.face_per_J))[:, None] * (to_z @ face_z)[None, :]
    rim_to = to_r[:, jnp.array([0, -1])]
    k = n_modes
    # The dropped modes' quasi-static amplitude per unit forcing, 1/rate (never the zero mode).
    inv = 1.0 / rate[k:]
    qs_w = source[k:] * inv  # (Nr − K, M) per watt
    qs_rim = jnp.stack([rim_to[k:, 0][:, None] * inv, rim_to[k:, 1][:, None] * inv])  # (2, Nr − K, M)
    rims = from_r[jnp.array([0, -1]), k:]  # (2, Nr − K)
    j_line, k_line = lines
    mid = n_axial // 2
    axial_from = from_r[j_line, :k]
    # the height-independent products, shared by the three rows
    drop = from_r[:, k:]
    shared = (from_r[:, :k].T, drop @ qs_w, drop @ qs_rim[0], drop @ qs_rim[1])
    face_weights = _row_weights(*shared, from_z[0])
    axial_qs = jnp.stack([from_r[j_line, k:] @ qs_w, from_r[j_line, k:] @ qs_rim[0], from_r[j_line, k:] @ qs_rim[1]])
    return ModalOperator(
        rate_per_s=rate[:k],
        source_per_W=source[:k],
        rim_rate_per_h=jnp.stack([cool.rim_rate_in, cool.rim_rate_out]),
        rim_from=from_r[jnp.array([0, -1]), :k],
        rim_to=rim_to[:k],
        rim_qs_per_W=rims @ qs_w,
        rim_qs_per_sink=jnp.einsum("ri,sim->rsm", rims, qs_rim),
        face_weights=face_weights,
        line_weights=_row_weights(*shared, from_z[k_line]),
        mid_weights=_row_weights(*shared, from_z[mid]),
        axial_from=axial_from,
        axial_qs=axial_qs,
        from_r=from_r,
        to_r=to_r,
        from_z=from_z,
        to_z=to_z,
        rate_all_per_s=rate,
        source_all_per_W=source,
        rim_to_all=rim_to,
        rim_loss_J_per_K=grid.capacity_J_K[jnp.array([0, -1])] @ from_z,
        face_mean_weights=face_weights @ grid.face_weight,
    )


def modal_factors(op: ModalOperator, dt_s):
    """Per-mode factors of a step of ``dt_s`` [s]: the decay e^{−λΔt} and (1 − e^{−λΔt})/λ
    (Δt for the mode of zero rate)."""
    rate = op.rate_per_s
    small = rate * dt_s <= 1e-8
    safe = jnp.where(small, 1.0, rate)
    phi = jnp.where(small, dt_s * (1.0 - 0.5 * dt_s * rate), -jnp.expm1(-dt_s * safe) / safe)
    return jnp.exp(-dt_s * rate), phi


def initial_modes(op: ModalOperator, field_C, ambient_C) -> ModalState:
    """The :class:`ModalState` of a field [°C] at rest (no heat flowing yet): its excess
    over ambient projected on the kept modes. The dropped part (fine radial detail and the
    part odd about the mid-plane, none for a uniform or a symmetric smooth start) carries no
    heat, so the heat content is kept exactly."""
    k = op.rate_per_s.shape[0]
    coeffs = (op.to_r[:k] @ (field_C - ambient_C)) @ op.to_z.T
    dtype = coeffs.dtype
    return ModalState(coeffs, jnp.zeros((), dtype), jnp.zeros((2, op.to_z.shape[0]), dtype))


def sink_gain(op: ModalOperator, h_in, h_out):
    """The rim sinks per kelvin of the rim rows' kept excess, (…, 2, 2, M) [1/s], for the
    convection coefficients ``h_in``, ``h_out`` [W/(m²·K)] (scalars, or arrays of steps).

    The rim rows' excess ρ is the kept modes' ρ_kept plus the dropped modes' quasi-static
    response to the face heat and to the rim sinks a·ρ themselves:
    (I + B·diag(a))·ρ = ρ_kept + q·b per axial mode, solved here once per step as a 2 × 2
    inverse; the sink a·ρ is then this gain times (ρ_kept + q·b)."""
    a_in = op.rim_rate_per_h[0] * jnp.asarray(h_in)[..., None]
    a_out = op.rim_rate_per_h[1] * jnp.asarray(h_out)[..., None]
    b = op.rim_qs_per_sink
    m00, m01 = 1.0 + b[0, 0] * a_in, b[0, 1] * a_out
    m10, m11 = b[1, 0] * a_in, 1.0 + b[1, 1] * a_out
    det = m00 * m11 - m01 * m10
    row_in = jnp.stack([a_in * m11 / det, -a_in * m01 / det], axis=-2)
    row_out = jnp.stack([-a_out * m10 / det, a_out * m00 / det], axis=-2)
    return jnp.stack([row_in, row_out], axis=-3)


def advance(op: ModalOperator, factors, state: ModalState, face_heat_W, gain) -> ModalState:
    """One macro step of the kept modes, exact for the step's constant ``face_heat_W`` [W]
    on each face, with the rim sinks (:func:`sink_gain` ``gain``) held at their
    start-of-step values (exponential Euler: exact conduction, first order in the sink's
    slow change over the step)."""
    decay, phi = factors
    kept = op.rim_from @ state.coeffs + face_heat_W * op.rim_qs_per_W
    sink = gain[:, 0] * kept[0] + gain[:, 1] * kept[1]  # (2, M) [K/s]
    coeffs = decay * state.coeffs + phi * (face_heat_W * op.source_per_W - op.rim_to @ sink)
    return ModalState(coeffs, face_heat_W, sink)


def convective_loss_J(op: ModalOperator, rim_sink_K_s, dt_s):
    """The heat convected from the rims over a step of ``dt_s`` [s] at the sinks
    ``rim_sink_K_s`` (…, 2, M) [K/s]: Σ over the rim nodes of capacity × sink rate × dt."""
    return dt_s * jnp.sum(rim_sink_K_s * op.rim_loss_J_per_K, axis=(-2, -1))


def modal_step(op: ModalOperator, state: ModalState, factors, dt_s, face_heat_W, h_in, h_out):
    """One macro step of ``dt_s`` [s] with ``face_heat_W`` [W] entering each face and rim
    convection coefficients ``h_in``, ``h_out`` [W/(m²·K)] (:func:`advance`).

    Returns ``(state, heat_in_J, convective_loss_J)``: the heat rates are those of the
    explicit :func:`~clutchjax.model.thermal.step` (2·q on the two faces, h·A·(T − T_amb)
    on the rims), so the heat content changes by exactly their difference."""
    state = advance(op, factors, state, face_heat_W, sink_gain(op, h_in, h_out))
    return state, 2.0 * face_heat_W * dt_s, convective_loss_J(op, state.rim_sink_K_s, dt_s)


def face_features(op: ModalOperator, state: ModalState, z_row):
    """The features (…, K + 1 + 2M) from which one row at fixed height is a product with
    its weights (``op.face_weights`` and the like): the kept amplitudes at that height
    (``z_row`` = ``op.from_z[k]``, (M,)), the face power and the two rim sinks. A state
    stacked over steps gives one row of features per step."""
    q = state.face_heat_W[..., None]
    return jnp.concatenate([state.coeffs @ z_row, q, state.rim_sink_K_s[..., 0, :], state.rim_sink_K_s[..., 1, :]], axis=-1)


def rows_from_features(weights, features, ambient_C):
    """Rows [°C] from stacked features (..., F) and one row's weights (F, Nr)."""
    return features @ weights + ambient_C


def axial_amplitudes(op: ModalOperator, state: ModalState):
    """The axial line's excess in the even axial modes (M,) [K], at the radial node the
    operator was built for (the line is ``op.from_z @`` these)."""
    q, sink = state.face_heat_W[..., None], state.rim_sink_K_s
    kept = jnp.einsum("k,...km->...m", op.axial_from, state.coeffs)
    return kept + q * op.axial_qs[0] - sink[..., 0, :] * op.axial_qs[1] - sink[..., 1, :] * op.axial_qs[2]


def axial_line(op: ModalOperator, state: ModalState, ambient_C):
    """The axial line (…, Nz) [°C] at the radial node the operator was built for."""
    return axial_amplitudes(op, state) @ op.from_z.T + ambient_C


def full_field(op: ModalOperator, state: ModalState, ambient_C):
    """The whole field (Nr, Nz) [°C]: the kept modes, and every dropped mode at its
    quasi-static value."""
    k = op.rate_per_s.shape[0]
    forcing = state.face_heat_W * op.source_all_per_W[k:] - op.rim_to_all[k:] @ state.rim_sink_K_s
    coeffs = jnp.concatenate([state.coeffs, forcing / op.rate_all_per_s[k:]], axis=0)
    return op.from_r @ coeffs @ op.from_z.T + ambient_C


def face_mean_C(op: ModalOperator, state: ModalState, ambient_C):
    """The friction face's mean temperature [°C], weighted ∝ r as the face heat
    (``grid.face_weight``, which sums to 1)."""
    return face_features(op, state, op.from_z[0]) @ op.face_mean_weights + ambient_C
