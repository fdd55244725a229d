"""Engine torque models: an ideal speed source and a PI speed governor with a power limit."""

from __future__ import annotations

import jax.numpy as jnp

from .params import rpm_to_rad_s

__all__ = ["torque_limit_Nm", "governor_torque_Nm"]


def torque_limit_Nm(engine, speed_rad_s, xp=jnp):
    """Largest torque the engine can give at ``speed_rad_s`` [N·m]: the rated torque
    P_rated/ω_rated below the rated speed, constant power P_rated/ω above it."""
    return engine.power_limit_W / xp.maximum(speed_rad_s, rpm_to_rad_s(engine.rated_speed_rpm))


def governor_torque_Nm(engine, speed_rad_s, integral_Nm, xp=jnp):
    """PI governor torque ``clip(K_p·(ω_set − ω_e) + x_i, 0, T_lim(ω_e))`` [N·m], where
    ``x_i`` is the integral state [N·m] (kept in ``[0, T_lim]`` by the caller: anti-windup)."""
    error = rpm_to_rad_s(engine.speed_rpm) - speed_rad_s
    return xp.clip(engine.governor_kp_Nms_rad * error + integral_Nm, 0.0, torque_limit_Nm(engine, speed_rad_s, xp))
