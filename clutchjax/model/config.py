"""Static simulation configuration: time step, duration, grid, what to save, smoothing.

Configuration only: whether a step resolves the shafts is the driveline's question
(:func:`clutchjax.model.driveline.check_step`), how the thermal field is sub-cycled the thermal
model's (:func:`clutchjax.model.thermal.thermal_plan`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .params import ParameterError, _numbers, _plain, short_repr, check_number, is_real_number

__all__ = ["SimConfig"]


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Static configuration of a simulation (hashable; changing it recompiles).

    Every value is checked on construction (:class:`ParameterError` naming the field, the
    value and the valid range). Numbers may be Python or NumPy scalars (or 0-d NumPy arrays),
    stored as the Python numbers they hold; strings, bools, NaN and inf are refused. Valid
    ranges: dt_s (0, 0.1] s; t_end_s and save_dt_s (0, 3600] s; lockup_smoothing (0, 0.5];
    jerk_filter_s (0, 1] s; response_speed_fraction (0, 1]; thermal_dt_s (0, 1] s or None;
    peak_sharpness_per_K (0, 1e6] 1/K; jerk_sharpness_s3_rad (0, 1e3] s³/rad; the two
    line fractions [0, 1]; n_radial and n_axial whole numbers in [3, 20001] (8.0 is taken
    as 8, 8.5 is refused); thermal_modes None or a whole number in [1, 20001], at most
    n_radial; thermal_solver 'modal' or 'explicit'; snapshot_times_s a tuple of finite
    times ≥ 0 s.

    Attributes:
        dt_s: driveline time step [s]. Must resolve the shortest natural period of the
            shafts (:func:`clutchjax.model.driveline.check_step`): an error above 1/10 of it, a warning above 1/30.
        t_end_s: simulated duration [s] (past lock-up into the locked phase).
        save_dt_s: interval of the saved (decimated) histories [s]; rounded to a multiple
            of ``dt_s``. Scalar metrics are accumulated every step regardless.
        lockup_smoothing: relative corner width ε of the smooth clip that turns the stick
            torque into the friction torque (:func:`clutchjax.model.friction.smooth_clip`);
            0 < ε ≤ 0.5. The smoothed model tends to the hard switch as ε → 0.
        jerk_filter_s: time constant τ [s] of the speed sensor through which jerk is
            measured (two cascaded first-order lags); see :mod:`clutchjax.model.metrics`.
        response_speed_fraction: the response time is when the driven disc first reaches
            this fraction of the input speed.
        thermal: solve the friction disc's temperature field in the same scan.
        n_radial, n_axial: thermal grid nodes along r and z (paper: 401 × 61; at least 3).
        thermal_dt_s: thermal step [s]; ``None`` picks the largest stable step that is a
            whole multiple (or fraction) of ``dt_s``. An unstable value is an error.
        snapshot_times_s: times at which the whole field is saved [s] (the first saved
            point at or after each; the paper shows 0.1, 0.4, 0.6, 1.0, 2.0, 3.0 s).
        peak_sharpness_per_K: sharpness β [1/K] of the smooth maximum
            (1/β)·log Σ exp(β·T) over the face nodes and thermal steps that gives the
            differentiable ``peak_temperature_smooth_C``; it exceeds the true peak by at
            most log(count)/β and converges to it as β grows.
        jerk_sharpness_s3_rad: sharpness β_J [s³/rad] of the smooth maximum
            (1/β_J)·log Σ exp(β_J·|J|) over all steps that gives the differentiable
            ``peak_jerk_smooth_rad_s3``; it exceeds the true peak by at most
            log(n_steps)/β_J (1030 rad/s³ for 3 s at 1e-4 s, 0.4 % of the paper's peak) and in
            practice by log(steps near the peak)/β_J; it converges to the peak as β_J grows.
        axial_line_r_fraction: the axial line (the paper's node (398, :)) is at the radial
            node nearest r1 + fraction·(r2 − r1); default 398/400.
        radial_line_z_fraction: the radial line (the paper's node (:, 60)) is at the axial
            node nearest fraction·H_f; default 1, the friction face.
        thermal_solver: ``"modal"`` (the default: exact in time per macro step, in the
            operator's eigen-modes, :mod:`clutchjax.model.modal`) or ``"explicit"`` (the
            paper's FTCS stencil, Eq. 16–17, the reference the tests compare with).
        thermal_modes: radial modes the modal solver keeps (a whole number in
            [1, n_radial]); ``None`` picks them by the rule of
            :func:`clutchjax.model.thermal.choose_modes`.
    """

    dt_s: float = 1e-4
    t_end_s: float = 3.0
    save_dt_s: float = 1e-3
    lockup_smoothing: float = 1e-4
    jerk_filter_s: float = 1e-3
    response_speed_fraction: float = 0.1
    thermal: bool = True
    n_radial: int = 401
    n_axial: int = 61
    thermal_dt_s: float | None = None
    snapshot_times_s: tuple = (0.1, 0.4, 0.6, 1.0, 2.0, 3.0)
    peak_sharpness_per_K: float = 10.0
    jerk_sharpness_s3_rad: float = 1e-2
    axial_line_r_fraction: float = 398 / 400
    radial_line_z_fraction: float = 1.0
    thermal_solver: str = "modal"
    thermal_modes: int | None = None

    def __post_init__(self):
        # Every value is checked, and a NumPy scalar (or 0-d array) is stored as the Python
        # number it holds: the config is static (hashed, compiled in), and np.float32(1e-4)
        # must give the same program as 1e-4 does.
        checks = [
            ("dt_s", 0.0, 0.1, "s"),
            ("t_end_s", 0.0, 3600.0, "s"),
            ("save_dt_s", 0.0, 3600.0, "s"),
            ("lockup_smoothing", 0.0, 0.5, "-"),
            ("jerk_filter_s", 0.0, 1.0, "s"),
            ("response_speed_fraction", 0.0, 1.0, "-"),
            ("peak_sharpness_per_K", 0.0, 1e6, "1/K"),
            ("jerk_sharpness_s3_rad", 0.0, 1e3, "s³/rad"),
            ("axial_line_r_fraction", -1e-12, 1.0, "-"),
            ("radial_line_z_fraction", -1e-12, 1.0, "-"),
        ]
        if self.thermal_dt_s is not None:
            checks.append(("thermal_dt_s", 0.0, 1.0, "s"))
        for name, lo, hi, unit in checks:
            object.__setattr__(self, name, check_number(f"config.{name}", getattr(self, name), lo, hi, unit, lo_open=True, scalar=True, what="a finite number"))
        for name, lo, hi in (("n_radial", 3, 20001), ("n_axial", 3, 20001)):
            value = _plain(getattr(self, name))
            whole = is_real_number(value) and (isinstance(value, int) or (math.isfinite(value) and float(value).is_integer()))
            if not whole or not lo <= value <= hi:
                raise ParameterError(f"config.{name} = {short_repr(value)} must be an integer in [{lo}, {hi}] (grid nodes)")
            object.__setattr__(self, name, int(value))
        if not isinstance(self.thermal_solver, str) or self.thermal_solver not in ("modal", "explicit"):
            raise ParameterError(f"config.thermal_solver = {short_repr(self.thermal_solver)} must be 'modal' or 'explicit'")
        if self.thermal_modes is not None:
            value = _plain(self.thermal_modes)
            whole = is_real_number(value) and (isinstance(value, int) or (math.isfinite(value) and float(value).is_integer()))
            if not whole or not 1 <= value <= self.n_radial:
                raise ParameterError(
                    f"config.thermal_modes = {short_repr(value)} must be None or an integer in [1, {self.n_radial}] (radial modes, at most n_radial)"
                )
            object.__setattr__(self, "thermal_modes", int(value))
        if isinstance(self.thermal, np.bool_):
            object.__setattr__(self, "thermal", bool(self.thermal))
        if not isinstance(self.thermal, bool):
            raise ParameterError(f"config.thermal = {short_repr(self.thermal)} must be True or False")
        times = self.snapshot_times_s
        if not isinstance(times, tuple) or any(not is_real_number(t) or not np.isfinite(_numbers(t)) or t < 0 for t in times):
            raise ParameterError(f"config.snapshot_times_s = {short_repr(times)} must be a tuple of times >= 0 s (finite numbers)")
        object.__setattr__(self, "snapshot_times_s", tuple(_plain(t) for t in times))
        if self.t_end_s < self.dt_s:
            raise ParameterError(f"config.t_end_s = {self.t_end_s:g} must be at least config.dt_s = {self.dt_s:g} s")
        if self.save_dt_s < self.dt_s:
            raise ParameterError(f"config.save_dt_s = {self.save_dt_s:g} must be at least config.dt_s = {self.dt_s:g} s")
        if self.jerk_filter_s < 2 * self.dt_s:
            raise ParameterError(f"config.jerk_filter_s = {self.jerk_filter_s:g} must be at least 2·dt_s = {2 * self.dt_s:g} s")
        if self.t_end_s / self.dt_s > 50_000_000:  # before n_steps rounds it (an inf ratio would not round)
            raise ParameterError(
                f"config.dt_s = {self.dt_s:g} s makes t_end_s/dt_s = {self.t_end_s / self.dt_s:.4g} steps, more than the 5e7 allowed; "
                f"valid: dt_s >= {self.t_end_s / 5e7:.3g} s for t_end_s = {self.t_end_s:g} s"
            )

    @property
    def n_steps(self) -> int:
        """Number of driveline steps, round(t_end/dt)."""
        return max(1, int(round(self.t_end_s / self.dt_s)))

    @property
    def save_every(self) -> int:
        """Steps between saved history points."""
        return max(1, int(round(self.save_dt_s / self.dt_s)))
