"""2D axisymmetric transient temperature field of the friction disc, paper Eq. 9–18.

Governing equation (Eq. 9), constant ρ, c, λ, in r1 ≤ r ≤ r2, 0 ≤ z ≤ H_f::

    ρc ∂T/∂t = λ (∂²T/∂r² + (1/r) ∂T/∂r + ∂²T/∂z²)

Discretisation: the explicit forward-time central-space scheme (Eq. 16–17) written in
node-centred finite-volume form on ``n_radial × n_axial`` nodes (401 × 61 as in the paper).
Each node owns the annular control volume between the mid-points to its neighbours (half
cells on the boundaries), and heat flows between neighbours with conductance
λ·area/distance. The radial faces have area 2π·r_{j+1/2}·Δz, so the (1/r)∂T/∂r term of
Eq. 9 is built in (the paper's printed stencil drops it; its equation has it), and the
scheme conserves energy exactly: ρc·ΣV(T − T0) changes by the boundary heat, to round-off.

Boundary conditions (Eq. 15): on both faces z = 0 and z = H_f the frictional heat flux
q(r, t) = η·f_c·P·r·|ω_rel| (Eq. 11; η = heat partition) enters the disc; on r1 and r2 the
disc loses heat by convection to air at T_amb with the rotating-disc coefficient of
Eq. 13–14; T(r, z, 0) = T0. The whole thickness is modelled, both faces heated; the field is
symmetric about z = H_f/2 (the paper's "half of the disc" is the meridian half-plane).
The field is solved in °C (the equation is linear, so the offset does not matter).

Stability (Eq. 18, finite-volume form): an explicit step is stable and monotone when
``dt·Σ(conductances)/(ρcV) ≤ 1`` at every node; :func:`stable_step_s` returns that bound. It
equals the paper's ``λΔt/(ρc)·(1/Δr² + 1/Δz²) ≤ 0.5`` (:func:`paper_stable_step_s`) up to the
r-variation of the cells next to r1 and the (small) convection term.

Cool-down (a duty cycle's coast, no frictional heat): :func:`cooling_operator` diagonalises the
conduction operator, which on this grid separates into a radial and an axial factor, and
:func:`cool` advances the field by steps of any length in its eigen-coordinates, with the rim
convection as a sink (see the comment above :class:`Cooling`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from .pytree import pytree_dataclass
from .params import ParameterError, rpm_to_rad_s

__all__ = [
    "Grid",
    "make_grid",
    "stable_step_s",
    "paper_stable_step_s",
    "convection_coefficient",
    "step",
    "heat_content_J",
    "face_heat_W",
    "advance",
    "ThermalPlan",
    "thermal_plan",
    "Cooling",
    "cooling_operator",
    "to_modes",
    "from_modes",
    "cool",
    "cooling_factors",
    "choose_modes",
    "even_axial_modes",
    "MODE_TOLERANCE_K",
    "FASTEST_RISE_S",
]

# Rotating-disc convection, paper Eq. 13 as printed: h = C·(λ_air/r)·Re^m.
RE_TRANSITION = 2.4e5
LAMINAR = (0.02, 0.8)
TURBULENT = (0.35, 0.55)


@pytree_dataclass
class Grid:
    """Geometry of the finite-volume grid (arrays; differentiable in the parameters).

    Attributes:
        r_m: (Nr,) node radii; z_m: (Nz,) node heights [m].
        capacity_J_K: (Nr, Nz) heat capacity ρ·c·V of each control volume [J/K].
        g_r: (Nr−1, Nz) conductance between radial neighbours [W/K].
        g_z: (Nr, Nz−1) conductance between axial neighbours [W/K].
        face_weight: (Nr,) share of one face's heat falling on each node's face cell
            (∫ r·2πr dr over the cell / ∫ over the face, uniform pressure; sums to 1).
        rim_area_m2: (Nz,) area of each node's cell on a rim, per unit radius (2π·Δz_k) [m].
        rate_r_out, rate_r_in: (Nr,) conductance to the outer / inner radial neighbour over
            the node's capacity [1/s] (0 on the rim that has no such neighbour).
        rate_z_up, rate_z_down: (Nz,) the same for the axial neighbours [1/s].
        face_per_J: (Nr,) temperature rise per joule entering a node's face cell
            (1/capacity of the face cells, the same on both faces) [K/J].
        rim_rate_in, rim_rate_out: rim convection over the rim node's capacity, per unit
            h·r (the rim's radius is the step's argument) [1/s per W/(m·K)] (the same at
            every height).

    The ``rate_*`` fields are the step's coefficients: on this grid the capacity of node
    (j, k) is ρc·A_j·h_k, the radial conductances λ·2πr_{j±½}/Δr·h_k and the axial ones
    λ·A_j/Δz, so conductance/capacity depends on j alone for radial flow and on k alone for
    axial flow. The step reads four short vectors instead of three full-size arrays.
    """

    r_m: Any
    z_m: Any
    capacity_J_K: Any
    g_r: Any
    g_z: Any
    face_weight: Any
    rim_area_m2: Any
    rate_r_out: Any
    rate_r_in: Any
    rate_z_up: Any
    rate_z_down: Any
    face_per_J: Any
    rim_rate_in: Any
    rim_rate_out: Any


def make_grid(clutch, thermal, n_radial: int, n_axial: int) -> Grid:
    """The grid for radii r1, r2 (from ``clutch``) and thickness H_f (from ``thermal``)."""
    r1, r2, h = clutch.radius_inner_m, clutch.radius_outer_m, thermal.thickness_m
    dr = (r2 - r1) / (n_radial - 1)
    dz = h / (n_axial - 1)
    j = jnp.arange(n_radial)
    k = jnp.arange(n_axial)
    r = r1 + dr * j
    z = dz * k
    lo = jnp.maximum(r - 0.5 * dr, r1)
    hi = jnp.minimum(r + 0.5 * dr, r2)
    hz = jnp.where((k == 0) | (k == n_axial - 1), 0.5 * dz, dz)
    area = math.pi * (hi**2 - lo**2)
    rho_c = thermal.density_kg_m3 * thermal.specific_heat_J_kg_K
    lam = thermal.conductivity_W_m_K
    capacity = rho_c * area[:, None] * hz[None, :]
    r_mid = r[:-1] + 0.5 * dr
    g_r = lam * (2.0 * math.pi * r_mid)[:, None] * hz[None, :] / dr
    g_z = jnp.broadcast_to((lam * area / dz)[:, None], (n_radial, n_axial - 1))
    face_weight = (hi**3 - lo**3) / (r2**3 - r1**3)
    # The same conductances per unit cell height over the capacity per unit height (see Grid).
    cap_r = rho_c * area  # [J/(K·m)]
    link_r = lam * 2.0 * math.pi * r_mid / dr  # [W/(K·m)]
    zero_r = jnp.zeros_like(r[:1])
    rate_r_out = jnp.concatenate([link_r, zero_r]) / cap_r
    rate_r_in = jnp.concatenate([zero_r, link_r]) / cap_r
    link_z = jnp.full((n_axial - 1,), lam / dz)
    zero_z = jnp.zeros_like(z[:1])
    rate_z_up = jnp.concatenate([link_z, zero_z]) / (rho_c * hz)
    rate_z_down = jnp.concatenate([zero_z, link_z]) / (rho_c * hz)
    face_per_J = 1.0 / capacity[:, 0]
    rim_in = 2.0 * math.pi / cap_r[0]
    rim_out = 2.0 * math.pi / cap_r[-1]
    return Grid(r, z, capacity, g_r, g_z, face_weight, 2.0 * math.pi * hz, rate_r_out, rate_r_in, rate_z_up, rate_z_down, face_per_J, rim_in, rim_out)


def heat_content_J(grid: Grid, field_C, reference_C):
    """ρc·∫(T − T_ref) dV [J] over the disc."""
    return jnp.sum(grid.capacity_J_K * (field_C - reference_C))


def convection_coefficient(thermal, speed_rad_s, radius_m):
    """Rotating-disc convection coefficient h [W/(m²·K)], paper Eq. 13–14 as printed:
    ``0.02 (λ_air/r) Re^0.8`` for Re < 2.4e5, ``0.35 (λ_air/r) Re^0.55`` above, with
    Re = |ω| r²/η_air. (The printed branches do not meet: at Re = 2.4e5 they give
    403 and 318 × λ_air/r; we keep the paper's law.)"""
    re = jnp.abs(speed_rad_s) * radius_m**2 / thermal.air_viscosity_m2_s
    safe = jnp.where(re > 0, re, 1.0)
    laminar = LAMINAR[0] * safe ** LAMINAR[1]
    turbulent = TURBULENT[0] * safe ** TURBULENT[1]
    nusselt = jnp.where(re > 0, jnp.where(re < RE_TRANSITION, laminar, turbulent), 0.0)
    return thermal.air_conductivity_W_m_K / radius_m * nusselt


def _max_rate(grid: Grid, h_in, h_out, r1, r2):
    """Largest Σ(conductance)/capacity over the nodes [1/s]."""
    g = jnp.zeros_like(grid.capacity_J_K)
    g = g.at[:-1, :].add(grid.g_r).at[1:, :].add(grid.g_r)
    g = g.at[:, :-1].add(grid.g_z).at[:, 1:].add(grid.g_z)
    g = g.at[0, :].add(h_in * r1 * grid.rim_area_m2).at[-1, :].add(h_out * r2 * grid.rim_area_m2)
    return jnp.max(g / grid.capacity_J_K)


def stable_step_s(params, n_radial: int, n_axial: int, speed_rad_s=None) -> float:
    """Largest stable (monotone) explicit thermal step [s] on this grid, with convection at
    ``speed_rad_s`` (default: the input speed, the fastest the disc turns in an engagement)."""
    c, th = params.clutch, params.thermal
    grid = make_grid(c, th, n_radial, n_axial)
    w = rpm_to_rad_s(params.engine.speed_rpm) if speed_rad_s is None else speed_rad_s
    h_in = convection_coefficient(th, w, c.radius_inner_m)
    h_out = convection_coefficient(th, w, c.radius_outer_m)
    return float(1.0 / _max_rate(grid, h_in, h_out, c.radius_inner_m, c.radius_outer_m))


def paper_stable_step_s(params, n_radial: int, n_axial: int) -> float:
    """The paper's bound, Eq. 18: λΔt/(ρc)·(1/Δr² + 1/Δz²) ≤ 0.5 [s]."""
    c, th = params.clutch, params.thermal
    dr = float(c.radius_outer_m - c.radius_inner_m) / (n_radial - 1)
    dz = float(th.thickness_m) / (n_axial - 1)
    alpha = float(th.conductivity_W_m_K) / float(th.density_kg_m3 * th.specific_heat_J_kg_K)
    return 0.5 / (alpha * (1.0 / dr**2 + 1.0 / dz**2))


def step(grid: Grid, field_C, dt_s, face_heat_W, h_in, h_out, r1, r2, ambient_C, ambient_outer_C=None):
    """One explicit thermal step.

    Args:
        grid: :class:`Grid`.
        field_C: (Nr, Nz) temperatures [°C].
        dt_s: thermal step [s] (stable: ≤ :func:`stable_step_s`).
        face_heat_W: heat rate entering each of the two faces [W], distributed over the
            face ∝ r (uniform pressure, Eq. 11) by ``grid.face_weight``; a (Nr,) array gives
            the per-node face heat directly.
        h_in, h_out: convection coefficients on r1 and r2 [W/(m²·K)].
        r1, r2: inner and outer radius [m].
        ambient_C: air temperature [°C]; ``ambient_outer_C`` a different one on r2 (tests).

    Returns:
        ``(field_new, heat_in_W, convective_loss_W)``: the heat rates of this step, so that
        ΔΣρcV·T = dt·(heat_in − loss) exactly.
    """
    t = field_C
    ambient_outer_C = ambient_C if ambient_outer_C is None else ambient_outer_C
    q = face_heat_W * grid.face_weight if jnp.ndim(face_heat_W) == 0 else face_heat_W
    # Edge-replicated neighbours: the missing neighbour of a boundary node is the node itself,
    # so its difference is zero, and its rate is zero anyway (no flux through that boundary).
    # One fused pass over the field, reading only the field and short coefficient vectors.
    out_r = jnp.concatenate([t[1:, :], t[-1:, :]], axis=0) - t
    in_r = jnp.concatenate([t[:1, :], t[:-1, :]], axis=0) - t
    up_z = jnp.concatenate([t[:, 1:], t[:, -1:]], axis=1) - t
    down_z = jnp.concatenate([t[:, :1], t[:, :-1]], axis=1) - t
    rate = grid.rate_r_out[:, None] * out_r + grid.rate_r_in[:, None] * in_r + grid.rate_z_up[None, :] * up_z + grid.rate_z_down[None, :] * down_z
    k = jnp.arange(t.shape[1])
    j = jnp.arange(t.shape[0])
    face = jnp.where((k == 0) | (k == t.shape[1] - 1), 1.0, 0.0).astype(t.dtype)
    excess_in = t[0, :] - ambient_C
    excess_out = t[-1, :] - ambient_outer_C
    rim = jnp.where(j[:, None] == 0, -h_in * r1 * grid.rim_rate_in * excess_in[None, :], 0.0) + jnp.where(
        j[:, None] == t.shape[0] - 1, -h_out * r2 * grid.rim_rate_out * excess_out[None, :], 0.0
    )
    rate = rate + (q * grid.face_per_J)[:, None] * face[None, :] + rim
    new = t + dt_s * rate
    loss_in = h_in * r1 * grid.rim_area_m2 * excess_in
    loss_out = h_out * r2 * grid.rim_area_m2 * excess_out
    return new, 2.0 * jnp.sum(q), jnp.sum(loss_in) + jnp.sum(loss_out)


def face_heat_W(params, friction_power_W):
    """Heat rate entering each friction face of one disc [W] (Eq. 11 integrated over the
    face): the share η of the clutch's friction power that enters the discs, split over
    its N friction interfaces (two faces per disc)."""
    return params.thermal.heat_partition / params.clutch.n_pairs * friction_power_W


def advance(params, grid: Grid, field_C, plan, friction_power_W, disc_speed_rad_s):
    """The field after one macro step of the :class:`ThermalPlan`: ``plan.substeps``
    explicit steps of ``plan.dt_s`` with the mean friction power of the step [W] entering
    both faces (:func:`face_heat_W`, distributed ∝ r) and rim convection at the disc's
    speed [rad/s] (Eq. 13–14). Returns ``(field, heat_in_J, convective_loss_J)``."""
    c, th = params.clutch, params.thermal
    h_in = convection_coefficient(th, disc_speed_rad_s, c.radius_inner_m)
    h_out = convection_coefficient(th, disc_speed_rad_s, c.radius_outer_m)
    q_face = face_heat_W(params, friction_power_W)
    heat = loss = 0.0
    for _ in range(plan.substeps):
        field_C, q_in, q_out = step(grid, field_C, plan.dt_s, q_face, h_in, h_out, c.radius_inner_m, c.radius_outer_m, th.ambient_temperature_C)
        heat, loss = heat + q_in * plan.dt_s, loss + q_out * plan.dt_s
    return field_C, heat, loss


@dataclasses.dataclass(frozen=True)
class ThermalPlan:
    """How the thermal solver is sub-cycled against the driveline (static).

    ``every`` driveline steps make one macro step, in which ``substeps`` thermal steps of
    ``dt_s`` each advance the field with the mean friction power of those driveline steps
    (so the heat entering the disc is exactly the friction work times the partition).
    ``solver`` is ``"explicit"`` (the stencil, :func:`step`) or ``"modal"``
    (:mod:`clutchjax.model.modal`: one exact step per macro step, ``substeps`` = 1, with
    ``modes`` radial modes kept)."""

    every: int
    substeps: int
    dt_s: float
    stable_dt_s: float
    solver: str = "explicit"
    modes: int = 0


def thermal_plan(params, config) -> ThermalPlan:
    """Choose the thermal sub-cycling for ``config`` (or check the user's ``thermal_dt_s``);
    without the field (``config.thermal`` false) a plan of no thermal steps.

    With ``config.thermal_solver = "modal"`` the macro steps are the explicit solver's (the
    metrics are sampled as often), but one exact step each; a ``thermal_dt_s`` above the
    explicit solver's stable step is then allowed, and the number of radial modes is
    ``config.thermal_modes`` or :func:`~clutchjax.model.modal.choose_modes`'s.

    Raises:
        ParameterError: when ``config.thermal_dt_s`` exceeds the stable step (Eq. 18) of the
            explicit solver, or is neither a whole multiple nor a whole fraction of ``dt_s``.
    """
    if not config.thermal:
        return ThermalPlan(1, 0, config.dt_s, math.inf)
    if config.thermal_solver == "modal" and config.thermal_dt_s is not None and config.thermal_dt_s < config.dt_s * (1 - 1e-9):
        raise ParameterError(
            f"config.thermal_dt_s = {config.thermal_dt_s:g} s is below dt_s = {config.dt_s:g} s: the modal solver is exact for any step and takes at most one per "
            f"driveline step; valid: a whole multiple of dt_s (or thermal_solver = 'explicit', which sub-cycles)"
        )
    plan = _explicit_plan(params, config)
    if config.thermal_solver != "modal":
        return plan
    modes = config.thermal_modes or choose_modes(params, config.n_radial, config.n_axial)
    if plan.substeps > 1:  # exact for any step: one per driveline step
        return ThermalPlan(1, 1, config.dt_s, plan.stable_dt_s, "modal", min(modes, config.n_radial))
    return ThermalPlan(plan.every, 1, plan.dt_s, plan.stable_dt_s, "modal", min(modes, config.n_radial))


# The rule for K (choose_modes): the bound on the dropped modes' lag, in kelvin at a face node,
# for the fastest rise of the face power that the rule assumes (FASTEST_RISE_S).
MODE_TOLERANCE_K = 1e-4
FASTEST_RISE_S = 0.1


def even_axial_modes(n_axial: int):
    """Indices of the axial modes even about the mid-plane: ``eigh`` orders a symmetric
    chain's modes by rate, and their parity alternates (m = 0 is the uniform mode)."""
    return list(range(0, n_axial, 2))


def choose_modes(params, n_radial: int, n_axial: int, tolerance_K: float = MODE_TOLERANCE_K) -> int:
    """The number K of radial modes the modal solver keeps (concrete parameters; static).

    A dropped mode (i, m) of rate Λ follows its quasi-static value q(t)·s/Λ with a lag of
    about q̇·s/Λ² (s its forcing per watt of face heat). The rule bounds the sum of these lags
    at a face node, Σ_{i≥K, m} max_j |R_ji| · |s_im · Z_0m| / Λ_im² · q̇_max, by
    ``tolerance_K``, with q̇_max the upper bound of the face heat (full pressure, static
    friction, full input speed, Eq. 11) reached in :data:`FASTEST_RISE_S`; K is the smallest
    such number (at least 8, at most ``n_radial``). On the paper case the rule keeps about
    60 modes and the measured error is about a sixth of the bound (docs/MODEL.md)."""
    c, th = params.clutch, params.thermal
    cool = cooling_operator(params, n_radial, n_axial)
    grid = make_grid(c, th, n_radial, n_axial)
    even = even_axial_modes(n_axial)
    from_r, to_r = np.asarray(cool.from_modes_r), np.asarray(cool.to_modes_r)
    from_z, to_z = np.asarray(cool.from_modes_z)[:, even], np.asarray(cool.to_modes_z)[even, :]
    rate = np.asarray(cool.rate_r_per_s)[:, None] + np.asarray(cool.rate_z_per_s)[even][None, :]
    face_z = np.zeros(n_axial)
    face_z[[0, -1]] = 1.0
    source = (to_r @ (np.asarray(grid.face_weight) * np.asarray(grid.face_per_J)))[:, None] * (to_z @ face_z)[None, :]
    lag = np.abs(source * from_z[0][None, :] / np.where(rate > 0, rate, np.inf) ** 2).sum(axis=1)  # [K per W/s]
    tail = np.cumsum((np.max(np.abs(from_r), axis=0) * lag)[::-1])[::-1]  # tail[i]: modes i and up
    r1, r2 = float(c.radius_inner_m), float(c.radius_outer_m)
    torque_per_Pa = float(c.mu_static) * 2.0 * math.pi * (r2**3 - r1**3) / 3.0  # ∫ μ·r·2πr dr [N·m/Pa]
    q_max = float(th.heat_partition) / float(c.n_pairs) * float(c.pressure_max_Pa) * torque_per_Pa * float(rpm_to_rad_s(params.engine.speed_rpm))
    small = np.nonzero(tail * q_max / FASTEST_RISE_S <= tolerance_K)[0]
    k = int(small[0]) if small.size else n_radial
    return int(min(n_radial, max(k, min(8, n_radial))))


def _explicit_plan(params, config) -> ThermalPlan:
    try:
        stable = stable_step_s(params, config.n_radial, config.n_axial)
        n_pairs = float(params.clutch.n_pairs)
    except TypeError:
        raise ParameterError("thermal_plan needs scalar parameters (plan a batch from its worst case)") from None
    if n_pairs % 2:
        raise ParameterError(
            f"clutch.n_pairs = {n_pairs:g} must be an even whole number for the thermal model (it heats both faces of each of the N/2 friction discs)"
        )
    dt = config.dt_s
    # A thermal step must divide the save interval and the steps after the last saved point,
    # so that every driveline step is run and its heat reaches the disc.
    tail = config.n_steps % config.save_every

    def fits(k):
        return config.save_every % k == 0 and (tail % k == 0)

    if config.thermal_dt_s is None:
        if stable >= dt:
            every = max(k for k in range(1, config.save_every + 1) if fits(k) and k * dt <= stable)
            return ThermalPlan(every, 1, every * dt, stable)
        sub = math.ceil(dt / stable)
        return ThermalPlan(1, sub, dt / sub, stable)
    tdt = config.thermal_dt_s
    if tdt > stable * (1 + 1e-12) and config.thermal_solver != "modal":
        raise ParameterError(
            f"config.thermal_dt_s = {tdt:g} s exceeds the stable explicit step {stable:.4g} s on the "
            f"{config.n_radial} x {config.n_axial} grid (Eq. 18); valid: thermal_dt_s <= {stable:.4g} s (or thermal_solver = 'modal', exact for any step)"
        )
    ratio = tdt / dt
    if abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1:
        every = int(round(ratio))
        if not fits(every):
            raise ParameterError(
                f"config.thermal_dt_s = {tdt:g} s must divide the save interval {config.save_every * dt:g} s and the {tail * dt:g} s after the last saved point"
            )
        return ThermalPlan(every, 1, tdt, stable)
    inv = dt / tdt
    if not math.isfinite(inv) or inv > 1e12:  # a count of sub-steps no run could take (and inf would not round)
        raise ParameterError(
            f"config.thermal_dt_s = {tdt:g} s is {inv:.3g} thermal steps per driveline step of {dt:g} s; valid: thermal_dt_s >= {dt / 1e12:.3g} s"
        )
    if abs(inv - round(inv)) < 1e-9:
        return ThermalPlan(1, int(round(inv)), tdt, stable)
    raise ParameterError(f"config.thermal_dt_s = {tdt:g} s must be a whole multiple or a whole fraction of dt_s = {dt:g} s")


# -- Cool-down at large steps: the open clutch, no frictional heat.
#
# On this grid the conduction operator is separable: with the capacity ρc·A_j·h_k of node
# (j, k) (A_j the annulus area, h_k the cell height), the radial conductances are
# λ·2πr_{j+½}/Δr · h_k and the axial ones λ·A_j/Δz, so C⁻¹L = M_r ⊕ M_z (a Kronecker sum of
# an Nr × Nr and an Nz × Nz matrix) and exp(−t·C⁻¹L) = exp(−t·M_r) ⊗ exp(−t·M_z) exactly.
# Both factors are diagonalised once (symmetric after scaling by the capacities), and a
# coast keeps the field in their eigen-coordinates: a conduction step of any length is then
# one elementwise product. Rim convection (per unit area h·(T − T_amb) on r1 and r2) acts
# on the two rim rows only, at the same rate at every height (rim area and capacity both
# scale with h_k); it is applied as an exact decay of those rows over half a step before and
# after each conduction step (Strang splitting), so the speed-dependent coefficient of
# Eq. 13–14 may change from step to step.


@pytree_dataclass
class Cooling:
    """The diagonalised conduction operator of a grid (:func:`cooling_operator`).

    Attributes:
        rate_r_per_s: (Nr,) eigenvalues of M_r; rate_z_per_s: (Nz,) of M_z [1/s].
        to_modes_r: (Nr, Nr) with ũ = to_modes_r · u · to_modes_zᵀ; from_modes_r: its
            inverse (likewise for z).
        rim_rate_in, rim_rate_out: decay rate of the rim rows per unit h [1/s per W/(m²·K)].
        capacity_J_K: (Nr, Nz) node capacities, for the heat booked as convected.
    """

    rate_r_per_s: Any
    rate_z_per_s: Any
    to_modes_r: Any
    from_modes_r: Any
    to_modes_z: Any
    from_modes_z: Any
    rim_rate_in: Any
    rim_rate_out: Any
    capacity_J_K: Any


def _laplacian(conductance, n):
    """The symmetric graph Laplacian of a chain with link conductances ``conductance``."""
    lap = jnp.zeros((n, n), conductance.dtype)
    i = jnp.arange(n - 1)
    lap = lap.at[i, i].add(conductance).at[i + 1, i + 1].add(conductance)
    return lap.at[i, i + 1].add(-conductance).at[i + 1, i].add(-conductance)


def _diagonalise(lap, capacity):
    """Eigen-decomposition of capacity⁻¹·lap through its symmetric form D^{-½}·lap·D^{-½}."""
    s = 1.0 / jnp.sqrt(capacity)
    rates, q = jnp.linalg.eigh(s[:, None] * lap * s[None, :])
    # to_modes = Qᵀ D^{½}, from_modes = D^{-½} Q
    return jnp.maximum(rates, 0.0), q.T * (1.0 / s)[None, :], s[:, None] * q


def _uniform_chain_modes(diffusivity_m2_s, spacing_m, capacity_per_area, n):
    """The modes of the axial chain in closed form: ``n`` nodes at ``spacing_m`` with half
    cells at both ends, link conductance λ/Δz and capacity ``capacity_per_area``·Δz_k
    (Δz/2 at the ends). Its capacity-scaled Laplacian is diagonalised by the discrete cosine
    transform of type I: mode m is cos(π·m·k/(n − 1)) at node k, at the rate
    4·a/Δz²·sin²(π·m/(2(n − 1))) (a = λ/ρc), in the order ``eigh`` gives (increasing rate,
    parity about the mid-plane alternating, m = 0 uniform). Returns (rates, to_modes,
    from_modes) as :func:`_diagonalise` does, normalised so that to_modes·from_modes = I.

    Closed form rather than a second ``eigh`` because it is exact, and because two batched
    ``eigh`` calls in one XLA program (a batch that varies both the radii and the thickness)
    deadlock JAX 0.10's CPU runtime: each kernel waits, in one of the two pool threads, for
    work it queued on the same pool (benchmarks/batch_hang.py)."""
    k = np.arange(n)
    basis = np.cos(np.pi * np.outer(k, k) / (n - 1))  # [node k, mode m]
    weight = np.where((k == 0) | (k == n - 1), 0.5, 1.0)  # the half cells, in units of Δz
    norm = np.where((k == 0) | (k == n - 1), 1.0, 0.5) * (n - 1)  # Σ_k weight_k·cos²(π·m·k/(n − 1))
    dtype = jnp.result_type(diffusivity_m2_s, spacing_m, capacity_per_area)
    basis, weight, norm = (jnp.asarray(a, dtype) for a in (basis, weight, norm))
    scale = jnp.sqrt(capacity_per_area * spacing_m * norm)  # [√(J/(K·m²))] per mode
    rates = 4.0 * diffusivity_m2_s / spacing_m**2 * jnp.asarray(np.sin(0.5 * np.pi * k / (n - 1)) ** 2, dtype)
    from_modes = basis / scale[None, :]
    to_modes = (capacity_per_area * spacing_m * weight[:, None] * basis / scale[None, :]).T
    return rates, to_modes, from_modes


def cooling_operator(params, n_radial: int, n_axial: int) -> Cooling:
    """The conduction operator of the ``n_radial × n_axial`` grid, diagonalised (a symmetric
    eigen-decomposition of the Nr × Nr radial chain; the uniform axial chain in closed
    form, :func:`_uniform_chain_modes`), for :func:`cool`."""
    c, th = params.clutch, params.thermal
    grid = make_grid(c, th, n_radial, n_axial)
    r1, r2, h = c.radius_inner_m, c.radius_outer_m, th.thickness_m
    dr, dz = (r2 - r1) / (n_radial - 1), h / (n_axial - 1)
    r = grid.r_m
    lo, hi = jnp.maximum(r - 0.5 * dr, r1), jnp.minimum(r + 0.5 * dr, r2)
    rho_c, lam = th.density_kg_m3 * th.specific_heat_J_kg_K, th.conductivity_W_m_K
    area_r = rho_c * math.pi * (hi**2 - lo**2)  # capacity per unit cell height [J/(K·m)]
    g_r = lam * 2.0 * math.pi * (r[:-1] + 0.5 * dr) / dr  # per unit cell height [W/(K·m)]
    rates_r, to_r, from_r = _diagonalise(_laplacian(g_r, n_radial), area_r)
    rates_z, to_z, from_z = _uniform_chain_modes(lam / rho_c, dz, rho_c, n_axial)
    # ρc cancels between the two factors only once: the axial factor carries λ/(ρc) through its capacity
    return Cooling(
        rates_r,
        rates_z,
        to_r,
        from_r,
        to_z,
        from_z,
        2.0 * math.pi * r1 / area_r[0],
        2.0 * math.pi * r2 / area_r[-1],
        grid.capacity_J_K,
    )


def to_modes(cooling: Cooling, field_C, ambient_C):
    """The field's excess over ambient in the operator's eigen-coordinates."""
    return cooling.to_modes_r @ (field_C - ambient_C) @ cooling.to_modes_z.T


def from_modes(cooling: Cooling, modes, ambient_C):
    """Back from :func:`to_modes`: the field [°C]."""
    return cooling.from_modes_r @ modes @ cooling.from_modes_z.T + ambient_C


def cooling_factors(cooling: Cooling, dt_s):
    """The per-mode factors of a cool-down step of ``dt_s`` [s]: the decay e^{−λΔt} and
    (1 − e^{−λΔt})/λ (Δt for the mode of zero rate, the total heat). Computed once per coast."""
    rate = cooling.rate_r_per_s[:, None] + cooling.rate_z_per_s[None, :]
    small = rate * dt_s <= 1e-8
    safe = jnp.where(small, 1.0, rate)
    phi = jnp.where(small, dt_s * (1.0 - 0.5 * dt_s * rate), -jnp.expm1(-dt_s * safe) / safe)
    return jnp.exp(-dt_s * rate), phi


def cool(cooling: Cooling, modes, dt_s, h_in, h_out, factors=None):
    """One cool-down step of ``dt_s`` [s] with no heat input, in eigen-coordinates: the
    exact conduction over ``dt_s`` with the rim convection (coefficients ``h_in``,
    ``h_out`` [W/(m²·K)]) as a sink held at its start-of-step value over the step
    (exponential Euler: exact for the conduction, first order in the sink's change over the
    step, which is slow). ``factors``: :func:`cooling_factors` of ``dt_s``, if at hand.
    Returns ``(modes, convective_loss_J)`` with the loss (2,) at the inner and the outer rim
    [J]; the conduction conserves the heat content, so ΣρcV·T falls by exactly their sum."""
    decay, phi = cooling_factors(cooling, dt_s) if factors is None else factors
    rows = cooling.from_modes_r[jnp.array([0, -1])] @ modes  # the two rim rows' excess, z in modes
    sink = jnp.stack([cooling.rim_rate_in * h_in, cooling.rim_rate_out * h_out])[:, None] * rows  # [K/s]
    modes = decay * modes - phi * (cooling.to_modes_r[:, jnp.array([0, -1])] @ sink)
    sink_field = sink @ cooling.from_modes_z.T  # [K/s] on the rim rows, physical z
    loss = dt_s * jnp.stack([jnp.sum(cooling.capacity_J_K[0] * sink_field[0]), jnp.sum(cooling.capacity_J_K[-1] * sink_field[1])])
    return modes, loss
