"""Robust design of engagement control over a distribution of clutches, and its honest
evaluation on held-out ones.

A *design* is a controller (:mod:`clutchjax.model.control`) whose decision variables θ were
optimised for a batch of K training clutches drawn from an uncertainty
(:mod:`clutchjax.studies.uncertainty`). The loss of θ over the batch is

    L = w_W·S(W_f)/W_ref + w_J·S(J)/J_ref + w_T·S(T_peak)/T_ref + w_t·std(t_lock)/(0.01·deadline)
        + c·max(0, Q_q(t_lock) − deadline)²/(10 ms)² + c·max(0, Q_q(T_peak) − T_limit)²/(1 K)²

with S the chosen statistic over the batch (mean, mean + κ·std, or CVaR at a level α: the
mean of the worst (1 − α) fraction), Q_q the q-quantile over the batch (the deadline and the
temperature limit held at a stated quantile, default 95 %), W_ref, J_ref and T_ref [°C] the
nominal clutch's values at the start, and c = :data:`CONSTRAINT_WEIGHT`. The batch is one ``vmap``-ped
run per sample (the training grid :data:`TRAIN_CONFIG`: 21 × 61 nodes, 2 s, the μ(T) fade as
the uncertainty says), differentiated in one reverse pass. θ lives in its box through a
logistic map (θ = lo + (hi − lo)·σ(u)), so adam (optax, its rate on a cosine decay over the
steps) steps on u without projection, with checkpoints and resume (:mod:`clutchjax.io.checkpoint`).

:func:`design_all` builds the three designs of a comparison, in order:

- ``open_loop_nominal``: an open-loop Bernstein profile (through the actuator) for the
  nominal clutch alone (K = 1), started from the paper's sigmoid strategy;
- ``open_loop_robust``: the same family for the K training clutches;
- ``closed_loop_robust``: :class:`~clutchjax.model.control.SlipPI` started with the nominal
  optimum's profile as feedforward and its slip on the nominal clutch as the reference (the
  nominal clutch then needs no correction), then feedforward, gains, reference and its
  lock-up time all optimised for the K training clutches.

:func:`monte_carlo` runs each design on fresh held-out samples (the "test" stream of the
same seed, checked disjoint from the training draws) on :data:`MC_CONFIG` (21 × 61, 3 s; the
default 401 × 61 grid with ``full_grid``) and collects lock-up time, W_f, peak jerk and peak
temperature per sample.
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

from ..io.batch import sharded_map
from ..io.checkpoint import Checkpoint, run_identity
from ..model.config import SimConfig
from ..model.control import ACTUATOR_RATE_LIMIT_PA_S, ACTUATOR_TIME_CONSTANT_S, Actuator, OpenLoop, SlipPI
from ..model.driveline import check_step
from ..sim.objectives import objectives
from ..model.params import ParameterError, Params, get_param, rpm_to_rad_s, set_param
from ..model.pressure import Bernstein, bernstein_basis
from .optim import check_whole_settings, cosine_adam, dominance_loss, setting_label
from .adam_fit import AdamFit, adam_steps, resume as resume_fit
from .uncertainty import batch_axes, check_disjoint, member, sample_params
from ..sim.simulate import Simulation

__all__ = [
    "DESIGNS",
    "STATISTICS",
    "TRAIN_CONFIG",
    "MC_CONFIG",
    "MC_FULL_CONFIG",
    "CONSTRAINT_WEIGHT",
    "RobustSettings",
    "validate_robust_settings",
    "Design",
    "Layout",
    "statistic",
    "robust_loss",
    "optimise_design",
    "design_all",
    "monte_carlo",
]

DESIGNS = ("open_loop_nominal", "open_loop_robust", "closed_loop_robust")
STATISTICS = ("mean", "mean-std", "cvar")
# 21 radial nodes read the sigmoid case's peak temperature within 0.02 K of the 401 × 61 grid
# (the reduced grid of clutchjax optimize, checked in tests/test_optimize.py); 2 s covers
# every lock-up the deadline allows.
TRAIN_CONFIG = SimConfig(n_radial=21, n_axial=61, t_end_s=2.0, save_dt_s=1e-2, snapshot_times_s=())
MC_CONFIG = SimConfig(n_radial=21, n_axial=61, save_dt_s=1e-2, snapshot_times_s=())
MC_FULL_CONFIG = SimConfig(save_dt_s=1e-2, snapshot_times_s=())
CONSTRAINT_WEIGHT = 0.1  # 10 ms past the deadline (or 1 K over the limit) at the quantile costs 10 % of W_f
CHECKPOINT_KIND = "robust-checkpoint"

# Boxes of the slip-PI decision variables, in normalised units (see Layout).
GAIN_BOX = (0.0, 20.0)
REFERENCE_START_MAX = 0.9
LOCKUP_BOX_S = (0.3, None)  # upper end: the deadline


@dataclasses.dataclass(frozen=True)
class RobustSettings:
    """What defines a robust design run (all but ``patience`` and ``checkpoint_every`` enter
    its identity for resuming).

    Attributes:
        samples: K, training clutches per batch.
        mc_samples: held-out clutches of the Monte Carlo (≥ 256 for the issue's evaluation).
        seed: random seed of both streams (training "train", held-out "test").
        statistic: ``"mean"``, ``"mean-std"`` (mean + κ·std) or ``"cvar"``.
        kappa: κ of ``mean-std``.
        cvar_level: α of ``cvar`` (the mean of the worst 1 − α fraction).
        quantile: the quantile at which the deadline and the temperature limit must hold.
        deadline_s: lock-up deadline [s].
        temperature_limit_C: peak disc temperature limit [°C] (250 °C: the fade threshold).
        steps: adam steps per design; lr: adam's learning rate (on the logistic u).
        knots: Bernstein coefficients of the (feedforward) profile.
        reference_knots: interior control values of the slip reference.
        span_s: the profile's time span [s] (held at its last value after).
        work_weight, jerk_weight, temperature_weight, spread_weight: w_W, w_J, w_T, w_t of
            the loss (w_T is used only with the field: the training grid has it).
        actuator_time_constant_s, actuator_rate_limit_Pa_s: the actuator of every design
            (:class:`~clutchjax.model.control.Actuator`; defaults the engineering estimates).
        patience: stop a design after this many steps without improvement.
        checkpoint_every: steps between checkpoints.
    """

    samples: int = 16
    mc_samples: int = 256
    seed: int = 0
    statistic: str = "mean-std"
    kappa: float = 1.0
    cvar_level: float = 0.9
    quantile: float = 0.95
    deadline_s: float = 1.25
    temperature_limit_C: float = 250.0
    steps: int = 60
    lr: float = 0.05
    knots: int = 8
    reference_knots: int = 6
    span_s: float = 1.3
    work_weight: float = 10.0
    jerk_weight: float = 0.2
    temperature_weight: float = 10.0
    spread_weight: float = 0.1
    actuator_time_constant_s: float = ACTUATOR_TIME_CONSTANT_S
    actuator_rate_limit_Pa_s: float = ACTUATOR_RATE_LIMIT_PA_S
    patience: int = 30
    checkpoint_every: int = 10

    def actuator(self) -> Actuator:
        return Actuator(self.actuator_time_constant_s, self.actuator_rate_limit_Pa_s)


_WHOLE = (  # field, lower, upper
    ("samples", 1, 4096),
    ("mc_samples", 2, 100000),
    ("seed", 0, 2**32 - 1),
    ("steps", 0, 100000),
    ("knots", 2, 64),
    ("reference_knots", 1, 32),
    ("patience", 1, 100000),
    ("checkpoint_every", 1, 100000),
)
_RANGES = (  # field, lower, upper, upper end open
    ("kappa", 0.0, 10.0, False),
    ("cvar_level", 0.0, 1.0, True),
    ("quantile", 0.5, 1.0, False),
    ("deadline_s", 0.3, 10.0, False),
    ("temperature_limit_C", 30.0, 2000.0, False),
    ("lr", 0.0, 10.0, True),
    ("span_s", 0.1, 10.0, False),
    ("work_weight", 0.0, 100.0, False),
    ("jerk_weight", 0.0, 100.0, False),
    ("spread_weight", 0.0, 100.0, False),
    ("temperature_weight", 0.0, 100.0, False),
)
_OPEN_LOW = ("lr", "cvar_level", "span_s", "deadline_s", "temperature_limit_C")


def validate_robust_settings(s: RobustSettings, names: dict | None = None) -> RobustSettings:
    """Clear errors before any computation: the setting, its value, the valid range. A
    setting is named by its field (``mc_samples``), or by ``names[field]`` where given (the
    command line passes its options' names)."""
    label = setting_label(names)
    if s.statistic not in STATISTICS:
        raise ParameterError(f"{label('statistic')} = {s.statistic!r} must be one of {', '.join(STATISTICS)}")
    check_whole_settings(s, _WHOLE, label)
    for field, lo, hi, open_hi in _RANGES:
        v = getattr(s, field)
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and lo <= v and (v < hi if open_hi else v <= hi)
        if field in _OPEN_LOW and ok:
            ok = v > lo
        if not ok:
            left = "(" if field in _OPEN_LOW else "["
            raise ParameterError(f"{label(field)} = {v!r} is outside the valid range {left}{lo:g}, {hi:g}{')' if open_hi else ']'}")
    tau = s.actuator_time_constant_s
    if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not 0.0 <= tau <= 1.0:
        raise ParameterError(f"{label('actuator_time_constant_s')} = {tau!r} s is outside the valid range [0, 1] s")
    rate = s.actuator_rate_limit_Pa_s
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or math.isnan(rate) or rate < 1e3:
        raise ParameterError(f"{label('actuator_rate_limit_Pa_s')} = {rate!r} Pa/s is outside the valid range [1000, inf] Pa/s (inf: no rate limit)")
    if s.deadline_s <= LOCKUP_BOX_S[0]:
        raise ParameterError(f"{label('deadline_s')} = {s.deadline_s:g} s must exceed {LOCKUP_BOX_S[0]:g} s")
    return s


@dataclasses.dataclass(frozen=True)
class Layout:
    """How θ (a flat vector) maps to a controller, and its box.

    ``kind`` is ``"open-loop"`` (θ = the Bernstein coefficients) or ``"slip-pi"`` (θ =
    coefficients, k̂_p, k̂_i, reference values, the reference's start fraction, t_lock [s]);
    the gains are normalised,
    k_p = k̂_p·P_max/ω_in [Pa·s/rad] and k_i = k̂_i·P_max/(ω_in·0.1 s) [Pa/rad], so that a
    slip error of 1 % of the input speed moves the command by k̂_p % of P_max, or by k̂_i %
    per 0.1 s."""

    kind: str
    knots: int
    reference_knots: int
    span_s: float
    deadline_s: float
    pressure_max_Pa: float
    input_speed_rad_s: float
    actuator: Any

    @property
    def size(self) -> int:
        return self.knots if self.kind == "open-loop" else self.knots + 4 + self.reference_knots

    def box(self):
        lo = np.zeros(self.size)
        hi = np.ones(self.size)
        if self.kind == "slip-pi":
            k = self.knots
            lo[k : k + 2], hi[k : k + 2] = GAIN_BOX
            hi[-2] = REFERENCE_START_MAX
            lo[-1], hi[-1] = LOCKUP_BOX_S[0], self.deadline_s
        return lo, hi

    def controller(self, theta):
        ff = Bernstein(theta[: self.knots], self.span_s)
        if self.kind == "open-loop":
            return OpenLoop(ff, self.actuator)
        k, scale = self.knots, self.pressure_max_Pa / self.input_speed_rad_s
        return SlipPI(ff, theta[k] * scale, theta[k + 1] * scale / 0.1, theta[k + 2 : k + 2 + self.reference_knots], theta[-1], self.actuator, theta[-2])


def statistic(x, settings: RobustSettings):
    """The statistic S of ``settings`` over the batch axis of ``x``."""
    n = x.shape[0]
    mean = jnp.mean(x)
    if settings.statistic == "mean" or n == 1:
        return mean
    if settings.statistic == "mean-std":
        return mean + settings.kappa * jnp.std(x, ddof=1)
    worst = max(1, int(math.ceil((1.0 - settings.cvar_level) * n)))
    return jnp.mean(jnp.sort(x)[-worst:])


def _quantile(x, q):
    return x[0] if x.shape[0] == 1 else jnp.quantile(x, q)


def robust_loss(layout: Layout, sim, settings: RobustSettings, config, refs, paths, against=None):
    """``loss(theta, batched_params) -> (L, stats)`` (module docstring): the batch (its
    uncertain ``paths`` batched) runs as one ``vmap``; ``stats`` holds the per-sample
    objectives. ``refs`` = (W_ref [J], J_ref [rad/s³], T_ref [°C]). With ``against`` (the
    statistics S of W_f, J and T_peak of a design to beat, on the same batch), the first
    three terms are replaced by the dominance loss against them
    (:func:`~clutchjax.studies.optim.dominance_loss`: near zero exactly when every statistic is at
    least 0.05 % better)."""

    w_ref, j_ref, t_ref = refs

    def per_sample(theta, q):
        ctrl = layout.controller(theta)
        return objectives(sim(ctrl, q), q, None, config)

    def loss(theta, batched):
        obj = jax.vmap(per_sample, in_axes=(None, batch_axes(batched, paths)))(theta, batched)
        t, w, j, temp = obj.engagement_time_s, obj.friction_work_J, obj.peak_jerk_rad_s3, obj.peak_temperature_C
        spread = jnp.std(t, ddof=1) if t.shape[0] > 1 else 0.0 * t[0]
        late = jnp.maximum(_quantile(t, settings.quantile) - settings.deadline_s, 0.0) / 0.01
        hot = jnp.maximum(_quantile(temp, settings.quantile) - settings.temperature_limit_C, 0.0) if config.thermal else 0.0
        if against is None:
            main = (
                settings.work_weight * statistic(w, settings) / w_ref
                + settings.jerk_weight * statistic(j, settings) / j_ref
                + (settings.temperature_weight * statistic(temp, settings) / t_ref if config.thermal else 0.0)
            )
        else:
            n = 3 if config.thermal else 2
            stats = jnp.stack([statistic(w, settings), statistic(j, settings), statistic(temp, settings)][:n])
            main = dominance_loss(stats, jnp.asarray(against)[:n])
        value = main + settings.spread_weight * spread / (0.01 * settings.deadline_s) + CONSTRAINT_WEIGHT * (late**2 + hot**2)
        return value, obj

    return loss


@dataclasses.dataclass
class Design:
    """One optimised design: its ``controller`` (concrete), ``theta``, its ``layout``, the
    loss ``history`` per step and the ``steps`` run."""

    name: str
    controller: Any
    theta: np.ndarray
    layout: Layout
    history: list
    steps: int


def _to_u(theta, lo, hi):
    f = np.clip((np.asarray(theta, float) - lo) / (hi - lo), 1e-3, 1 - 1e-3)
    return np.log(f / (1 - f))


def _to_theta(u, lo, hi):
    return lo + (hi - lo) * jax.nn.sigmoid(u)


def optimise_design(
    name,
    layout: Layout,
    theta0,
    batched,
    sim,
    settings: RobustSettings,
    config,
    refs,
    paths,
    out=None,
    restart=False,
    log=print,
    identity: dict | None = None,
    against=None,
) -> Design:
    """Adam on θ (through u, module docstring) for the training ``batched`` parameters,
    checkpointed to ``out/checkpoint_<name>.npz`` (resumed when it holds this run)."""

    lo, hi = layout.box()
    loss = robust_loss(layout, sim, settings, config, refs, paths, against)
    lo_j, hi_j = jnp.asarray(lo), jnp.asarray(hi)
    value_and_grad = jax.jit(jax.value_and_grad(lambda u, b: loss(_to_theta(u, lo_j, hi_j), b), has_aux=True))
    opt = cosine_adam(settings.lr, max(settings.steps, 1))
    u0 = jnp.asarray(_to_u(theta0, lo, hi))
    search = AdamFit(u0, opt.init(u0), u0)  # the iterate, adam's state, the best point so far
    ckpt = None
    if out is not None:
        ident = run_identity(
            design=name,
            layout=dataclasses.asdict(layout) | {"actuator": None},
            actuator=layout.actuator,
            theta0=np.asarray(theta0, float),
            settings=_identity_settings(settings),
            config=config,
            against=None if against is None else np.asarray(against, float),
            **(identity or {}),
        )
        ckpt = Checkpoint(Path(out) / f"checkpoint_{name}.npz", CHECKPOINT_KIND, ident)
        resume_fit(search, ckpt, restart, log)

    def step(u):
        (value, obj), grad = value_and_grad(u, batched)
        value = float(value)
        if not math.isfinite(value) or not np.all(np.isfinite(np.asarray(grad))):
            raise ParameterError(f"design {name}: the loss or its gradient became non-finite at step {search.step}; try a smaller learning rate (lr)")
        t = np.asarray(obj.engagement_time_s)
        return value, grad, f"  lock-up {np.mean(t):.3f} ± {np.std(t):.3f} s  W_f {np.mean(np.asarray(obj.friction_work_J)) / 1e3:.2f} kJ"

    t0 = time.perf_counter()
    if search.step < settings.steps:
        log(f"{name}: compiling the batched loss and its gradient ({_batch_size(batched)} clutches)...")
    save = None if ckpt is None else (lambda _: ckpt.save(search.state, **search.arrays()))
    adam_steps(search, step, opt, settings.steps, settings.checkpoint_every, settings.patience, save, log, name=f"{name} loss", spec=".5f")
    theta = np.asarray(_to_theta(jnp.asarray(search.best_u), lo_j, hi_j))  # u0 until a step improves on it
    log(f"{name}: {search.step} steps, {time.perf_counter() - t0:.0f} s")
    return Design(name, layout.controller(jnp.asarray(theta)), theta, layout, list(search.history), search.step)


def _identity_settings(settings):
    d = dataclasses.asdict(settings)
    for k in ("patience", "checkpoint_every", "mc_samples"):
        d.pop(k)
    return d


def _batch_size(batched) -> int:
    sizes = {int(np.shape(x)[0]) for x in jax.tree_util.tree_leaves(batched) if np.ndim(x)}
    return sizes.pop() if sizes else 1


def _batched_nominal(params, paths):
    """``params`` as a batch of one (each of the uncertain ``paths`` of shape (1,))."""

    for path in paths:
        params = set_param(params, path, np.asarray([float(get_param(params, path))]))
    return params


def with_fade(params: Params, fade: bool) -> Params:
    return dataclasses.replace(params, thermal=dataclasses.replace(params.thermal, coupling="two-way")) if fade else params


def _check_samples(batched, config):

    for i in range(_batch_size(batched)):
        check_step(member(batched, i), config)


def _slip_reference0(layout: Layout, result, t_lock):
    """The slip reference fitted to a run's slip over [0, t_lock]: the start fraction f (on a
    grid of 0, 0.05, …, 0.85) and the interior values (least squares for each f, ends fixed
    at the input speed and at zero, clipped to [0, 1]) with the smallest residual; the values
    are fractions of the input speed. Returns (values, f)."""

    h = result.history
    t = np.asarray(h.time_s)
    slip = (np.asarray(h.speed_driving_rad_s) - np.asarray(h.speed_driven_rad_s)) / layout.input_speed_rad_s
    inside = t <= t_lock
    best = None
    for f in np.arange(0.0, 0.86, 0.05):
        s = np.clip((t[inside] / t_lock - f) / (1.0 - f), 0.0, 1.0)
        basis = bernstein_basis(s[:, None], layout.reference_knots + 1, np)
        coef, *_ = np.linalg.lstsq(basis[:, 1:-1], slip[inside] - basis[:, 0], rcond=None)
        coef = np.clip(coef, 0.0, 1.0)
        err = float(np.sum((basis[:, 1:-1] @ coef + basis[:, 0] - slip[inside]) ** 2))
        if best is None or err < best[0]:
            best = (err, coef, float(f))
    return best[1], best[2]


def design_all(
    params: Params,
    uncertainty,
    settings: RobustSettings,
    controller: str = "slip-pi",
    robust: bool = True,
    out=None,
    restart=False,
    log=print,
    config=TRAIN_CONFIG,
):
    """The designs of a comparison (module docstring): a dict name → :class:`Design` with
    ``open_loop_nominal``, ``open_loop_robust`` and, for ``controller = "slip-pi"``,
    ``closed_loop_robust``; and the training draws (K, n_uncertain). Without ``robust``:
    ``open_loop_nominal`` and, for slip-pi, ``closed_loop_nominal`` (the feedback designed
    for the nominal clutch alone)."""

    actuator = settings.actuator()
    nominal = with_fade(params, uncertainty.fade)
    sim = Simulation(nominal, config)
    batched, draws = sample_params(uncertainty, params, settings.samples, settings.seed, "train")
    _check_samples(batched, config)
    paths = uncertainty.paths
    one = _batched_nominal(nominal, paths)
    base = dict(
        knots=settings.knots,
        reference_knots=settings.reference_knots,
        span_s=settings.span_s,
        deadline_s=settings.deadline_s,
        pressure_max_Pa=float(params.clutch.pressure_max_Pa),
        input_speed_rad_s=float(rpm_to_rad_s(params.engine.speed_rpm)),
        actuator=actuator,
    )
    open_layout = Layout("open-loop", **base)
    theta0 = np.asarray(Bernstein.from_profile("sigmoid", base["pressure_max_Pa"], settings.knots, settings.span_s).coefficients, float)
    start = sim(open_layout.controller(jnp.asarray(theta0)))
    peak = float(start.thermal.metrics.peak_temperature_smooth_C) if start.thermal is not None else math.nan
    refs = (float(start.metrics.friction_work_J), float(start.metrics.peak_jerk_smooth_rad_s3), peak)
    identity = dict(params=nominal, uncertainty=uncertainty.to_dict(), refs=refs)
    designs = {}
    kw = dict(sim=sim, settings=settings, config=config, refs=refs, paths=paths, out=out, restart=restart, log=log, identity=identity)
    designs["open_loop_nominal"] = optimise_design("open_loop_nominal", open_layout, theta0, one, **kw)
    if not robust:
        batched = one
    # the robust designs must beat the nominal optimum on the training batch (dominance)
    nominal_obj = robust_loss(open_layout, sim, settings, config, refs, paths)(jnp.asarray(designs["open_loop_nominal"].theta), batched)[1]
    against = np.array([float(statistic(getattr(nominal_obj, k), settings)) for k in ("friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C")])
    if robust:
        designs["open_loop_robust"] = optimise_design("open_loop_robust", open_layout, designs["open_loop_nominal"].theta, batched, **kw, against=against)
    if controller == "slip-pi":
        # the feedback starts around the nominal optimum: its profile as the feedforward and
        # its slip on the nominal clutch as the reference, so that it starts where the nominal
        # clutch needs no correction and the gains correct the others
        pi_layout = Layout("slip-pi", **base)
        ff = designs["open_loop_nominal"].theta
        run = sim(designs["open_loop_nominal"].controller)
        # the reference starts as the open loop's slip on the nominal clutch, to its lock-up
        t_run = float(run.metrics.engagement_time_s) if bool(run.metrics.locked) else settings.deadline_s
        t_lock = float(np.clip(t_run, LOCKUP_BOX_S[0] + 0.01, settings.deadline_s - 0.01))
        values, start = _slip_reference0(pi_layout, run, t_lock)
        theta_pi = np.concatenate([ff, [2.0, 2.0], values, [start, t_lock]])
        name = "closed_loop_robust" if robust else "closed_loop_nominal"
        designs[name] = optimise_design(name, pi_layout, theta_pi, batched, **kw, against=against)
    return designs, draws


def monte_carlo(
    params: Params, uncertainty, designs: dict, settings: RobustSettings, train_draws=None, full_grid: bool = False, chunk: int = 32, keep: int = 4, log=print
):
    """Each design (a :class:`Design` or a bare controller) on ``settings.mc_samples`` held-out clutches (the "test" stream, checked
    disjoint from ``train_draws``): per design a dict metric → (n,) array
    (``engagement_time_s``, ∞ when it never locks; ``friction_work_J``; ``peak_jerk_rad_s3``;
    ``peak_temperature_C``), the first ``keep`` samples' histories (time, plate pressure,
    slip) and the held-out draws."""

    config = MC_FULL_CONFIG if full_grid else MC_CONFIG
    nominal = with_fade(params, uncertainty.fade)
    sim = Simulation(nominal, config)
    batched, draws = sample_params(uncertainty, params, settings.mc_samples, settings.seed, "test")
    if train_draws is not None:
        check_disjoint(np.asarray(train_draws), draws)
    _check_samples(batched, config)
    n = settings.mc_samples
    axes = batch_axes(batched, uncertainty.paths)
    row = lambda c, q: _mc_row(sim(c, q))  # noqa: E731
    if jax.process_count() > 1:  # each process runs its devices' shards of every chunk
        run = sharded_map(row, axes)
    else:
        mapped = jax.jit(jax.vmap(row, in_axes=(None, axes)))
        run = lambda c, part, count: mapped(c, part)  # noqa: E731
    samples, histories = {}, {}
    for name, design in designs.items():
        t0 = time.perf_counter()
        controller = _same_everywhere(getattr(design, "controller", design))
        rows = []
        for lo in range(0, n, chunk):
            part = _chunk(batched, uncertainty.paths, lo, lo + chunk)
            rows.append(jax.tree_util.tree_map(np.asarray, run(controller, part, min(chunk, n - lo))))
        cat = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}
        samples[name] = {k: cat[k] for k in ("engagement_time_s", "friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C")}
        histories[name] = {"time_s": cat["time_s"][0], "pressure_Pa": cat["pressure_Pa"][:keep], "slip_rad_s": cat["slip_rad_s"][:keep]}
        log(f"monte carlo {name}: {n} held-out clutches in {time.perf_counter() - t0:.0f} s")
    return samples, histories, draws


def _same_everywhere(controller):
    """Process 0's ``controller`` on every process of a run across several (each designed its
    own, and the last bits may differ between hosts); itself on one process."""
    if jax.process_count() == 1:
        return controller
    from jax.experimental import multihost_utils

    return jax.tree_util.tree_map(np.asarray, multihost_utils.broadcast_one_to_all(controller))


def _chunk(batched, paths, lo, hi):
    """Samples ``lo:hi`` of a batch (its uncertain ``paths`` sliced)."""

    for path in paths:
        batched = set_param(batched, path, np.asarray(get_param(batched, path))[lo:hi])
    return batched


def _mc_row(result):
    m, h = result.metrics, result.history
    return {
        "engagement_time_s": jnp.where(m.locked, m.engagement_time_s, jnp.inf),
        "friction_work_J": m.friction_work_J,
        "peak_jerk_rad_s3": m.peak_jerk_rad_s3,
        "peak_temperature_C": result.thermal.metrics.peak_temperature_C if result.thermal is not None else jnp.nan * m.friction_work_J,
        "time_s": h.time_s,
        "pressure_Pa": h.pressure_Pa,
        "slip_rad_s": h.speed_driving_rad_s - h.speed_driven_rad_s,
    }


def nominal_row(sim, controller) -> dict:
    """The main metrics of ``controller`` on the nominal clutch (plain floats)."""
    r = sim(controller)
    m = r.metrics
    return {
        "engagement_time_s": float(m.engagement_time_s) if bool(m.locked) else math.inf,
        "friction_work_J": float(m.friction_work_J),
        "peak_jerk_rad_s3": float(m.peak_jerk_rad_s3),
        "peak_temperature_C": float(r.thermal.metrics.peak_temperature_C) if r.thermal is not None else math.nan,
    }
