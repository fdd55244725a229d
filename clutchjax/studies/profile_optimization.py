"""``clutchjax optimize``: engagement pressure profiles that beat the paper's four strategies.

For each paper strategy S (linear, sigmoid, exponential, quartic) one problem is solved:
with d_i = 100·(f_i/f_i(S) − 1) for f = (W_f, peak jerk, peak temperature),

    minimise   10·Σ max(0, d_i + 0.05)² + 0.01·Σ d_i + 10·penalty
    penalty:   lock-up no later than 0.999 × S's own engagement time, peak temperature
               ≤ 250 °C (the fade threshold), optional torque and rate caps
               (:func:`clutchjax.penalty`, quadratic, C¹),

which is near zero exactly when every objective is at least 0.05 % better than S: the
problem looks for a profile that dominates S (:func:`clutchjax.studies.optim.dominance_loss`). A
penalty unit (10 ms late, 1 K over the limit) costs as much as 10 %. Each problem starts
from the family member closest to S. The four problems run together as one ``vmap``-ped,
jit-compiled gradient step (optax adam with a cosine schedule and the parameters projected
onto their box, or L-BFGS), on the reduced grid :data:`OPT_CONFIG`; every reported number is
re-simulated on the default grid (401 × 61, 3 s). :func:`optimise` runs any batch of such
problems (the Pareto study passes its own, with the plain weighted sum as the loss).

:func:`optimise` writes ``checkpoint.npz`` into its output folder every few steps (a rerun
with the same settings resumes from it). What the command leaves beside it (the profile
files, the summary and the figures) is written by :mod:`clutchjax.report.profile_summary`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..model.config import SimConfig
from ..model.pressure import strategy
from ..model.thermal import thermal_plan
from ..sim.simulate import rollout
from ..io.checkpoint import CHECKPOINT_FILE, Checkpoint, run_identity
from ..io.files import remove_stale_temporaries
from ..sim.objectives import MAIN_OBJECTIVES, Constraints, objectives, penalty
from .optim import DOMINANCE_WEIGHT, MEAN_WEIGHT, check_whole_settings, cosine_adam, dominance_loss, project, projected_step, setting_label
from ..model.params import ParameterError
from ..model.pressure import FAMILIES, Bernstein, Monotone

__all__ = [
    "STRATEGY_NAMES",
    "KEYS",
    "OPT_CONFIG",
    "FINAL_CONFIG",
    "PENALTY_WEIGHT",
    "DEADLINE_SLACK",
    "DEFAULT_OUT",
    "CHECKPOINT_KIND",
    "Settings",
    "validate_settings",
    "make_profile",
    "start_theta",
    "box",
    "strategy_objectives",
    "build_problem",
    "make_loss",
    "feasible",
    "clear_compiled",
    "optimise",
    "resimulate_profiles",
    "member",
    "resimulate",
    "dominates",
]

STRATEGY_NAMES = ("linear", "sigmoid", "exponential", "quartic")
KEYS = MAIN_OBJECTIVES  # W_f [J], peak jerk [rad/s³], peak temperature [°C]: lower is better

# Reduced setting for the optimisation loop: 21 radial nodes (the radial variation is
# smooth; the paper's 61 axial nodes resolve the thin heated layer), 2 s (every paper
# strategy locks by 1.62 s), histories every 10 ms. On the sigmoid case it reads the same
# peak temperature as the default grid within 0.02 K (tests/test_optimize.py checks it
# to 0.05 K); the driveline metrics do not see the grid and the run ends after lock-up.
OPT_CONFIG = SimConfig(n_radial=21, n_axial=61, t_end_s=2.0, save_dt_s=1e-2, snapshot_times_s=())
FINAL_CONFIG = SimConfig(snapshot_times_s=())

PENALTY_WEIGHT = 10.0  # a penalty unit (10 ms late, 1 K too hot) costs as much as 10 % on an objective
DEADLINE_SLACK = 1e-3  # the deadline is S's engagement time less 0.1 %
DEFAULT_OUT = "clutchjax-optimize"
CHECKPOINT_KIND = "optimize-checkpoint"


@dataclasses.dataclass(frozen=True)
class Settings:
    """What defines an optimisation run (all but ``patience`` and ``checkpoint_every`` enter
    its identity for resuming).

    Attributes:
        family: profile family, ``"bernstein"`` or ``"monotone"``.
        knots: number of profile parameters K.
        steps: optimiser steps (also the length of adam's rate schedule).
        optimizer: ``"adam"`` or ``"lbfgs"``.
        lr: adam's initial learning rate (in units of the parameters, fractions of P_max).
        temperature_limit_C: peak disc temperature limit [°C].
        torque_cap_Nm: peak friction torque cap [N·m] (``inf``: none).
        rate_limit_Pa_s: actuator limit on dP/dt [Pa/s] (``inf``: none).
        span_factor: the profile's time span as a multiple of S's engagement time.
        patience: stop after this many steps in which no step lowered a problem's best loss by 1e-4 (or made it feasible).
        checkpoint_every: steps between checkpoints.
    """

    family: str = "bernstein"
    knots: int = 32
    steps: int = 200
    optimizer: str = "adam"
    lr: float = 0.01
    temperature_limit_C: float = 250.0
    torque_cap_Nm: float = math.inf
    rate_limit_Pa_s: float = math.inf
    span_factor: float = 1.05
    patience: int = 40
    checkpoint_every: int = 10


def validate_settings(s: Settings, names: dict | None = None) -> Settings:
    """Clear errors before any computation: the setting, its value, the valid range. A
    setting is named by its field (``knots``), or by ``names[field]`` where given (the
    command line passes its options' names)."""
    label = setting_label(names)
    if s.family not in FAMILIES:
        raise ParameterError(f"{label('family')} = {s.family!r} must be one of {', '.join(FAMILIES)}")
    if s.optimizer not in ("adam", "lbfgs"):
        raise ParameterError(f"{label('optimizer')} = {s.optimizer!r} must be adam or lbfgs")
    check_whole_settings(s, (("knots", 2, 64), ("steps", 1, 100000), ("patience", 1, 100000), ("checkpoint_every", 1, 100000)), label)
    for field, lo, hi in (("lr", 0.0, 10.0), ("temperature_limit_C", 30.0, 2000.0), ("span_factor", 0.5, 3.0)):
        v = getattr(s, field)
        if not (math.isfinite(v) and lo < v <= hi):
            raise ParameterError(f"{label(field)} = {v:g} is outside the valid range ({lo:g}, {hi:g}]")
    for field in ("torque_cap_Nm", "rate_limit_Pa_s"):
        v = getattr(s, field)
        if math.isnan(v) or v <= 0:
            raise ParameterError(f"{label(field)} = {v:g} must be a number > 0")
    return s


def make_profile(family, theta, t_span_s, rate_limit_Pa_s=None):
    """The profile of ``family`` for parameters ``theta`` (Bernstein coefficients or
    monotone increments, fractions of P_max) over ``t_span_s`` [s]; the monotone family
    builds the rate limit [Pa/s] in, the Bernstein family gets it as a penalty."""
    if family == "monotone":
        return Monotone(theta, t_span_s, rate_limit_Pa_s)
    return Bernstein(theta, t_span_s)


def start_theta(family, name, p_max, knots, t_span_s, rate_limit_Pa_s=None):
    """The member of ``family`` closest to paper strategy ``name`` (``p_max`` [Pa],
    ``t_span_s`` [s], ``rate_limit_Pa_s`` [Pa/s])."""
    if family == "monotone":
        return np.asarray(Monotone.from_profile(name, p_max, knots, t_span_s, rate_limit_Pa_s).increments, dtype=float)
    return np.asarray(Bernstein.from_profile(name, p_max, knots, t_span_s).coefficients, dtype=float)


def box(family, knots, t_span_s, p_max, rate_limit_Pa_s=None):
    """Per problem (one per entry of ``t_span_s`` [s]), the (lower, upper) box of the
    parameters, for the projection."""
    upper = []
    for span in np.atleast_1d(t_span_s):
        prof = make_profile(family, np.zeros(knots), float(span), rate_limit_Pa_s)
        upper.append(np.full(knots, prof.bounds(p_max)[1]))
    return np.zeros((len(upper), knots)), np.asarray(upper)


def strategy_objectives(params, config):
    """The objectives of the four paper strategies on ``config`` (a dict name -> Objectives
    of plain floats)."""
    plan = thermal_plan(params, config)
    out = {}
    for name in STRATEGY_NAMES:
        prof = strategy(name)
        res = rollout(params, prof, config, plan)
        out[name] = jax.tree_util.tree_map(float, objectives(res, params, prof, config))
    return out


def build_problem(params, settings, config=OPT_CONFIG):
    """The four problems, one per paper strategy: a dict of per-problem arrays ``weights``
    and ``reference`` (the strategy's W_f [J], peak jerk [rad/s³], peak temperature [°C]),
    ``deadline_s`` and ``t_span_s`` [s], ``theta0``, ``lower`` and ``upper`` (the box), plus
    ``rate`` (the monotone family's built-in rate limit [Pa/s] or None) and ``strategies``."""
    p_max = float(params.clutch.pressure_max_Pa)
    refs = strategy_objectives(params, config)
    deadline = np.array([refs[n].engagement_time_s * (1 - DEADLINE_SLACK) for n in STRATEGY_NAMES])
    span = np.minimum(settings.span_factor * np.array([refs[n].engagement_time_s for n in STRATEGY_NAMES]), config.t_end_s)
    rate = None if settings.family != "monotone" or math.isinf(settings.rate_limit_Pa_s) else settings.rate_limit_Pa_s
    theta0 = np.stack([start_theta(settings.family, n, p_max, settings.knots, float(t), rate) for n, t in zip(STRATEGY_NAMES, span)])
    reference = np.array([[getattr(refs[n], k) for k in MAIN_OBJECTIVES] for n in STRATEGY_NAMES])
    lower, upper = box(settings.family, settings.knots, span, p_max, rate)
    weights = np.ones_like(reference)
    return {
        "weights": weights,
        "reference": reference,
        "deadline_s": deadline,
        "t_span_s": span,
        "theta0": theta0,
        "strategies": refs,
        "rate": rate,
        "lower": lower,
        "upper": upper,
    }


def make_loss(params, settings, config=OPT_CONFIG, rate=None, dominance_weight=DOMINANCE_WEIGHT, mean_weight=MEAN_WEIGHT):
    """``loss(theta, t_span, reference, deadline, weights) -> (loss, Objectives)`` for one
    problem: :func:`~clutchjax.studies.optim.dominance_loss` of (W_f, peak jerk, peak temperature)
    against ``reference`` plus :data:`PENALTY_WEIGHT` × the constraint penalty."""
    plan = thermal_plan(params, config)

    def loss(theta, t_span, reference, deadline, weights):
        prof = make_profile(settings.family, theta, t_span, rate)
        res = rollout(params, prof, config, plan)
        obj = objectives(res, params, prof, config)
        cons = Constraints(deadline, settings.temperature_limit_C, settings.torque_cap_Nm, settings.rate_limit_Pa_s)
        value = dominance_loss(obj.main(), reference, weights, dominance_weight=dominance_weight, mean_weight=mean_weight)
        return value + PENALTY_WEIGHT * penalty(obj, cons), obj

    return loss


def feasible(obj, deadline, settings):
    """Per problem: every constraint holds (numpy bools)."""
    ok = (np.asarray(obj.engagement_time_s) <= deadline) & (np.asarray(obj.peak_temperature_C) <= settings.temperature_limit_C)
    ok &= np.asarray(obj.peak_torque_Nm) <= settings.torque_cap_Nm
    if settings.family == "bernstein":
        ok &= np.asarray(obj.max_rate_Pa_s) <= settings.rate_limit_Pa_s
    return ok


_COMPILED = {}


def clear_compiled() -> None:
    """Forget the compiled losses of :func:`optimise` (they are kept per process, so that
    repeated runs compile once)."""
    _COMPILED.clear()


def _compiled(params, settings, config, rate, loss_options):
    """The jit-compiled batched loss and its gradient, cached on everything they close
    over, so that repeated runs in one process (resume, Pareto, tests) compile once."""
    s = dataclasses.asdict(settings)
    for k in ("steps", "lr", "patience", "checkpoint_every", "optimizer"):  # not in the loss
        s.pop(k)
    key = run_identity(params=params, settings=s, config=config, rate=rate, loss=loss_options)
    if key not in _COMPILED:
        loss = make_loss(params, settings, config, rate=rate, **loss_options)
        _COMPILED[key] = (jax.jit(jax.vmap(jax.value_and_grad(loss, has_aux=True))), jax.jit(jax.vmap(loss)), loss)
    return _COMPILED[key]


@dataclasses.dataclass
class _Search:
    """A batch of problems between two steps: the iterate, the optimiser's state, the best
    iterate so far (feasible beats infeasible, then the lower loss) and the history (per
    step and problem: the loss, then the three main objectives)."""

    theta: Any
    state: Any
    best_theta: np.ndarray
    best_loss: np.ndarray
    best_feasible: np.ndarray
    step: int = 0
    history: list = dataclasses.field(default_factory=list)

    def arrays(self):
        n = self.best_loss.shape[0]
        return dict(
            theta=np.asarray(self.theta),
            best_theta=self.best_theta,
            best_loss=self.best_loss,
            best_feasible=self.best_feasible,
            step=np.asarray(self.step),
            history=np.asarray(self.history, dtype=float).reshape(len(self.history), n, 4),
        )


def _adam(settings, value_and_grad, names, log):
    """adam with the cosine schedule and the projection: ``(init, advance)``."""
    opt = cosine_adam(settings.lr, settings.steps)

    def advance(theta, state, args, lower, upper, step):
        (value, obj), grad = value_and_grad(theta, *args)
        bad = ~np.all(np.isfinite(np.asarray(grad)), axis=1)
        if np.any(bad):  # never step along a non-finite gradient; say so
            log(f"step {step + 1}: non-finite gradient in problem(s) {[names[i] for i in np.flatnonzero(bad)]}; not moved")
            grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
        current = np.asarray(theta)
        theta, state = projected_step(opt, grad, state, theta, lower, upper)
        return value, obj, current, theta, state

    return opt.init, advance


def _lbfgs(loss, evaluate):
    """optax L-BFGS per problem (vmapped), then the projection: ``(init, advance)``."""
    opt = optax.lbfgs()

    def lbfgs_step(th, st, t_span, reference, deadline, weights):
        fn = lambda x: loss(x, t_span, reference, deadline, weights)[0]  # noqa: E731
        value, grad = optax.value_and_grad_from_state(fn)(th, state=st)
        updates, st = opt.update(grad, st, th, value=value, grad=grad, value_fn=fn)
        return optax.apply_updates(th, updates), st, value

    lbfgs_step = jax.jit(jax.vmap(lbfgs_step))

    def advance(theta, state, args, lower, upper, step):
        current = np.asarray(theta)
        value, obj = evaluate(theta, *args)
        theta, state, _ = lbfgs_step(theta, state, *args)
        return value, obj, current, project(theta, lower, upper), state

    return jax.vmap(opt.init), advance


def _checkpoint(out, params, settings, problem, loss_options, config):
    """The run's checkpoint; its identity holds everything but the patience and the
    checkpoint interval (the step count is in it: the rate schedule depends on it)."""
    s = {k: v for k, v in dataclasses.asdict(settings).items() if k not in ("patience", "checkpoint_every")}
    prob = {k: np.asarray(problem[k]) for k in ("weights", "reference", "deadline_s", "t_span_s", "theta0", "lower", "upper")}
    ident = run_identity(settings=s, params=params, config=config, problem=prob, rate=problem["rate"], loss=loss_options)
    return Checkpoint(out / CHECKPOINT_FILE, CHECKPOINT_KIND, ident, foreign="belongs to other settings")


def _record(search, value, obj, current, deadline, settings):
    """Take one step's losses into the best iterate and the history; true when a problem
    improved (by 1e-4 in loss, or became feasible)."""
    value = np.asarray(value)
    if not np.all(np.isfinite(value)):
        raise ParameterError(f"the optimisation loss became non-finite at step {search.step}: {value}; check the parameters and the time step")
    ok = feasible(obj, deadline, settings)
    better = (ok & ~search.best_feasible) | ((ok == search.best_feasible) & (value < search.best_loss - 1e-6))
    improved = np.any(better & (value < search.best_loss - 1e-4)) or np.any(better & ok & ~search.best_feasible)
    search.best_theta = np.where(better[:, None], current, search.best_theta)
    search.best_loss = np.where(better, value, search.best_loss)
    search.best_feasible = search.best_feasible | (better & ok)
    search.history.append(np.concatenate([value[:, None], np.asarray(obj.main())], axis=1))
    search.step += 1
    return improved, value


def optimise(params, settings: Settings, out, restart=False, log=print, problem=None, names=STRATEGY_NAMES, config=OPT_CONFIG, **loss_options):
    """Run (or resume from ``out/checkpoint.npz``) a batch of problems (default: one per
    paper strategy, from :func:`build_problem`) on ``config``; ``loss_options`` go to
    :func:`make_loss`. Returns ``(best_theta, problem, history)``, history of shape
    (steps run, problems, 4): the loss, W_f [J], peak jerk [rad/s³], peak temperature [°C]."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    problem = build_problem(params, settings, config) if problem is None else problem
    value_and_grad, evaluate, loss = _compiled(params, settings, config, problem["rate"], loss_options)
    args = tuple(jnp.asarray(problem[k]) for k in ("t_span_s", "reference", "deadline_s", "weights"))
    theta = jnp.asarray(problem["theta0"])
    lower, upper = jnp.asarray(problem["lower"]), jnp.asarray(problem["upper"])
    n = theta.shape[0]
    init, advance = _adam(settings, value_and_grad, names, log) if settings.optimizer == "adam" else _lbfgs(loss, evaluate)
    search = _Search(theta, init(theta), np.asarray(theta), np.full(n, np.inf), np.zeros(n, dtype=bool))
    ckpt = _checkpoint(out, params, settings, problem, loss_options, config)
    found = ckpt.resume(search.state, {"theta": theta}, log, restart)
    if found is not None:
        search.state, data = found
        search.theta, search.best_theta = jnp.asarray(data["theta"]), np.asarray(data["best_theta"])
        search.best_loss, search.best_feasible, search.step = np.asarray(data["best_loss"]), np.asarray(data["best_feasible"]), int(data["step"])
        search.history = [row for row in np.asarray(data["history"])]
        log(f"resuming from {ckpt.path} at step {search.step}")

    t0 = time.perf_counter()
    last_improvement = search.step
    deadline = np.asarray(args[2])
    while search.step < settings.steps:
        value, obj, current, search.theta, search.state = advance(search.theta, search.state, args, lower, upper, search.step)
        improved, value = _record(search, value, obj, current, deadline, settings)
        if improved:
            last_improvement = search.step - 1
        log(
            f"step {search.step:4d}/{settings.steps}  loss "
            + " ".join(f"{v:+.4f}" for v in value)
            + f"  best {' '.join(f'{v:+.4f}' for v in search.best_loss)}  feasible {int(search.best_feasible.sum())}/{n}  ({time.perf_counter() - t0:.0f} s)"
        )
        if search.step % settings.checkpoint_every == 0 or search.step == settings.steps:
            ckpt.save(search.state, **search.arrays())
        if search.step - last_improvement >= settings.patience:
            # what the rule is, since the best losses may still creep down by less than that
            log(f"in the last {settings.patience} steps no step lowered a problem's best loss by 1e-4 or made it feasible: stopping early")
            ckpt.save(search.state, **search.arrays())
            break
    return search.best_theta, problem, np.asarray(search.history, dtype=float).reshape(len(search.history), n, 4)


def resimulate_profiles(params, settings, thetas, spans, rate=None, config=FINAL_CONFIG):
    """Simulate a batch of family members (parameters ``thetas``, spans ``spans`` [s]) on
    ``config`` (default: the default grid) in one vmapped call; returns the batched
    :class:`clutchjax.Result`."""
    plan = thermal_plan(params, config)
    batched = jax.jit(jax.vmap(lambda th, sp: rollout(params, make_profile(settings.family, th, sp, rate), config, plan)))
    return batched(jnp.asarray(thetas), jnp.asarray(spans))


def member(batched, i):
    """Member ``i`` of a batched result."""
    return jax.tree_util.tree_map(lambda a: a[i], batched)


def resimulate(params, settings, best_theta, problem, config=FINAL_CONFIG):
    """The strategies and the optimised profiles on ``config`` (default: the default grid):
    ``(rows, optimised, results)``, metrics as dicts of plain values by strategy name, and
    the results (for the figures)."""
    plan = thermal_plan(params, config)
    rows, results = {}, {}
    for name in STRATEGY_NAMES:
        res = rollout(params, strategy(name), config, plan)
        rows[name], results[name] = res.metrics_dict(), res
    res_opt = resimulate_profiles(params, settings, best_theta, problem["t_span_s"], problem["rate"], config)
    optimised = {}
    for i, name in enumerate(STRATEGY_NAMES):
        one = member(res_opt, i)
        optimised[name] = one.metrics_dict()
        results[f"optimised vs {name}"] = one
    return rows, optimised, results


def dominates(candidate, reference):
    """True when ``candidate`` beats ``reference`` on W_f, peak jerk and peak temperature and
    locks no later (both metric dicts, e.g. from ``Result.metrics_dict()``)."""
    if not candidate["locked"] or candidate["engagement_time_s"] is None:
        return False
    return all(candidate[k] < reference[k] for k in KEYS) and candidate["engagement_time_s"] <= reference["engagement_time_s"]
