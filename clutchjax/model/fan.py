"""Lift-fan load torque, paper Eq. 6."""

from __future__ import annotations

import jax.numpy as jnp

from .params import rpm_to_rad_s

__all__ = ["fan_load_Nm"]


def fan_load_Nm(fan, speed_rad_s, xp=jnp):
    """Load torque of the lift fan T_v(ω_v) [N·m], Eq. 6, opposing rotation:

    ``a·exp(ω/(b·ω_0)) − c`` for ``ω/ω_0 ≥ cut_in`` (0.1126), 0 below.

    The printed branches meet at the cut-in to within 0.02 N·m (the expression is
    −0.015 N·m there); the load is floored at 0 so that it is continuous. Above ω_0 the
    exponential is extrapolated. For negative speeds the load changes sign."""
    omega0 = rpm_to_rad_s(fan.reference_speed_rpm)
    x = xp.abs(speed_rad_s) / omega0
    curve = fan.load_scale_Nm * xp.exp(xp.minimum(x, 10.0) / fan.load_rate) - fan.load_offset_Nm
    load = xp.where(x >= fan.cut_in_ratio, xp.maximum(curve, 0.0), 0.0)
    return xp.sign(speed_rad_s) * load
