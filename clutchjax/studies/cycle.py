"""Duty cycles: engagements, holds, releases and coasts in sequence, the state carried
through every phase.

A :class:`~clutchjax.studies.schedule.Schedule` lists the phases. The phases with the clutch
pressed (``engage``, ``hold``, ``release``) are ordinary runs of the coupled model
(:class:`~clutchjax.sim.simulate.Simulation`), each started from the state the previous phase
ended in (speeds, shaft twists, governor, temperature field, wear) and each with its own
pressure:

- ``engage``: the phase's profile from the phase start, at the phase's engine speed (the
  governor's set speed stays at it until the next engagement);
- ``hold``: the pressure the previous phase ended with, held constant;
- ``release``: that pressure falling linearly to zero over the phase's ramp, then zero.

A ``coast`` (the clutch open, minutes long) is not stepped at the driveline's 1e-4 s: the two
sides are independent rigid bodies (:func:`clutchjax.model.driveline.coast_step`; the shaft modes
have died out within a few tens of ms, and their remaining energy is booked as damped), and
the field cools by the exact conduction operator of the grid with the rim convection as a
sink (:func:`clutchjax.model.thermal.cool`), at steps of ``CycleConfig.coast_dt_s`` (0.1 s).

Temperature fade is on by default in a cycle (``Schedule.fade``): the friction coefficient
follows the μ(T) table at the face temperature (``thermal.coupling = "two-way"``), so an
engagement on a hot disc locks later. Wear (:mod:`clutchjax.model.wear`) accumulates from zero.

:class:`Cycle` validates once and runs many times (under ``jax.grad`` too: the engagement
profiles, the parameters and the coast durations are differentiable); :func:`run_cycle`
is one validated call.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..model import driveline as dl
from ..model import thermal
from ..model.pytree import pytree_dataclass
from ..model.config import SimConfig
from ..model.params import ParameterError, Params, short_repr, check_number, validate
from ..model.pressure import as_profile, pressure_Pa
from .schedule import Schedule
from ..sim.simulate import Simulation
from ..model.state import State, check_state
from ..model.state import initial_state as _initial_state  # __call__'s argument of that name would shadow it
from ..model.wear import engagements_to_limit, wear_radii_m

__all__ = ["CycleConfig", "Cycle", "run_cycle", "CycleResult", "PhaseSummary", "CycleHistory", "CycleEnergy", "KIND_CODES", "PHASE_FIELDS"]

KIND_CODES = {"engage": 0, "hold": 1, "release": 2, "coast": 3}
COAST_POINTS = 120  # saved points per coast by default


@dataclasses.dataclass(frozen=True)
class CycleConfig:
    """Static configuration of a cycle (hashable; changing it recompiles).

    Attributes:
        sim: the :class:`~clutchjax.model.config.SimConfig` of the pressed phases (step, saved
            interval, grid, smoothing, thermal on or off); each phase runs it with
            ``t_end_s`` set to its duration and no field snapshots.
        coast_dt_s: the coast step [s], in (0, 10]: one cool-down step of the field, with the
            convection at the driven disc's speed of that step. 0.1 s agrees with the
            explicit solver within about 1e-3 K on the paper's grid (``tests/test_cycle.py``
            checks 0.01 K); the error falls as the square of the step.
        coast_substep_s: the driveline's step within a coast step [s], in (0, coast_dt_s]:
            the two rigid bodies are explicit (Heun), so it must stay below the governor's
            and the fan's time scales (about 0.02 s for the built-in set).
        coast_save_dt_s: interval of the saved coast history [s], in [coast_dt_s, 3600], or
            None (default): 120 points per coast, at least ``coast_dt_s`` apart (each saved
            point transforms the field back from the operator's modes, a few ms on the
            paper's grid).
    """

    sim: SimConfig = SimConfig(snapshot_times_s=())
    coast_dt_s: float = 0.1
    coast_substep_s: float = 1e-2
    coast_save_dt_s: float | None = None

    def __post_init__(self):
        if not isinstance(self.sim, SimConfig):
            raise ParameterError(f"CycleConfig.sim = {short_repr(self.sim)} must be a clutchjax.SimConfig")
        object.__setattr__(self, "coast_dt_s", check_number("CycleConfig.coast_dt_s", self.coast_dt_s, 0.0, 10.0, "s", lo_open=True, scalar=True))
        object.__setattr__(
            self,
            "coast_substep_s",
            check_number("CycleConfig.coast_substep_s", self.coast_substep_s, 0.0, self.coast_dt_s, "s", lo_open=True, scalar=True, why="at most coast_dt_s"),
        )
        if self.coast_save_dt_s is not None:
            object.__setattr__(
                self,
                "coast_save_dt_s",
                check_number("CycleConfig.coast_save_dt_s", self.coast_save_dt_s, self.coast_dt_s, 3600.0, "s", scalar=True, why="at least coast_dt_s"),
            )


# -- Results.


@pytree_dataclass
class PhaseSummary:
    """One phase of a cycle, in numbers (all scalars; NaN where a value does not apply:
    the engagement metrics outside ``engage`` phases, temperatures without the field).

    Attributes:
        index: phase number from 0; kind_code: :data:`KIND_CODES`.
        start_time_s, duration_s: when the phase starts in the cycle and how long it lasts [s].
        speed_rpm: the governor's set speed during the phase [r/min].
        engagement_time_s: lock-up time from the phase start [s] (NaN: not locked).
        locked: 1.0 when the clutch is locked at the end of the phase.
        friction_work_J, engine_work_J, damping_loss_J, load_work_J: the phase's work terms [J].
        settling_J: the part of a coast's damping that is the energy of the shaft modes it
            does not resolve (their relative motion when the clutch opens, and the springs'
            relaxation as the load falls) [J]; 0 for the pressed phases.
        peak_torque_Nm, peak_jerk_rad_s3: the phase's largest |T_f| and sensor jerk.
        start_temperature_max_C, end_temperature_max_C: the disc's hottest node at the start
            and the end of the phase [°C]; peak_temperature_C, peak_temperature_time_s: the
            hottest during the phase and when, from the phase start [°C, s].
        heat_in_J, convective_loss_J: heat into the disc and convected from its rims [J].
        convective_loss_inner_J, convective_loss_outer_J: a coast's convected heat at r1 and
            at r2 [J] (their sum is convective_loss_J); NaN for the pressed phases, whose
            runs book only the total.
        wear_depth_max_m: depth the phase wore at the outer radius [m].
        end_fan_speed_rad_s, end_slip_rad_s: ω_v and ω_c1 − ω_c2 at the end [rad/s].
    """

    index: Any
    kind_code: Any
    start_time_s: Any
    duration_s: Any
    speed_rpm: Any
    engagement_time_s: Any
    locked: Any
    friction_work_J: Any
    engine_work_J: Any
    damping_loss_J: Any
    load_work_J: Any
    settling_J: Any
    peak_torque_Nm: Any
    peak_jerk_rad_s3: Any
    start_temperature_max_C: Any
    end_temperature_max_C: Any
    peak_temperature_C: Any
    peak_temperature_time_s: Any
    heat_in_J: Any
    convective_loss_J: Any
    convective_loss_inner_J: Any
    convective_loss_outer_J: Any
    wear_depth_max_m: Any
    end_fan_speed_rad_s: Any
    end_slip_rad_s: Any

    @property
    def kind(self) -> str:
        code = int(np.asarray(self.kind_code))
        return next(k for k, v in KIND_CODES.items() if v == code)


PHASE_FIELDS = tuple(f.name for f in dataclasses.fields(PhaseSummary))


@pytree_dataclass
class CycleHistory:
    """The decimated histories of the whole cycle, one row per saved point, times from the
    cycle's start [s] (pressed phases at ``sim.save_dt_s``, coasts at ``coast_save_dt_s``).

    Attributes:
        time_s, phase: time [s] and phase number of each row.
        pressure_Pa, friction_torque_Nm, jerk_rad_s3: as in :class:`~clutchjax.sim.results.History`.
        speed_engine_rad_s, speed_driving_rad_s, speed_driven_rad_s, speed_fan_rad_s [rad/s].
        max_temperature_C, mean_temperature_C, min_temperature_C: the disc's hottest node,
            heat-capacity-weighted mean and coldest node [°C] (NaN without the field).
    """

    time_s: Any
    phase: Any
    pressure_Pa: Any
    friction_torque_Nm: Any
    jerk_rad_s3: Any
    speed_engine_rad_s: Any
    speed_driving_rad_s: Any
    speed_driven_rad_s: Any
    speed_fan_rad_s: Any
    max_temperature_C: Any
    mean_temperature_C: Any
    min_temperature_C: Any


@pytree_dataclass
class CycleEnergy:
    """The energy balance of the whole cycle [J].

    ``engine_work_J = kinetic_energy_change_J + spring_energy_change_J + damping_loss_J +
    load_work_J + friction_work_J + energy_residual_J``, and for the disc ``heat_in_J =
    heat_content_change_J + convective_loss_J + thermal_energy_residual_J`` with
    ``heat_in_J = η·(2/N)·friction_work_J`` (two faces of one disc). ``settling_J`` is the
    part of the damping that the coasts book for the shaft modes they do not resolve."""

    engine_work_J: Any
    kinetic_energy_change_J: Any
    spring_energy_change_J: Any
    damping_loss_J: Any
    load_work_J: Any
    friction_work_J: Any
    energy_residual_J: Any
    settling_J: Any
    heat_in_J: Any
    convective_loss_J: Any
    heat_content_change_J: Any
    thermal_energy_residual_J: Any


@pytree_dataclass
class CycleResult:
    """What a cycle gives.

    Attributes:
        phases: a :class:`PhaseSummary` of stacked arrays, one entry per phase.
        history: :class:`CycleHistory`.
        energy: :class:`CycleEnergy`.
        final_state: the :class:`~clutchjax.model.state.State` at the end (wear included).
        wear_r_m, wear_depth_m: the wear profile of each face at the end [m] on its radii [m].
        engagements_to_wear_limit: engagements like this cycle's (their mean wear at the
            outer radius) until ``clutch.wear_limit_m`` is reached, counted from new faces.
        peak_temperature_C: the hottest the disc got in the whole cycle [°C].
    """

    phases: PhaseSummary
    history: CycleHistory
    energy: CycleEnergy
    final_state: State
    wear_r_m: Any
    wear_depth_m: Any
    engagements_to_wear_limit: Any
    peak_temperature_C: Any

    @property
    def engagements(self) -> list[dict]:
        """One dict of the :class:`PhaseSummary` numbers per engage phase (Python floats)."""
        codes = np.asarray(self.phases.kind_code)
        rows = []
        for i in np.flatnonzero(codes == KIND_CODES["engage"]):
            rows.append({name: _plain(getattr(self.phases, name)[i]) for name in PHASE_FIELDS if name != "kind_code"})
        return rows


def _plain(x):
    v = np.asarray(x).item()
    return int(v) if isinstance(v, (bool, np.bool_)) else v


# -- The pressure of the phases after an engagement.


@pytree_dataclass
class _Held:
    """The pressure the previous phase ended with [Pa], held."""

    pressure_Pa: Any

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return self.pressure_Pa + 0.0 * t


@pytree_dataclass
class _Released:
    """``pressure_Pa`` falling linearly to zero over ``ramp_s`` [s], then zero."""

    pressure_Pa: Any
    ramp_s: Any

    def unclipped_Pa(self, t, p_max, xp=jnp):
        return self.pressure_Pa * xp.clip(1.0 - t / self.ramp_s, 0.0, 1.0)


# -- The coast.


@dataclasses.dataclass(frozen=True)
class _CoastPlan:
    """Static shape of one coast: ``blocks`` saved points of ``per_block`` coast steps,
    each of ``substeps`` driveline steps."""

    blocks: int
    per_block: int
    substeps: int


def coast_plan(duration_s: float, config: CycleConfig) -> _CoastPlan:
    if config.coast_save_dt_s is None:
        blocks = max(1, min(COAST_POINTS, math.floor(duration_s / config.coast_dt_s + 1e-9)))
    else:
        blocks = max(1, math.ceil(duration_s / config.coast_save_dt_s - 1e-9))
    per_block = max(1, math.ceil(duration_s / blocks / config.coast_dt_s - 1e-9))
    substeps = max(1, math.ceil(duration_s / (blocks * per_block) / config.coast_substep_s - 1e-9))
    return _CoastPlan(blocks, per_block, substeps)


def _field_numbers(grid, field):
    return jnp.max(field), jnp.sum(grid.capacity_J_K * field) / jnp.sum(grid.capacity_J_K), jnp.min(field)


@functools.partial(jax.jit, static_argnames=("plan", "config"))
def run_coast(params, state: State, cooling, duration_s, plan: _CoastPlan, config: CycleConfig):
    """One coast of ``duration_s`` [s] from ``state``: returns (state, tallies, rows), the
    tallies (engine, damping, load, settling) work [J] and the heat convected (2,) at the
    inner and the outer rim [J]."""
    sim = config.sim
    dtype = state.driveline.speed_engine_rad_s.dtype
    duration_s = jnp.asarray(duration_s, dtype)
    dt = duration_s / (plan.blocks * plan.per_block)
    sub = dt / plan.substeps
    c, th = params.clutch, params.thermal
    y, released = dl.open_clutch(params, state.driveline, sim.dt_s)
    field_on = sim.thermal
    grid = thermal.make_grid(c, th, sim.n_radial, sim.n_axial) if field_on else None
    modes = thermal.to_modes(cooling, state.field_C, th.ambient_temperature_C) if field_on else None
    factors = thermal.cooling_factors(cooling, dt) if field_on else None
    zero = jnp.zeros((), dtype)

    def substep(carry, _):
        y, work = carry
        y, out = dl.coast_step(params, y, sub)
        work = tuple(w + sub * p for w, p in zip(work, (out.engine_power_W, out.damping_power_W, out.load_power_W)))
        return (y, work), None

    def coast_step(carry, _):
        y, modes, work, loss = carry
        (y, work), _ = jax.lax.scan(substep, (y, work), None, length=plan.substeps, unroll=min(plan.substeps, 10))
        if field_on:
            speed = y.speed_driven_rad_s if th.disc_speed == "driven" else y.speed_driving_rad_s
            h_in = thermal.convection_coefficient(th, speed, c.radius_inner_m)
            h_out = thermal.convection_coefficient(th, speed, c.radius_outer_m)
            modes, step_loss = thermal.cool(cooling, modes, dt, h_in, h_out, factors)
            loss = loss + step_loss
        return (y, modes, work, loss), None

    def block(carry, b):
        carry, _ = jax.lax.scan(coast_step, carry, None, length=plan.per_block)
        y, modes = carry[0], carry[1]
        if field_on:
            hot, mean, cold = _field_numbers(grid, thermal.from_modes(cooling, modes, th.ambient_temperature_C))
        else:
            hot = mean = cold = jnp.full((), jnp.nan, dtype)
        row = jnp.stack(
            [
                (b + 1) * plan.per_block * dt,
                zero,
                zero,
                zero,
                y.speed_engine_rad_s,
                y.speed_driving_rad_s,
                y.speed_driven_rad_s,
                y.speed_fan_rad_s,
                hot,
                mean,
                cold,
            ]
        )
        return carry, row

    (y, modes, (engine, damping, load), loss), rows = jax.lax.scan(
        block, (y, modes, (zero, zero, zero), jnp.zeros((2,), dtype)), jnp.arange(plan.blocks, dtype=dtype)
    )
    # the twists and the sensor to the final motion (their energy change, millijoules, booked as settled)
    y, released_end = dl.open_clutch(params, y, sim.dt_s)
    settling = released + released_end
    damping = damping + settling
    field = thermal.from_modes(cooling, modes, th.ambient_temperature_C) if field_on else None
    return State(y, field, state.wear_depth_m), (engine, damping, load, settling, loss), rows


@functools.partial(jax.jit, static_argnames=("n_radial", "n_axial"))
def coast_cooling(params, n_radial, n_axial):
    return thermal.cooling_operator(params, n_radial, n_axial)


# -- The cycle.


def _with_speed(params: Params, speed_rpm):
    return dataclasses.replace(params, engine=dataclasses.replace(params.engine, speed_rpm=speed_rpm))


def with_fade(params: Params, fade: bool):
    coupling = "two-way" if fade else params.thermal.coupling
    return dataclasses.replace(params, thermal=dataclasses.replace(params.thermal, coupling=coupling))


class Cycle:
    """A duty cycle prepared for many calls and for ``jax.grad``.

    Built once from concrete parameters, a :class:`~clutchjax.studies.schedule.Schedule` and a
    :class:`CycleConfig`, it validates everything before any computation: the parameters at
    every engagement's speed, the time step, the thermal plan of every pressed phase (each
    phase's duration must be at least ``sim.dt_s``). Then::

        cycle = Cycle(params, schedule)
        result = cycle()                                     # a CycleResult
        hot = lambda coast: cycle(coast_s=(coast, 60.0)).phases.peak_temperature_C[-4]
        jax.grad(hot)(30.0)                                  # d(peak temperature)/d(first coast)

    Args:
        params: :class:`~clutchjax.model.params.Params` (default: the built-in set). With
            ``schedule.fade`` its ``thermal.coupling`` becomes ``"two-way"``.
        schedule: the :class:`~clutchjax.studies.schedule.Schedule`.
        config: :class:`CycleConfig` (default: the paper's step and grid, coasts at 0.1 s).

    Raises:
        ParameterError: a bad type, parameter, schedule or step, named, before anything runs.
    """

    def __init__(self, params: Params | None = None, schedule: Schedule | None = None, config: CycleConfig | None = None):
        params = Params() if params is None else params
        config = CycleConfig() if config is None else config
        if not isinstance(params, Params):
            raise ParameterError(f"params must be a clutchjax.Params, got {type(params).__name__}")
        if not isinstance(schedule, Schedule):
            raise ParameterError(f"schedule must be a clutchjax.Schedule (load_schedule, example_schedule), got {type(schedule).__name__}")
        if not isinstance(config, CycleConfig):
            raise ParameterError(f"config must be a clutchjax.CycleConfig, got {type(config).__name__}")
        validate(params)
        self.params = with_fade(params, schedule.fade and config.sim.thermal)
        self.schedule, self.config = schedule, config
        sim = config.sim
        speeds, speed = [], self.params.engine.speed_rpm
        self._sims: list[Any] = []
        for i, phase in enumerate(schedule.phases):
            if phase.kind == "engage" and phase.speed_rpm is not None:
                speed = phase.speed_rpm
            speeds.append(speed)
            if phase.kind == "coast":
                self._sims.append(coast_plan(phase.duration_s, config))
                continue
            if phase.duration_s < sim.dt_s:
                raise ParameterError(
                    f"{schedule.source}: phase {i + 1} ({phase.kind}): duration_s = {phase.duration_s:g} is shorter than one step; "
                    f"valid: >= {sim.dt_s:g} s (sim.dt_s)"
                )
            phase_config = dataclasses.replace(sim, t_end_s=phase.duration_s, snapshot_times_s=())
            try:
                self._sims.append(Simulation(_with_speed(self.params, speed), phase_config))
            except ParameterError as e:
                raise ParameterError(f"{schedule.source}: phase {i + 1} ({phase.kind}): {e}") from None
        self.speeds_rpm = tuple(float(s) for s in speeds)
        self._coasts = [i for i, p in enumerate(schedule.phases) if p.kind == "coast"]
        self._engages = [i for i, p in enumerate(schedule.phases) if p.kind == "engage"]

    def initial_state(self) -> State:
        """The default start: the steady pre-engagement state (fan at rest, disc at T0) with
        new faces (zero wear)."""
        return _initial_state(self.params, self.config.sim, wear=True)

    def __call__(
        self,
        profiles=None,
        params: Params | None = None,
        coast_s=None,
        initial_state: State | None = None,
        *,
        done: tuple = (),
        on_phase: Callable | None = None,
    ) -> CycleResult:
        """Run the cycle.

        Args:
            profiles: one profile per engage phase (default: the schedule's), for example
                traced ones for a gradient.
            params: parameters for this call (default: the ones built with; may be traced;
                the fade setting and the engagements' speeds are applied to them).
            coast_s: one duration per coast phase [s] (default: the schedule's; may be
                traced: the number of coast steps stays the schedule's).
            initial_state: where the cycle starts (default :meth:`initial_state`); a state
                without wear starts new faces.
            done: ``(summary, history_rows, state)`` of phases already run (a resumed run):
                the cycle continues after them.
            on_phase: called as ``on_phase(index, summary, history_rows, state)`` after each
                phase (the CLI writes its resumable records from it).
        """
        params = self.params if params is None else with_fade(params, self.schedule.fade and self.config.sim.thermal)
        if not isinstance(params, Params):
            raise ParameterError(f"params must be a clutchjax.Params, got {type(params).__name__}")
        profiles = {i: as_profile(q) for i, q in self._per_phase(profiles, self._engages, "profiles", lambda i: self.schedule.phases[i].profile).items()}
        coast_s = self._per_phase(coast_s, self._coasts, "coast_s", lambda i: self.schedule.phases[i].duration_s)
        sim = self.config.sim
        if initial_state is None:
            state = _initial_state(params, sim, wear=True)
        else:
            check_state(initial_state, sim)
            state = initial_state
            if state.wear_depth_m is None:
                state = dataclasses.replace(state, wear_depth_m=jnp.zeros((sim.n_radial,), state.driveline.speed_engine_rad_s.dtype))
        start = state
        cooling = coast_cooling(params, sim.n_radial, sim.n_axial) if (self._coasts and sim.thermal) else None
        summaries, histories = [d[0] for d in done], [d[1] for d in done]
        if done:
            state = done[-1][2]
        t0 = sum((d[0].duration_s for d in done), 0.0)
        last_pressure = self._resume_pressure(params, profiles, len(done))
        for i in range(len(done), len(self.schedule.phases)):
            phase = self.schedule.phases[i]
            phase_params = _with_speed(params, self.speeds_rpm[i])
            if phase.kind == "coast":
                duration = coast_s[i]
                state_new, tallies, rows = run_coast(phase_params, state, cooling, duration, self._sims[i], self.config)
                summary, hist = self._coast_summary(i, t0, duration, state, state_new, tallies, rows)
            else:
                profile = self._pressed_profile(i, profiles, last_pressure)
                result = self._sims[i](profile, params=phase_params, initial_state=state)
                last_pressure = pressure_Pa(profile, jnp.asarray(phase.duration_s), params.clutch.pressure_max_Pa)
                state_new = result.final_state
                summary, hist = self._pressed_summary(i, t0, phase, state, result)
            summaries.append(summary)
            histories.append(hist)
            state = state_new
            if on_phase is not None:
                on_phase(i, summary, hist, state)
            t0 = t0 + summary.duration_s
        return self._assemble(params, start, state, summaries, histories)

    def _per_phase(self, given, indices, name, default):
        if given is None:
            return {i: default(i) for i in indices}
        given = tuple(given)
        if len(given) != len(indices):
            raise ParameterError(f"{name} has {len(given)} entries; the schedule has {len(indices)} such phases")
        return dict(zip(indices, given))

    def _pressed_profile(self, i, profiles, last_pressure):
        """The profile of pressed phase ``i``: its own (engage), or the pressure the phase
        before ended with, held (hold) or ramped down (release)."""
        phase = self.schedule.phases[i]
        if phase.kind == "engage":
            return profiles[i]
        if phase.kind == "hold":
            return _Held(last_pressure)
        return _Released(last_pressure, phase.ramp_s)

    def _resume_pressure(self, params, profiles, n_done):
        """The pressure the phase before ``n_done`` ended with (for a hold or a release):
        the same replay as the run's, without the runs."""
        pressure = jnp.zeros(())
        for i, phase in enumerate(self.schedule.phases[:n_done]):
            if phase.kind == "coast":
                pressure = jnp.zeros(())
            else:
                pressure = pressure_Pa(self._pressed_profile(i, profiles, pressure), jnp.asarray(phase.duration_s), params.clutch.pressure_max_Pa)
        return pressure

    def _pressed_summary(self, i, t0, phase, start: State, result):
        m, th = result.metrics, result.thermal
        dtype = m.friction_work_J.dtype
        nan = jnp.full((), jnp.nan, dtype)
        engage = phase.kind == "engage"
        wear = result.final_state.wear_depth_m[-1] - start.wear_depth_m[-1]
        summary = PhaseSummary(
            index=jnp.asarray(float(i), dtype),
            kind_code=jnp.asarray(float(KIND_CODES[phase.kind]), dtype),
            start_time_s=jnp.asarray(t0, dtype),
            duration_s=jnp.asarray(phase.duration_s, dtype),
            speed_rpm=jnp.asarray(self.speeds_rpm[i], dtype),
            engagement_time_s=m.engagement_time_s if engage else nan,
            locked=m.locked.astype(dtype),
            friction_work_J=m.friction_work_J,
            engine_work_J=m.engine_work_J,
            damping_loss_J=m.damping_loss_J,
            load_work_J=m.load_work_J,
            settling_J=jnp.zeros((), dtype),
            peak_torque_Nm=m.peak_torque_Nm,
            peak_jerk_rad_s3=m.peak_jerk_rad_s3,
            start_temperature_max_C=jnp.max(start.field_C) if th is not None else nan,
            end_temperature_max_C=th.metrics.final_peak_temperature_C if th is not None else nan,
            peak_temperature_C=th.metrics.peak_temperature_C if th is not None else nan,
            peak_temperature_time_s=th.metrics.peak_temperature_time_s if th is not None else nan,
            heat_in_J=th.metrics.heat_in_J if th is not None else jnp.zeros((), dtype),
            convective_loss_J=th.metrics.convective_loss_J if th is not None else jnp.zeros((), dtype),
            convective_loss_inner_J=nan,
            convective_loss_outer_J=nan,
            wear_depth_max_m=wear,
            end_fan_speed_rad_s=m.final_fan_speed_rad_s,
            end_slip_rad_s=m.final_slip_rad_s,
        )
        h = result.history
        keep = slice(1, None) if i > 0 else slice(None)  # row 0 repeats the previous phase's last row
        n = h.time_s[keep].shape[0]
        if th is not None:
            temps = (th.history.peak_temperature_C[keep], th.history.mean_temperature_C[keep], th.history.min_temperature_C[keep])
        else:
            temps = (jnp.full((n,), jnp.nan, dtype),) * 3
        hist = CycleHistory(
            time_s=t0 + h.time_s[keep],
            phase=jnp.full((n,), float(i), dtype),
            pressure_Pa=h.pressure_Pa[keep],
            friction_torque_Nm=h.friction_torque_Nm[keep],
            jerk_rad_s3=h.jerk_rad_s3[keep],
            speed_engine_rad_s=h.speed_engine_rad_s[keep],
            speed_driving_rad_s=h.speed_driving_rad_s[keep],
            speed_driven_rad_s=h.speed_driven_rad_s[keep],
            speed_fan_rad_s=h.speed_fan_rad_s[keep],
            max_temperature_C=temps[0],
            mean_temperature_C=temps[1],
            min_temperature_C=temps[2],
        )
        return summary, hist

    def _coast_summary(self, i, t0, duration, start: State, end: State, tallies, rows):
        engine, damping, load, settling, loss = tallies
        dtype = engine.dtype
        nan = jnp.full((), jnp.nan, dtype)
        zero = jnp.zeros((), dtype)
        y = end.driveline
        field_on = start.field_C is not None
        summary = PhaseSummary(
            index=jnp.asarray(float(i), dtype),
            kind_code=jnp.asarray(float(KIND_CODES["coast"]), dtype),
            start_time_s=jnp.asarray(t0, dtype),
            duration_s=jnp.asarray(duration, dtype),
            speed_rpm=jnp.asarray(self.speeds_rpm[i], dtype),
            engagement_time_s=nan,
            locked=zero,
            friction_work_J=zero,
            engine_work_J=engine,
            damping_loss_J=damping,
            load_work_J=load,
            settling_J=settling,
            peak_torque_Nm=zero,
            peak_jerk_rad_s3=zero,
            start_temperature_max_C=jnp.max(start.field_C) if field_on else nan,
            end_temperature_max_C=jnp.max(end.field_C) if field_on else nan,
            peak_temperature_C=jnp.max(start.field_C) if field_on else nan,  # a coast only cools
            peak_temperature_time_s=zero if field_on else nan,
            heat_in_J=zero,
            convective_loss_J=loss[0] + loss[1],
            convective_loss_inner_J=loss[0] if field_on else nan,
            convective_loss_outer_J=loss[1] if field_on else nan,
            wear_depth_max_m=zero,
            end_fan_speed_rad_s=y.speed_fan_rad_s,
            end_slip_rad_s=y.speed_driving_rad_s - y.speed_driven_rad_s,
        )
        columns = [rows[:, k] for k in range(rows.shape[1])]
        hist = CycleHistory(t0 + columns[0], jnp.full_like(columns[0], float(i)), *columns[1:])
        return summary, hist

    def _assemble(self, params, start: State, end: State, summaries, histories) -> CycleResult:
        phases = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *summaries)
        history = jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *histories)
        sim = self.config.sim
        y0, y1 = start.driveline, end.driveline
        d_ke = dl.kinetic_energy_J(params, y1) - dl.kinetic_energy_J(params, y0)
        d_pe = dl.spring_energy_J(params, y1) - dl.spring_energy_J(params, y0)
        total = {
            k: jnp.sum(getattr(phases, k)) for k in ("engine_work_J", "damping_loss_J", "load_work_J", "friction_work_J", "heat_in_J", "convective_loss_J")
        }
        residual = total["engine_work_J"] - (d_ke + d_pe + total["damping_loss_J"] + total["load_work_J"] + total["friction_work_J"])
        if sim.thermal:
            grid = thermal.make_grid(params.clutch, params.thermal, sim.n_radial, sim.n_axial)
            t_ref = params.thermal.initial_temperature_C
            content = thermal.heat_content_J(grid, end.field_C, t_ref) - thermal.heat_content_J(grid, start.field_C, t_ref)
        else:
            content = jnp.zeros_like(d_ke)
        energy = CycleEnergy(
            engine_work_J=total["engine_work_J"],
            kinetic_energy_change_J=d_ke,
            spring_energy_change_J=d_pe,
            damping_loss_J=total["damping_loss_J"],
            load_work_J=total["load_work_J"],
            friction_work_J=total["friction_work_J"],
            energy_residual_J=residual,
            settling_J=jnp.sum(phases.settling_J),
            heat_in_J=total["heat_in_J"],
            convective_loss_J=total["convective_loss_J"],
            heat_content_change_J=content,
            thermal_energy_residual_J=total["heat_in_J"] - total["convective_loss_J"] - content,
        )
        r = wear_radii_m(params, sim.n_radial)
        wear = end.wear_depth_m - start.wear_depth_m
        n_engage = max(1, len(self._engages))
        per_engagement = wear[-1] / n_engage
        peak = jnp.nanmax(phases.peak_temperature_C) if sim.thermal else jnp.full((), jnp.nan, d_ke.dtype)
        return CycleResult(phases, history, energy, end, r, end.wear_depth_m, engagements_to_limit(params, per_engagement), peak)


def run_cycle(params: Params | None = None, schedule: Schedule | None = None, config: CycleConfig | None = None, **kwargs) -> CycleResult:
    """Run ``schedule`` once (validated; see :class:`Cycle`, which this builds and calls
    with ``kwargs``)."""
    return Cycle(params, schedule, config)(**kwargs)
