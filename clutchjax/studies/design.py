"""A clutch design evaluated over its duty cycle: the disc pack's geometry and pressure in, the
numbers a requirements file asks about out, each differentiable in the continuous variables.

    problem = DesignProblem(load_requirements("docs/design_example/requirements.toml"))
    m = problem.evaluate({"radius_outer_m": 0.095, "thickness_m": 0.014}, n_pairs=2)
    problem.margins(m)           # each requirement's margin: > 0 met, < 0 violated
    jax.grad(lambda r2: problem.evaluate({"radius_outer_m": r2}, 2).peak_temperature_C)(0.095)

A design sets r1, r2, H_f, P_max and N on the starting parameter set through
:func:`clutchjax.model.geometry.with_geometry` (the inertias move with the rings; the hub
allowances stay), then runs the requirements' duty cycle (:class:`~clutchjax.studies.cycle.Cycle`,
built once per N from concrete parameters, then called with the design's, traced or not). At the
starting set's own geometry the design is that set, bit for bit, so its numbers are
``clutchjax cycle``'s.

The margins are relative, so that one tolerance fits them all:

- lock-up: (deadline − the slowest engagement's lock-up time) / deadline (an engagement that
  never locks counts as locking at the end of its phase, and its margin is at most 0);
- temperature: (limit − the cycle's peak) / (limit − the initial disc temperature);
- wear life: log(engagements to the wear limit / the required life) (a factor of e is 1);
- holding: static capacity at P_max / (margin × the fan's load at the cycle's top speed) − 1.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from ..model import geometry
from ..model.fan import fan_load_Nm
from ..model.params import ParameterError, Params, rpm_to_rad_s, validate
from ..model.pytree import pytree_dataclass
from .cycle import Cycle, CycleConfig
from .requirements import DESIGN_VARIABLES, Requirements
from .schedule import Schedule, example_schedule, load_schedule
from .uncertainty import batch_axes

__all__ = ["DesignMetrics", "DesignProblem", "MARGINS", "LIMITS"]

MARGINS = ("lockup", "temperature", "wear_life", "holding")
# the requirement each margin compares with, in the order of MARGINS
LIMITS = ("lockup_deadline_s", "temperature_limit_C", "wear_life_engagements", "holding_margin")


@pytree_dataclass
class DesignMetrics:
    """What a design gives over its duty cycle (scalars, or arrays over a batch).

    Attributes:
        mass_kg, inertia_kg_m2: the disc pack's (friction discs and steel plates, no hubs).
        capacity_Nm: static torque capacity at P_max (Eq. 3, 5).
        fan_load_Nm: the fan's load at the cycle's top engagement speed (Eq. 6).
        axial_force_N: the clamp force at P_max.
        engagement_time_s: each engagement's lock-up time from its phase start [s]; an
            engagement that does not lock within its phase is given the phase's duration.
        locked: 1 where that engagement locked within its phase, else 0.
        peak_temperature_C: the hottest node over the whole cycle [°C].
        engagements_to_wear_limit: engagements like the cycle's (their mean wear at r2) to
            ``clutch.wear_limit_m``.
        initial_temperature_C: the disc's temperature at the start [°C] (for the margin).
    """

    mass_kg: Any
    inertia_kg_m2: Any
    capacity_Nm: Any
    fan_load_Nm: Any
    axial_force_N: Any
    engagement_time_s: Any
    locked: Any
    peak_temperature_C: Any
    engagements_to_wear_limit: Any
    initial_temperature_C: Any


class DesignProblem:
    """The requirements' duty cycle prepared for evaluating designs (see the module docstring).

    Args:
        requirements: a :class:`~clutchjax.studies.requirements.Requirements`.
        params: the starting parameter set (default: the built-in one); a variable without
            bounds keeps its value from here, and so do the hub allowances.
        config: the :class:`~clutchjax.studies.cycle.CycleConfig` the cycle runs with
            (default: the paper's step and grid).
        plates: the steel plates (:class:`clutchjax.model.geometry.Plates`).
        schedule: a :class:`~clutchjax.studies.schedule.Schedule` to use instead of the
            requirements' duty cycle (default: the requirements').

    Raises:
        ParameterError: a bad argument, or a schedule file that does not load.
    """

    def __init__(
        self,
        requirements: Requirements,
        params: Params | None = None,
        config: CycleConfig | None = None,
        plates: geometry.Plates | None = None,
        schedule: Schedule | None = None,
    ):
        if not isinstance(requirements, Requirements):
            raise ParameterError(f"requirements must be a clutchjax Requirements (load_requirements), got {type(requirements).__name__}")
        self.requirements = requirements
        self.params = validate(Params() if params is None else params)
        self.config = CycleConfig() if config is None else config
        self.plates = geometry.Plates() if plates is None else plates
        if schedule is not None and not isinstance(schedule, Schedule):
            raise ParameterError(f"schedule must be a clutchjax Schedule (load_schedule), got {type(schedule).__name__}")
        if schedule is None:
            schedule = example_schedule() if requirements.schedule_file is None else load_schedule(requirements.schedule_file)
        self.schedule = schedule
        self._cycles: dict[int, Cycle] = {}
        self._scattered: dict = {}
        self._engages = [i for i, p in enumerate(self.schedule.phases) if p.kind == "engage"]
        if not self._engages:
            raise ParameterError(f"{self.schedule.source}: the schedule has no engage phase; a design needs at least one engagement to size the clutch for")
        self._durations = jnp.asarray([self.schedule.phases[i].duration_s for i in self._engages])
        # built here, from concrete parameters, so that evaluate may run under jit
        for n in sorted({int(self.params.clutch.n_pairs), *(int(n) for n in requirements.n_pairs)}):
            self.cycle(n)
        # each engagement's speed as the cycle runs it (one without a speed keeps the last one)
        self.top_speed_rpm = max(self.cycle(self.params.clutch.n_pairs).speeds_rpm[i] for i in self._engages)

    def params_for(self, values: dict | None = None, n_pairs: float | None = None) -> Params:
        """The starting set with the design ``values`` (``{variable: value}``, keys of
        :data:`~clutchjax.studies.requirements.DESIGN_VARIABLES`; may be traced) and ``n_pairs``."""
        values = {} if values is None else dict(values)
        unknown = sorted(set(values) - set(DESIGN_VARIABLES))
        if unknown:
            raise ParameterError(f"design variable {unknown[0]!r} is not one of {', '.join(DESIGN_VARIABLES)}")
        return geometry.with_geometry(self.params, n_pairs=None if n_pairs is None else float(n_pairs), plates=self.plates, **values)

    def cycle(self, n_pairs: float) -> Cycle:
        """The duty cycle for ``n_pairs`` friction pairs (built once per count, validated at
        the starting geometry with that count; the requirements' counts are built on
        construction, so that :meth:`evaluate` runs under ``jit`` for them)."""
        key = int(n_pairs)
        if key not in self._cycles:
            self._cycles[key] = Cycle(self.params_for(None, key), self.schedule, self.config)
        return self._cycles[key]

    def evaluate(self, values: dict | None = None, n_pairs: float | None = None, params: Params | None = None) -> DesignMetrics:
        """The :class:`DesignMetrics` of a design: ``values`` and ``n_pairs`` on the starting
        set (or on ``params``, for example one scattered clutch or a batch of them under
        ``vmap``, which then keeps its own hub allowances)."""
        n = self.params.clutch.n_pairs if n_pairs is None else n_pairs
        base = self.params if params is None else params
        p = geometry.with_geometry(base, n_pairs=float(n), plates=self.plates, **dict(values or {}))
        result = self.cycle(n)(params=p)
        return self.metrics_of(p, result)

    def evaluate_any_count(self, values: dict | None, n_pairs, params: Params | None = None) -> DesignMetrics:
        """:meth:`evaluate` with ``n_pairs`` a number that may be traced: one program for every
        count. The count only sets parameters (the torque's factor, the pack's parts and the
        inertias), never a step, a grid or a shape, so the cycle built for the starting set's
        count runs every count the requirements allow (each was validated on construction);
        ``tests/test_design.py`` checks it against :meth:`evaluate` bit for bit."""
        base = self.params if params is None else params
        p = geometry.with_geometry(base, n_pairs=n_pairs, plates=self.plates, **dict(values or {}))
        result = self.cycle(self.params.clutch.n_pairs)(params=p)
        return self.metrics_of(p, result)

    def scattered_margins(self, values: dict, n_pairs, batched: Params, paths: tuple, limits: dict | None = None) -> dict:
        """Each requirement's margin for every clutch of ``batched`` (a batch from
        :func:`~clutchjax.studies.uncertainty.sample_params`, its uncertain ``paths`` carrying
        the batch axis), in one ``vmap``, compiled once per problem and ``paths``."""
        key = tuple(paths)
        if key not in self._scattered:

            def one(v, n, q, lim):
                return self.margins(self.evaluate_any_count(v, n, params=q), lim)

            self._scattered[key] = jax.jit(jax.vmap(one, in_axes=(None, None, batch_axes(batched, paths), None)))
        lim = self.limits() if limits is None else limits
        return self._scattered[key](dict(values), jnp.asarray(float(n_pairs)), batched, {k: jnp.asarray(float(v)) for k, v in lim.items()})

    def metrics_of(self, p: Params, result) -> DesignMetrics:
        """The :class:`DesignMetrics` of a design's parameters ``p`` and its cycle ``result``."""
        ph = result.phases
        idx = jnp.asarray(self._engages)
        t = ph.engagement_time_s[idx]
        locked = jnp.isfinite(t)
        t = jnp.where(locked, t, self._durations)
        return DesignMetrics(
            mass_kg=geometry.pack_mass_kg(p, self.plates),
            inertia_kg_m2=geometry.pack_inertia_kg_m2(p, self.plates),
            capacity_Nm=geometry.torque_capacity_Nm(p),
            fan_load_Nm=fan_load_Nm(p.fan, rpm_to_rad_s(self.top_speed_rpm)),
            axial_force_N=geometry.axial_force_N(p),
            engagement_time_s=t,
            locked=locked.astype(t.dtype),
            peak_temperature_C=result.peak_temperature_C,
            engagements_to_wear_limit=result.engagements_to_wear_limit,
            initial_temperature_C=p.thermal.initial_temperature_C,
        )

    def objective(self, m: DesignMetrics):
        """The requirements' objective: the pack's mass [kg] or inertia [kg·m²]."""
        return m.mass_kg if self.requirements.objective == "mass" else m.inertia_kg_m2

    def limits(self) -> dict:
        """The requirements' numbers the margins compare with: ``{name: value}`` for the names
        in :data:`LIMITS` (a search passes its own, traced, to :meth:`margins`)."""
        r = self.requirements
        return {k: float(getattr(r, k)) for k in LIMITS}

    def margins(self, m: DesignMetrics, limits: dict | None = None) -> dict:
        """Each requirement's relative margin (module docstring): ``{name: value}`` for the
        names in :data:`MARGINS`; > 0 where met, < 0 where violated. ``limits`` (default
        :meth:`limits`) may replace the requirements' numbers, traced or not."""
        r = self.limits() if limits is None else limits
        deadline = r["lockup_deadline_s"]
        slowest = jnp.max(m.engagement_time_s, axis=-1)
        lockup = (deadline - slowest) / deadline
        lockup = jnp.where(jnp.all(m.locked > 0, axis=-1), lockup, jnp.minimum(lockup, 0.0))
        return {
            "lockup": lockup,
            "temperature": (r["temperature_limit_C"] - m.peak_temperature_C) / (r["temperature_limit_C"] - m.initial_temperature_C),
            "wear_life": jnp.log(m.engagements_to_wear_limit / r["wear_life_engagements"]),
            "holding": m.capacity_Nm / (r["holding_margin"] * m.fan_load_Nm) - 1.0,
        }
