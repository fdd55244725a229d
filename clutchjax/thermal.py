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
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax.numpy as jnp

from ._pytree import pytree_dataclass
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
    """

    r_m: Any
    z_m: Any
    capacity_J_K: Any
    g_r: Any
    g_z: Any
    face_weight: Any
    rim_area_m2: Any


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
    return Grid(r, z, capacity, g_r, g_z, face_weight, 2.0 * math.pi * hz)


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
    flow_r = grid.g_r * (t[1:, :] - t[:-1, :])  # into node j from j+1 [W]
    flow_z = grid.g_z * (t[:, 1:] - t[:, :-1])
    zrow = jnp.zeros_like(t[:1, :])
    zcol = jnp.zeros_like(t[:, :1])
    net = (
        jnp.concatenate([flow_r, zrow], axis=0)
        - jnp.concatenate([zrow, flow_r], axis=0)
        + jnp.concatenate([flow_z, zcol], axis=1)
        - jnp.concatenate([zcol, flow_z], axis=1)
    )
    loss_in = h_in * r1 * grid.rim_area_m2 * (t[0, :] - ambient_C)
    loss_out = h_out * r2 * grid.rim_area_m2 * (t[-1, :] - ambient_outer_C)
    net = net.at[:, 0].add(q).at[:, -1].add(q)
    net = net.at[0, :].add(-loss_in).at[-1, :].add(-loss_out)
    new = t + dt_s * net / grid.capacity_J_K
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
    (so the heat entering the disc is exactly the friction work times the partition)."""

    every: int
    substeps: int
    dt_s: float
    stable_dt_s: float


def thermal_plan(params, config) -> ThermalPlan:
    """Choose the thermal sub-cycling for ``config`` (or check the user's ``thermal_dt_s``);
    without the field (``config.thermal`` false) a plan of no thermal steps.

    Raises:
        ParameterError: when ``config.thermal_dt_s`` exceeds the stable step (Eq. 18), or is
            neither a whole multiple nor a whole fraction of ``dt_s``.
    """
    if not config.thermal:
        return ThermalPlan(1, 0, config.dt_s, math.inf)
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
    if tdt > stable * (1 + 1e-12):
        raise ParameterError(
            f"config.thermal_dt_s = {tdt:g} s exceeds the stable explicit step {stable:.4g} s on the "
            f"{config.n_radial} x {config.n_axial} grid (Eq. 18); valid: thermal_dt_s <= {stable:.4g} s"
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
