"""Optimise the engagement pressure profile (issue 5), beyond the paper's four strategies.

    clutchjax optimize [--family bernstein|monotone] [--knots K] [--steps N] [--out DIR] [--json]
    python -m optimize.profiles [...]            # the same

For each paper strategy S (linear, sigmoid, exponential, quartic) one problem is solved:
with d_i = 100·(f_i/f_i(S) − 1) for f = (W_f, peak jerk, peak temperature),

    minimise   10·Σ max(0, d_i + 0.05)² + 0.01·Σ d_i + 10·penalty
    penalty:   lock-up no later than 0.999 × S's own engagement time, peak temperature
               ≤ 250 °C (the fade threshold), optional torque and rate caps
               (:func:`clutchjax.penalty`, quadratic, C¹),

which is near zero exactly when every objective is at least 0.05 % better than S: the
problem looks for a profile that dominates S (see the comment on the loss below). Each
problem starts from the family member closest to S. The four problems run together as one
``vmap``-ped, jit-compiled gradient step (optax adam with a cosine schedule and the
parameters projected onto their box, or L-BFGS), on the reduced grid :data:`OPT_CONFIG`;
every reported number is re-simulated on the default grid (401 × 61, 3 s).

Outputs in ``--out`` (each written atomically): ``checkpoint.npz`` every few steps (a rerun
with the same settings resumes from it), ``profile_<strategy>.json`` (files that
``clutchjax simulate --profile`` reads), ``summary.json`` and ``summary.md`` (each
strategy beside its optimised profile, margins), ``profiles.png`` (the curves and the
driven-disc speeds) and ``progress.png`` (the loss per step).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

import clutchjax as cj

from . import checkpoint

STRATEGY_NAMES = ("linear", "sigmoid", "exponential", "quartic")

# Reduced setting for the optimisation loop: 21 radial nodes (the radial variation is
# smooth; the paper's 61 axial nodes resolve the thin heated layer), 2 s (every paper
# strategy locks by 1.62 s), histories every 10 ms. On the sigmoid case it reads the same
# peak temperature as the default grid within 0.02 K and the same W_f within 1e-9
# (tests/test_optimize.py checks both).
OPT_CONFIG = cj.SimConfig(n_radial=21, n_axial=61, t_end_s=2.0, save_dt_s=1e-2, snapshot_times_s=())
FINAL_CONFIG = cj.SimConfig(snapshot_times_s=())

# The loss, in per cent: with d_i = 100·(f_i/f_i(S) − 1) for f = (W_f, peak jerk, peak
# temperature),
#     DOMINANCE_WEIGHT·Σ w_i·max(0, d_i + MARGIN_PCT)² + MEAN_WEIGHT·Σ w_i·d_i + PENALTY_WEIGHT·penalty.
# The quadratic term pushes every objective at least MARGIN_PCT below S (dominance); the
# small linear term keeps improving them beyond it without letting the easy one (jerk,
# which drops by 20–30 %) buy the others' losses; everything is C¹. (A hard or sharply
# smoothed Chebyshev maximum was measured to oscillate under adam.) A penalty unit (10 ms
# late, 1 K over the limit) costs as much as 10 %. The Pareto front (optimize/pareto.py)
# uses the plain weighted sum instead (DOMINANCE_WEIGHT 0, MEAN_WEIGHT 1).
MARGIN_PCT = 0.05
DOMINANCE_WEIGHT = 10.0
MEAN_WEIGHT = 0.01
PENALTY_WEIGHT = 10.0
DEADLINE_SLACK = 1e-3  # the deadline is S's engagement time less 0.1 %
DEFAULT_OUT = "clutchjax-optimize"
CHECKPOINT_KIND = "optimize-checkpoint"
_SOURCE = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()  # a checkpoint belongs to this optimiser's code


@dataclasses.dataclass(frozen=True)
class Settings:
    """What defines an optimisation run (its fingerprint for resuming)."""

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


def validate_settings(s: Settings) -> Settings:
    """Clear errors before any computation (field, value, valid range)."""
    if s.family not in cj.FAMILIES:
        raise cj.ParameterError(f"--family = {s.family!r} must be one of {', '.join(cj.FAMILIES)}")
    if s.optimizer not in ("adam", "lbfgs"):
        raise cj.ParameterError(f"--optimizer = {s.optimizer!r} must be adam or lbfgs")
    checks = [
        ("--knots", s.knots, 2, 64),
        ("--steps", s.steps, 1, 100000),
        ("--patience", s.patience, 1, 100000),
        ("--checkpoint-every", s.checkpoint_every, 1, 100000),
    ]
    for name, v, lo, hi in checks:
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise cj.ParameterError(f"{name} = {v!r} must be a whole number in [{lo}, {hi}]")
    ranges = [("--lr", s.lr, 0.0, 10.0), ("--temperature-limit", s.temperature_limit_C, 30.0, 2000.0), ("--span-factor", s.span_factor, 0.5, 3.0)]
    for name, v, lo, hi in ranges:
        if not (math.isfinite(v) and lo < v <= hi):
            raise cj.ParameterError(f"{name} = {v:g} is outside the valid range ({lo:g}, {hi:g}]")
    for name, v in (("--torque-cap", s.torque_cap_Nm), ("--rate-limit", s.rate_limit_Pa_s)):
        if math.isnan(v) or v <= 0:
            raise cj.ParameterError(f"{name} = {v:g} must be a number > 0")
    return s


def make_profile(family, theta, t_span_s, rate_limit_Pa_s=None):
    """The profile of ``family`` for parameters ``theta`` (Bernstein coefficients or
    monotone increments, fractions of P_max; the monotone family builds the rate limit in,
    the Bernstein family gets it as a penalty)."""
    if family == "monotone":
        return cj.Monotone(theta, t_span_s, rate_limit_Pa_s)
    return cj.Bernstein(theta, t_span_s)


def start_theta(family, name, p_max, knots, t_span_s, rate_limit_Pa_s=None):
    """The member of ``family`` closest to paper strategy ``name``."""
    if family == "monotone":
        return np.asarray(cj.Monotone.from_profile(name, p_max, knots, t_span_s, rate_limit_Pa_s).increments, dtype=float)
    return np.asarray(cj.Bernstein.from_profile(name, p_max, knots, t_span_s).coefficients, dtype=float)


def box(family, knots, t_span_s, p_max, rate_limit_Pa_s=None):
    """Per problem, the (lower, upper) box of the parameters (for the projection)."""
    upper = []
    for span in np.atleast_1d(t_span_s):
        prof = make_profile(family, np.zeros(knots), float(span), rate_limit_Pa_s)
        upper.append(np.full(knots, prof.bounds(p_max)[1]))
    return np.zeros((len(upper), knots)), np.asarray(upper)


def strategy_objectives(params, config):
    """The objectives of the four paper strategies on ``config`` (a dict name -> Objectives)."""
    plan = cj.thermal_plan(params, config)
    out = {}
    for name in STRATEGY_NAMES:
        prof = cj.strategy(name)
        res = cj.rollout(params, prof, config, plan)
        out[name] = jax.tree_util.tree_map(float, cj.objectives(res, params, prof, config))
    return out


def build_problem(params, settings, config=OPT_CONFIG):
    """References, deadlines, spans and starting parameters of the four problems."""
    p_max = float(params.clutch.pressure_max_Pa)
    refs = strategy_objectives(params, config)
    deadline = np.array([refs[n].engagement_time_s * (1 - DEADLINE_SLACK) for n in STRATEGY_NAMES])
    span = np.minimum(settings.span_factor * np.array([refs[n].engagement_time_s for n in STRATEGY_NAMES]), config.t_end_s)
    rate = None if settings.family != "monotone" or math.isinf(settings.rate_limit_Pa_s) else settings.rate_limit_Pa_s
    theta0 = np.stack([start_theta(settings.family, n, p_max, settings.knots, float(t), rate) for n, t in zip(STRATEGY_NAMES, span)])
    reference = np.array([[getattr(refs[n], k) for k in cj.MAIN_OBJECTIVES] for n in STRATEGY_NAMES])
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
    problem (see the comment on the loss above)."""
    plan = cj.thermal_plan(params, config)

    def loss(theta, t_span, reference, deadline, weights):
        prof = make_profile(settings.family, theta, t_span, rate)
        res = cj.rollout(params, prof, config, plan)
        obj = cj.objectives(res, params, prof, config)
        cons = cj.Constraints(deadline, settings.temperature_limit_C, settings.torque_cap_Nm, settings.rate_limit_Pa_s)
        d = 100.0 * (obj.main() / reference - 1.0)
        dominance = jnp.sum(weights * jnp.maximum(d + MARGIN_PCT, 0.0) ** 2)
        return dominance_weight * dominance + mean_weight * jnp.sum(weights * d) + PENALTY_WEIGHT * cj.penalty(obj, cons), obj

    return loss


def feasible(obj, deadline, settings):
    """Per problem: every constraint holds (numpy bools)."""
    ok = (np.asarray(obj.engagement_time_s) <= deadline) & (np.asarray(obj.peak_temperature_C) <= settings.temperature_limit_C)
    ok &= np.asarray(obj.peak_torque_Nm) <= settings.torque_cap_Nm
    if settings.family == "bernstein":
        ok &= np.asarray(obj.max_rate_Pa_s) <= settings.rate_limit_Pa_s
    return ok


def _fingerprint(params, settings, problem, loss_options, config):
    # The step count is part of it: the learning-rate schedule depends on it.
    s = dataclasses.asdict(settings)
    for k in ("patience", "checkpoint_every"):
        s.pop(k)
    prob = {k: np.asarray(problem[k]).round(12).tolist() for k in ("weights", "reference", "deadline_s", "t_span_s", "theta0")}
    return json.dumps(
        {"settings": s, "params": cj.params_to_dict(params), "config": repr(config), "problem": prob, "loss": loss_options}, sort_keys=True, default=str
    )


_COMPILED = {}


def _compiled(params, settings, config, rate, loss_options):
    """The jit-compiled batched loss and its gradient, cached on everything they close
    over, so that repeated runs in one process (resume, Pareto, tests) compile once."""
    s = dataclasses.asdict(settings)
    for k in ("steps", "lr", "patience", "checkpoint_every", "optimizer"):  # not in the loss
        s.pop(k)
    key = json.dumps({"p": cj.params_to_dict(params), "s": s, "c": repr(config), "r": rate, "o": loss_options}, sort_keys=True, default=str)
    if key not in _COMPILED:
        loss = make_loss(params, settings, config, rate=rate, **loss_options)
        _COMPILED[key] = (jax.jit(jax.vmap(jax.value_and_grad(loss, has_aux=True))), jax.jit(jax.vmap(loss)), loss)
    return _COMPILED[key]


def optimise(params, settings: Settings, out: Path, restart=False, log=print, problem=None, names=STRATEGY_NAMES, config=OPT_CONFIG, **loss_options):
    """Run (or resume) a batch of problems (default: one per paper strategy, from
    :func:`build_problem`) on ``config``; returns ``(best_theta, problem, history)``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cj.remove_stale_temporaries(out)
    problem = build_problem(params, settings, config) if problem is None else problem
    value_and_grad, evaluate, loss = _compiled(params, settings, config, problem["rate"], loss_options)
    ref, dl_s, span, wts = (jnp.asarray(problem[k]) for k in ("reference", "deadline_s", "t_span_s", "weights"))
    theta = jnp.asarray(problem["theta0"])
    lower, upper = jnp.asarray(problem["lower"]), jnp.asarray(problem["upper"])
    n = theta.shape[0]

    if settings.optimizer == "adam":
        # Cosine decay to 5 % of the rate: large moves first, then settling.
        opt = optax.adam(optax.cosine_decay_schedule(settings.lr, settings.steps, 0.05))
        state = opt.init(theta)
    else:
        opt = optax.lbfgs()
        state = jax.vmap(opt.init)(theta)

        def lbfgs_step(th, st, t_span, reference, deadline, weights):
            fn = lambda x: loss(x, t_span, reference, deadline, weights)[0]  # noqa: E731
            value, grad = optax.value_and_grad_from_state(fn)(th, state=st)
            updates, st = opt.update(grad, st, th, value=value, grad=grad, value_fn=fn)
            return optax.apply_updates(th, updates), st, value

        lbfgs_step = jax.jit(jax.vmap(lbfgs_step))

    fingerprint = _fingerprint(params, settings, problem, loss_options, config)
    ckpt = out / "checkpoint.npz"
    step = 0
    best_theta, best_loss = np.asarray(theta), np.full(n, np.inf)
    best_feasible = np.zeros(n, dtype=bool)
    history = []  # per step: loss (n,), then the three main objectives (n, 3)
    ident = cj.record_identity(fingerprint=fingerprint, source=_SOURCE, optax=optax.__version__)
    found = checkpoint.load(ckpt, CHECKPOINT_KIND, ident, state, {"theta": theta}, log, "belongs to other settings") if ckpt.exists() and not restart else None
    if found is not None:
        state, data = found
        theta, best_theta = jnp.asarray(data["theta"]), np.asarray(data["best_theta"])
        best_loss, best_feasible, step = np.asarray(data["best_loss"]), np.asarray(data["best_feasible"]), int(data["step"])
        history = [row for row in np.asarray(data["history"])]
        log(f"resuming from {ckpt} at step {step}")

    def save_checkpoint():
        checkpoint.save(
            ckpt,
            CHECKPOINT_KIND,
            ident,
            state,
            theta=np.asarray(theta),
            best_theta=best_theta,
            best_loss=best_loss,
            best_feasible=best_feasible,
            step=np.asarray(step),
            history=np.asarray(history, dtype=float).reshape(len(history), n, 4),
        )

    t0 = time.perf_counter()
    last_improvement = step
    while step < settings.steps:
        if settings.optimizer == "adam":
            (value, obj), grad = value_and_grad(theta, span, ref, dl_s, wts)
            bad = ~np.all(np.isfinite(np.asarray(grad)), axis=1)
            if np.any(bad):  # never step along a non-finite gradient; say so
                log(f"step {step + 1}: non-finite gradient in problem(s) {[names[i] for i in np.flatnonzero(bad)]}; not moved")
                grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
            current = np.asarray(theta)
            updates, state = opt.update(grad, state, theta)
            theta = jnp.clip(optax.apply_updates(theta, updates), lower, upper)  # projection onto the box
        else:
            current = np.asarray(theta)
            value, obj = evaluate(theta, span, ref, dl_s, wts)
            theta, state, _ = lbfgs_step(theta, state, span, ref, dl_s, wts)
            theta = jnp.clip(theta, lower, upper)
        value = np.asarray(value)
        if not np.all(np.isfinite(value)):
            raise cj.ParameterError(f"the optimisation loss became non-finite at step {step}: {value}; check the parameters and the time step")
        ok = feasible(obj, np.asarray(dl_s), settings)
        # The best iterate: feasible beats infeasible, then the lower loss.
        better = (ok & ~best_feasible) | ((ok == best_feasible) & (value < best_loss - 1e-6))
        if np.any(better & (value < best_loss - 1e-4)) or np.any(better & ok & ~best_feasible):
            last_improvement = step
        best_theta = np.where(better[:, None], current, best_theta)
        best_loss = np.where(better, value, best_loss)
        best_feasible = best_feasible | (better & ok)
        history.append(np.concatenate([value[:, None], np.asarray(obj.main())], axis=1))
        step += 1
        log(
            f"step {step:4d}/{settings.steps}  loss "
            + " ".join(f"{v:+.4f}" for v in value)
            + f"  best {' '.join(f'{v:+.4f}' for v in best_loss)}  feasible {int(best_feasible.sum())}/{n}  ({time.perf_counter() - t0:.0f} s)"
        )
        if step % settings.checkpoint_every == 0 or step == settings.steps:
            save_checkpoint()
        if step - last_improvement >= settings.patience:
            log(f"no problem improved in {settings.patience} steps: stopping early")
            save_checkpoint()
            break
    return best_theta, problem, np.asarray(history, dtype=float).reshape(len(history), n, 4)


def resimulate_profiles(params, settings, thetas, spans, rate=None, config=FINAL_CONFIG):
    """Simulate a batch of family members on ``config`` (default: the default grid) in one
    vmapped call; returns the batched :class:`clutchjax.Result`."""
    plan = cj.thermal_plan(params, config)
    batched = jax.jit(jax.vmap(lambda th, sp: cj.rollout(params, make_profile(settings.family, th, sp, rate), config, plan)))
    return batched(jnp.asarray(thetas), jnp.asarray(spans))


def member(batched, i):
    """Member ``i`` of a batched result."""
    return jax.tree_util.tree_map(lambda a: a[i], batched)


def resimulate(params, settings, best_theta, problem, config=FINAL_CONFIG):
    """The strategies and the optimised profiles on the default grid: their metrics (dicts
    of plain values) and results (for the plots)."""
    plan = cj.thermal_plan(params, config)
    rows, results = {}, {}
    for name in STRATEGY_NAMES:
        res = cj.rollout(params, cj.strategy(name), config, plan)
        rows[name], results[name] = res.metrics_dict(), res
    res_opt = resimulate_profiles(params, settings, best_theta, problem["t_span_s"], problem["rate"], config)
    optimised = {}
    for i, name in enumerate(STRATEGY_NAMES):
        one = member(res_opt, i)
        optimised[name] = one.metrics_dict()
        results[f"optimised vs {name}"] = one
    return rows, optimised, results


KEYS = ("friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C")


def dominated(optimised, strategy):
    """True when ``optimised`` beats ``strategy`` on W_f, peak jerk and peak temperature and
    locks no later (all from the default-grid metrics)."""
    if not optimised["locked"] or optimised["engagement_time_s"] is None:
        return False
    return all(optimised[k] < strategy[k] for k in KEYS) and optimised["engagement_time_s"] <= strategy["engagement_time_s"]


def summarise(params, settings, best_theta, problem, history, out: Path, plots=True, opt_config=OPT_CONFIG, final_config=FINAL_CONFIG):
    """Re-simulate on ``final_config`` (default: the default grid), write the profile files,
    the summary and the plots; returns the summary dict."""
    rows, optimised, results = resimulate(params, settings, best_theta, problem, final_config)
    p_max = float(params.clutch.pressure_max_Pa)
    entries = []
    for i, name in enumerate(STRATEGY_NAMES):
        m = optimised[name]
        prof = make_profile(settings.family, best_theta[i], float(problem["t_span_s"][i]), problem["rate"])
        beats = [s for s in STRATEGY_NAMES if dominated(m, rows[s])]
        margins = {k: 100.0 * (m[k] - rows[name][k]) / rows[name][k] for k in KEYS}
        fname = out / f"profile_{name}.json"
        keep = ("engagement_time_s", "friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C", "peak_torque_Nm")
        cj.save_profile(
            prof,
            fname,
            p_max,
            note=f"optimised against the paper's {name} strategy (clutchjax optimize, {settings.family}, {settings.knots} parameters)",
            metrics_default_grid={k: m[k] for k in keep},
        )
        entries.append(
            {
                "against": name,
                "profile_file": str(fname),
                **{k: m[k] for k in keep},
                "strategy": {k: rows[name][k] for k in keep},
                "margins_pct": margins,
                "engagement_time_margin_s": None if m["engagement_time_s"] is None else m["engagement_time_s"] - rows[name]["engagement_time_s"],
                "dominates": beats,
            }
        )
    best = max(entries, key=lambda e: (len(e["dominates"]), -max(e["margins_pct"].values())))
    summary = {
        "family": settings.family,
        "knots": settings.knots,
        "optimizer": settings.optimizer,
        "steps_run": int(history.shape[0]),
        "optimisation_grid": [opt_config.n_radial, opt_config.n_axial, opt_config.t_end_s],
        "final_grid": [final_config.n_radial, final_config.n_axial, final_config.t_end_s],
        "dt_s": final_config.dt_s,
        "friction_work_J": best["friction_work_J"],
        "peak_jerk_rad_s3": best["peak_jerk_rad_s3"],
        "peak_temperature_C": best["peak_temperature_C"],
        "engagement_time_s": best["engagement_time_s"],
        "profile_file": best["profile_file"],
        "dominates": best["dominates"],
        "against": best["against"],
        "profiles": entries,
    }
    cj.atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    cj.atomic_write_text(out / "summary.md", summary_markdown(summary))
    if plots:
        from . import plots as oplots

        oplots.profiles(params, results, STRATEGY_NAMES, out / "profiles.png")
        oplots.progress(history, STRATEGY_NAMES, out / "progress.png")
    return summary


def summary_markdown(s) -> str:
    lines = [
        f"# Optimised pressure profiles ({s['family']}, {s['knots']} parameters, {s['optimizer']}, {s['steps_run']} steps)",
        "",
        f"Optimised on the {s['optimisation_grid'][0]} × {s['optimisation_grid'][1]} grid over {s['optimisation_grid'][2]:g} s; "
        f"every number below re-simulated on the default {s['final_grid'][0]} × {s['final_grid'][1]} grid over {s['final_grid'][2]:g} s. "
        "Margins are (optimised − strategy)/strategy.",
        "",
        "| against | engagement [s] | W_f [kJ] | peak jerk [rad/s³] | peak temperature [°C] | margins W_f / jerk / T | dominates |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in s["profiles"]:
        st, mg = e["strategy"], e["margins_pct"]
        t_opt = "not locked" if e["engagement_time_s"] is None else f"{e['engagement_time_s']:.4f}"
        lines.append(
            f"| {e['against']} | {t_opt} (strategy {st['engagement_time_s']:.4f}) | {e['friction_work_J'] / 1e3:.2f} ({st['friction_work_J'] / 1e3:.2f}) | "
            f"{e['peak_jerk_rad_s3']:.4g} ({st['peak_jerk_rad_s3']:.4g}) | {e['peak_temperature_C']:.2f} ({st['peak_temperature_C']:.2f}) | "
            f"{mg['friction_work_J']:+.2f} % / {mg['peak_jerk_rad_s3']:+.1f} % / {mg['peak_temperature_C']:+.2f} % | {', '.join(e['dominates']) or 'none'} |"
        )
    lines += ["", "Strategy values in parentheses.", ""]
    return "\n".join(lines)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"{self.prog}: error: {message}".replace("\n", " "), file=sys.stderr)
        raise SystemExit(2)


def _float(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def main(argv=None) -> int:
    jax.config.update("jax_enable_x64", True)
    parser = _Parser(prog="clutchjax optimize", description="Optimise the pressure profile against each of the paper's four strategies.")
    d = Settings()
    parser.add_argument("--family", default=d.family, help=f"profile family: {', '.join(cj.FAMILIES)} (default {d.family})")
    parser.add_argument("--knots", type=int, default=d.knots, help=f"profile parameters K (default {d.knots})")
    parser.add_argument("--steps", type=int, default=d.steps, help=f"optimiser steps (default {d.steps})")
    parser.add_argument("--optimizer", default=d.optimizer, help="adam (default) or lbfgs")
    parser.add_argument("--lr", type=_float, default=d.lr, help=f"adam learning rate (default {d.lr})")
    parser.add_argument("--temperature-limit", type=_float, default=d.temperature_limit_C, help="peak temperature limit [°C] (default 250)")
    parser.add_argument("--torque-cap", type=_float, default=d.torque_cap_Nm, help="peak friction torque cap [N·m] (default none)")
    parser.add_argument("--rate-limit", type=_float, default=d.rate_limit_Pa_s, help="actuator limit on dP/dt [Pa/s] (default none)")
    parser.add_argument("--patience", type=int, default=d.patience, help=f"stop after this many steps without improvement (default {d.patience})")
    parser.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, help="steps between checkpoints (default 10)")
    parser.add_argument("--params", type=Path, help="parameter file over the defaults")
    parser.add_argument(
        "--dt", type=_float, default=None, help="driveline time step [s], at most 5e-4 (default 1e-4, or smaller where the parameter set needs it)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(DEFAULT_OUT),
        help=f"output folder (default ./{DEFAULT_OUT}); a rerun with the same settings resumes from its verified checkpoint, other settings start afresh",
    )
    parser.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--json", action="store_true", help="print one JSON object (the profile that dominates the most strategies)")
    args = parser.parse_args(argv)
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    try:
        settings = validate_settings(
            Settings(
                args.family,
                args.knots,
                args.steps,
                args.optimizer,
                args.lr,
                args.temperature_limit,
                args.torque_cap,
                args.rate_limit,
                d.span_factor,
                args.patience,
                args.checkpoint_every,
            )
        )
        params = cj.load_params(args.params) if args.params else cj.default_params()
        out = args.out
        if out.exists() and not out.is_dir():
            raise cj.ParameterError(f"--out {str(out)!r} exists and is not a folder")
        dt, note = cj.choose_step(params, args.dt)
        if note:
            log(f"clutchjax optimize: note: {note}")
        opt_config, final_config = cj.with_step(OPT_CONFIG, dt), cj.with_step(FINAL_CONFIG, dt)
        cj.check_step(params, final_config)
        best_theta, problem, history = optimise(params, settings, out, args.restart, log, config=opt_config)
        summary = summarise(params, settings, best_theta, problem, history, out, plots=not args.no_plots, opt_config=opt_config, final_config=final_config)
    except (cj.ParameterError, OSError) as e:
        print(f"clutchjax optimize: error: {e}".replace("\n", " "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("clutchjax optimize: interrupted (rerun the same command to resume from the last checkpoint)", file=sys.stderr)
        return 130
    if args.json:
        keys = ("friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C", "engagement_time_s", "profile_file", "dominates", "against")
        print(json.dumps({**{k: summary[k] for k in keys}, "profiles": summary["profiles"]}))
    else:
        print(summary_markdown(summary))
        print(f"wrote {out}/ (profile_*.json, summary.json, summary.md" + ("" if args.no_plots else ", profiles.png, progress.png") + ")")
    return 0


if __name__ == "__main__":
    sys.exit(main())
