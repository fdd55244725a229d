"""Static simulation configuration: time step, duration, what to save, smoothing."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from .params import ParameterError, Params

__all__ = ["SimConfig", "natural_periods_s", "check_step", "StepWarning"]


class StepWarning(UserWarning):
    """The time step resolves the shortest shaft mode only coarsely."""


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Static configuration of a simulation (hashable; changing it recompiles).

    Attributes:
        dt_s: driveline time step [s]. Must resolve the shortest natural period of the
            shafts (:func:`check_step`): an error above 1/10 of it, a warning above 1/30.
        t_end_s: simulated duration [s] (past lock-up into the locked phase).
        save_dt_s: interval of the saved (decimated) histories [s]; rounded to a multiple
            of ``dt_s``. Scalar metrics are accumulated every step regardless.
        lockup_smoothing: relative corner width ε of the smooth clip that turns the stick
            torque into the friction torque (:func:`clutchjax.friction.smooth_clip`);
            0 < ε ≤ 0.5. The smoothed model tends to the hard switch as ε → 0.
        jerk_filter_s: time constant τ [s] of the speed sensor through which jerk is
            measured (two cascaded first-order lags); see :mod:`clutchjax.metrics`.
        response_speed_fraction: the response time is when the driven disc first reaches
            this fraction of the input speed.
    """

    dt_s: float = 1e-4
    t_end_s: float = 3.0
    save_dt_s: float = 1e-3
    lockup_smoothing: float = 1e-3
    jerk_filter_s: float = 1e-3
    response_speed_fraction: float = 0.1

    def __post_init__(self):
        checks = [
            ("dt_s", self.dt_s, 0.0, 0.1, "s"),
            ("t_end_s", self.t_end_s, 0.0, 3600.0, "s"),
            ("save_dt_s", self.save_dt_s, 0.0, 3600.0, "s"),
            ("lockup_smoothing", self.lockup_smoothing, 0.0, 0.5, "-"),
            ("jerk_filter_s", self.jerk_filter_s, 0.0, 1.0, "s"),
            ("response_speed_fraction", self.response_speed_fraction, 0.0, 1.0, "-"),
        ]
        for name, value, lo, hi, unit in checks:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"config.{name} = {value!r} must be a finite number in ({lo:g}, {hi:g}] {unit}")
            if not lo < value <= hi:
                raise ParameterError(f"config.{name} = {value:g} is outside the valid range ({lo:g}, {hi:g}] {unit}")
        if self.t_end_s < self.dt_s:
            raise ParameterError(f"config.t_end_s = {self.t_end_s:g} must be at least config.dt_s = {self.dt_s:g} s")
        if self.save_dt_s < self.dt_s:
            raise ParameterError(f"config.save_dt_s = {self.save_dt_s:g} must be at least config.dt_s = {self.dt_s:g} s")
        if self.jerk_filter_s < 2 * self.dt_s:
            raise ParameterError(f"config.jerk_filter_s = {self.jerk_filter_s:g} must be at least 2·dt_s = {2 * self.dt_s:g} s")
        if self.n_steps > 50_000_000:
            raise ParameterError(f"config: t_end_s/dt_s = {self.n_steps} steps is more than the 5e7 allowed")

    @property
    def n_steps(self) -> int:
        """Number of driveline steps, round(t_end/dt)."""
        return max(1, int(round(self.t_end_s / self.dt_s)))

    @property
    def save_every(self) -> int:
        """Steps between saved history points."""
        return max(1, int(round(self.save_dt_s / self.dt_s)))


def natural_periods_s(params: Params) -> dict:
    """Undamped natural periods [s] of the slipping (4-DOF, Eq. 1) and locked (3-DOF,
    Eq. 2) driveline, from the eigenvalues of M⁻¹K (rigid-body modes excluded). With the
    ideal speed source the engine is fixed. Returns ``{"slipping": [...], "locked": [...]}``,
    shortest first."""
    e, s, c, f = params.engine, params.shafts, params.clutch, params.fan
    kec, kcv = float(s.input_stiffness_N_m_rad), float(s.output_stiffness_N_m_rad)
    ie, i1, i2, iv = (float(x) for x in (e.inertia_kg_m2, c.inertia_driving_kg_m2, c.inertia_driven_kg_m2, f.inertia_kg_m2))
    ideal = e.model == "ideal"

    def periods(inertias, springs):
        n = len(inertias)
        k = np.zeros((n, n))
        for a, b, kk in springs:
            for i, j, sgn in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
                if i is not None and j is not None:
                    k[i, j] += sgn * kk
        lam = np.linalg.eigvals(np.diag(1.0 / np.asarray(inertias)) @ k).real
        lam = np.sort(lam[lam > 1e-9 * max(lam.max(), 1e-30)])[::-1]
        return [2 * math.pi / math.sqrt(x) for x in lam]

    if ideal:  # engine held: its node is ground (None)
        slipping = periods([i1, i2, iv], [(None, 0, kec), (1, 2, kcv)])
        locked = periods([i1 + i2, iv], [(None, 0, kec), (0, 1, kcv)])
    else:
        slipping = periods([ie, i1, i2, iv], [(0, 1, kec), (2, 3, kcv)])
        locked = periods([ie, i1 + i2, iv], [(0, 1, kec), (1, 2, kcv)])
    return {"slipping": slipping, "locked": locked}


def check_step(params: Params, config: SimConfig | float) -> float:
    """Check that the time step (``config.dt_s``, or a step in s) resolves the shortest natural period. Returns the number
    of steps per shortest period. Raises :class:`ParameterError` below 10 steps per period
    (the explicit scheme is inaccurate and, below π, unstable), warns below 30."""
    try:
        p = natural_periods_s(params)
    except (TypeError, ValueError):
        return float("nan")  # traced or batched parameters: checked by the caller
    dt = config.dt_s if isinstance(config, SimConfig) else float(config)
    shortest = min(p["slipping"] + p["locked"])
    ratio = shortest / dt
    if ratio < 10:
        raise ParameterError(
            f"dt_s = {dt:g} s does not resolve the shortest shaft period {shortest:.3g} s "
            f"({ratio:.1f} steps per period); valid: dt_s <= {shortest / 10:.3g} s"
        )
    if ratio < 30:
        warnings.warn(
            f"dt_s = {dt:g} s gives only {ratio:.1f} steps per shortest shaft period ({shortest:.3g} s); "
            f"use dt_s <= {shortest / 30:.3g} s for accuracy",
            StepWarning,
            stacklevel=3,
        )
    return ratio
