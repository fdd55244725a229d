"""Wear of the friction material: an energy wear law, local in radius.

The worn volume is proportional to the friction work, V = k_w·W_f (``clutch.specific_wear_m3_J``,
from published data for sintered bronze on steel). Locally, the depth worn at radius r is
k_w times the friction energy per unit area dissipated there, ∫q(r, t)dt: with the uniform
pressure of Eq. 11 the heat flux is q ∝ r at every instant, so each friction face wears

    h(r) = k_w · (W_f / N) · r / ∫ r dA = k_w · (W_f / N) · 3r / (2π (r2³ − r1³)),

deepest at the outer radius. The depth is carried per face in ``State.wear_depth_m`` on the
radial nodes of the thermal grid; it does not feed back on the friction or the field (the
lining is thin next to the disc, and a worn face still presses uniformly).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

__all__ = ["wear_radii_m", "wear_depth_m", "engagements_to_limit"]


def wear_radii_m(params, n_radial: int):
    """The ``n_radial`` radii of the wear profile [m]: the thermal grid's radial nodes."""
    c = params.clutch
    return c.radius_inner_m + (c.radius_outer_m - c.radius_inner_m) * jnp.linspace(0.0, 1.0, n_radial)


def wear_depth_m(params, friction_work_J, r_m):
    """Depth worn on each friction face at the radii ``r_m`` [m] by the friction work
    ``friction_work_J`` of the clutch [J] (all N interfaces together)."""
    c = params.clutch
    per_area = 3.0 * r_m / (2.0 * math.pi * (c.radius_outer_m**3 - c.radius_inner_m**3))
    return c.specific_wear_m3_J * friction_work_J / c.n_pairs * per_area


def engagements_to_limit(params, depth_per_engagement_m):
    """How many engagements like one that wore ``depth_per_engagement_m`` (its deepest
    point, m) the faces take to reach ``clutch.wear_limit_m``: inf without wear."""
    d = jnp.asarray(depth_per_engagement_m)
    return jnp.where(d > 0, params.clutch.wear_limit_m / jnp.where(d > 0, d, 1.0), jnp.inf)
