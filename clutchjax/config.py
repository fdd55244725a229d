"""Static simulation configuration: time step, duration, what to save, smoothing."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from .params import ParameterError, Params, _numbers, _plain, _show, check_number, is_real_number

__all__ = ["SimConfig", "natural_periods_s", "check_step", "StepWarning"]


class StepWarning(UserWarning):
    """The time step resolves the shortest shaft mode only coarsely."""


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Static configuration of a simulation (hashable; changing it recompiles).

    Every value is checked on construction (:class:`ParameterError` naming the field, the
    value and the valid range). Numbers may be Python or NumPy scalars (or 0-d NumPy arrays),
    stored as the Python numbers they hold; strings, bools, NaN and inf are refused. Valid
    ranges: dt_s (0, 0.1] s; t_end_s and save_dt_s (0, 3600] s; lockup_smoothing (0, 0.5];
    jerk_filter_s (0, 1] s; response_speed_fraction (0, 1]; thermal_dt_s (0, 1] s or None;
    peak_sharpness_per_K (0, 1e6] 1/K; jerk_sharpness_s3_per_rad (0, 1e3] s³/rad; the two
    line fractions [0, 1]; n_radial and n_axial whole numbers in [3, 20001] (8.0 is taken
    as 8, 8.5 is refused); snapshot_times_s a tuple of finite times ≥ 0 s.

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
        jerk_sharpness_s3_per_rad: sharpness β_J [s³/rad] of the smooth maximum
            (1/β_J)·log Σ exp(β_J·|J|) over all steps that gives the differentiable
            ``peak_jerk_smooth_rad_s3``; it exceeds the true peak by at most
            log(n_steps)/β_J (1030 rad/s³ for 3 s at 1e-4 s, 0.4 % of the paper's peak) and in
            practice by log(steps near the peak)/β_J; it converges to the peak as β_J grows.
        axial_line_r_fraction: the axial line (the paper's node (398, :)) is at the radial
            node nearest r1 + fraction·(r2 − r1); default 398/400.
        radial_line_z_fraction: the radial line (the paper's node (:, 60)) is at the axial
            node nearest fraction·H_f; default 1, the friction face.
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
    jerk_sharpness_s3_per_rad: float = 1e-2
    axial_line_r_fraction: float = 398 / 400
    radial_line_z_fraction: float = 1.0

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
            ("jerk_sharpness_s3_per_rad", 0.0, 1e3, "s³/rad"),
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
                raise ParameterError(f"config.{name} = {_show(value)} must be an integer in [{lo}, {hi}] (grid nodes)")
            object.__setattr__(self, name, int(value))
        if isinstance(self.thermal, np.bool_):
            object.__setattr__(self, "thermal", bool(self.thermal))
        if not isinstance(self.thermal, bool):
            raise ParameterError(f"config.thermal = {_show(self.thermal)} must be True or False")
        times = self.snapshot_times_s
        if not isinstance(times, tuple) or any(not is_real_number(t) or not np.isfinite(_numbers(t)) or t < 0 for t in times):
            raise ParameterError(f"config.snapshot_times_s = {_show(times)} must be a tuple of times >= 0 s (finite numbers)")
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


def _check_damping(params, dt):
    """The explicit dampers (and the governor's proportional gain) are stable while
    dt·c/I < 2 and free of step-to-step oscillation below 1; we require < 1."""
    e, s, c, f = params.engine, params.shafts, params.clutch, params.fan
    ie, i1, i2, iv = (float(x) for x in (e.inertia_kg_m2, c.inertia_driving_kg_m2, c.inertia_driven_kg_m2, f.inertia_kg_m2))
    terms = [
        ("clutch.damping_driving_N_m_s", float(c.damping_driving_N_m_s), 1 / i1),
        ("clutch.damping_driven_N_m_s", float(c.damping_driven_N_m_s), 1 / i2),
        ("fan.damping_N_m_s", float(f.damping_N_m_s), 1 / iv),
        ("shafts.output_damping_N_m_s", float(s.output_damping_N_m_s), 1 / i2 + 1 / iv),
    ]
    if e.model == "governed":
        terms += [
            ("engine.damping_N_m_s", float(e.damping_N_m_s), 1 / ie),
            ("engine.governor_kp_N_m_s", float(e.governor_kp_N_m_s), 1 / ie),
            ("shafts.input_damping_N_m_s", float(s.input_damping_N_m_s), 1 / ie + 1 / i1),
        ]
    else:
        terms.append(("shafts.input_damping_N_m_s", float(s.input_damping_N_m_s), 1 / i1))
    for name, value, inv_inertia in terms:
        if dt * value * inv_inertia >= 1.0:
            raise ParameterError(
                f"{name} = {value:g} is too large for dt_s = {dt:g} s: the explicit damping needs dt·c/I < 1 "
                f"(here {dt * value * inv_inertia:.3g}); valid: {name} < {1 / (dt * inv_inertia):.4g}"
            )


def check_step(params: Params, config: SimConfig | float) -> float:
    """Check that the time step (``config.dt_s``, or a step in s) resolves the shortest natural period. Returns the number
    of steps per shortest period. Raises :class:`ParameterError` below 10 steps per period
    (the explicit scheme is inaccurate and, below π, unstable), warns below 30.

    ``config`` is a :class:`SimConfig` or a step [s]: a real number in (0, 0.1] s, as
    ``SimConfig.dt_s`` (not a string, a bool, NaN or inf), checked first. With traced or
    batched parameters the periods cannot be computed here and NaN is returned (the caller
    checks each sample, as :func:`clutchjax.run_batch` does)."""
    if isinstance(config, SimConfig):
        dt = config.dt_s
    elif is_real_number(config) or isinstance(config, (bool, np.bool_, str)):
        dt = check_number("dt_s", config, 0.0, 0.1, "s", lo_open=True, scalar=True, what="a finite number")
    else:
        raise ParameterError(f"config = {_show(config)} must be a clutchjax.SimConfig or a time step dt_s in (0, 0.1] s, got {type(config).__name__}")
    try:
        p = natural_periods_s(params)
    except (TypeError, ValueError):
        return float("nan")  # traced or batched parameters: checked by the caller
    _check_damping(params, dt)
    shortest = min(p["slipping"] + p["locked"])
    ratio = shortest / dt
    if ratio < 10:
        raise ParameterError(
            f"dt_s = {dt:g} s does not resolve the shortest shaft period {shortest:.3g} s ({ratio:.1f} steps per period); valid: dt_s <= {shortest / 10:.3g} s"
        )
    if ratio < 30:
        warnings.warn(
            f"dt_s = {dt:g} s gives only {ratio:.1f} steps per shortest shaft period ({shortest:.3g} s); use dt_s <= {shortest / 30:.3g} s for accuracy",
            StepWarning,
            stacklevel=3,
        )
    return ratio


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


def thermal_plan(params: Params, config: SimConfig) -> ThermalPlan:
    """Choose the thermal sub-cycling for ``config`` (or check the user's ``thermal_dt_s``).

    Raises:
        ParameterError: when ``config.thermal_dt_s`` exceeds the stable step (Eq. 18), or is
            neither a whole multiple nor a whole fraction of ``dt_s``.
    """
    from .thermal import stable_step_s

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
