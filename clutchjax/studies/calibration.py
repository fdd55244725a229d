"""``clutchjax calibrate``: fit bounded parameters to target numbers by gradient descent
through the coupled model (optax), checkpointed and resumable.

Parameters in, targets in, fit out:

- the *free parameters*: a sequence of ``(subsystem, field, lower, upper, why)``; each is
  mapped to an unconstrained number u by ``value = lower + (upper − lower)·sigmoid(u)``, so
  that every iterate stays inside its bounds. :data:`PAPER_FREE` are the 13 parameters the
  paper does not state, bounded by the friction material's published ranges;
- the *targets*: a sequence of :class:`clutchjax.studies.paper.Target` (a case, a measure of a
  :class:`~clutchjax.Result`, the reported value, a weight; weight 0: shown, not fitted).
  A case is the name of a paper loading strategy, simulated at the parameter set's speed.
  Default: every number the paper reports (:data:`clutchjax.studies.paper.TARGETS`);
- the *fit*: the parameter set that minimises the weighted mean of the squared relative
  residuals (ours − target)/|target|, with a report of every target's residual.

The parameters the paper does state (fan inertia, load curve, input speed, power, P_max,
the pressure strategies) stay at the starting set's values (:data:`START`: the result of a
first fit from engineering estimates). The fit runs on a reduced thermal grid
(:data:`FIT_CONFIG`, 101 × 61) and the report compares it with the default grid.

Outputs in the output folder, each written atomically: ``checkpoint.npz`` every few steps (a
rerun with the same settings resumes from it), ``calibrated.toml`` (the fitted parameter
set, commented), ``report.json`` and ``report.md`` (every target's residual on the fit grid
and on the default grid).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..model.config import SimConfig
from ..model.pressure import strategy
from ..model.thermal import stable_step_s, thermal_plan
from ..sim.simulate import rollout
from . import paper as _paper
from .adam_fit import AdamFit, adam_steps
from .adam_fit import resume as resume_fit
from .paper import PAPER_FREE
from .targets import case_params, check_free, with_free
from ..io.checkpoint import CHECKPOINT_FILE, Checkpoint, run_identity
from ..io.files import atomic_write_text, load_params, remove_stale_temporaries, save_params
from ..sim.limits import with_step
from ..model.params import ParameterError, default_params, get_param
from .posterior import Posterior, fit_quality_text, identifiability_text, laplace
from ..model.driveline import StepWarning, check_step

__all__ = [
    "CONVERGENCE_CHI2",
    "RESOLUTION_CHI2",
    "STALL_ITERATIONS",
    "predicted_decrease",
    "levenberg_marquardt",
    "PAPER_FREE",
    "FIT_CONFIG",
    "START",
    "DEFAULT_OUT",
    "CHECKPOINT_KIND",
    "to_unconstrained",
    "to_params",
    "simulate_cases",
    "residuals",
    "select_targets",
    "make_loss",
    "calibrate",
    "evaluate",
    "summary",
    "build_report",
    "report_markdown",
    "TARGETS_CHECKPOINT_KIND",
    "TARGETS_OUT",
    "with_free",
    "case_plans",
    "model_values",
    "make_residuals",
    "TargetFit",
    "CompiledFit",
    "check_cases",
    "compile_fit",
    "fit_targets",
    "targets_identity",
]


# The fit grid keeps the paper's 61 axial nodes: the uniformity coefficient (Eq. 19) is a
# plain standard deviation over the nodes of a line, so it depends on their number (first
# order); on 101 × 16 it reads 9 % above the default grid. 101 radial nodes cost little.
FIT_CONFIG = SimConfig(n_radial=101, n_axial=61, snapshot_times_s=())
# The fit starts from our first stage's result (not from the fitted defaults), so that
# rerunning it reproduces the committed result (optimize/results/calibration).
START = Path(__file__).resolve().parents[1] / "data" / "calibration_start.toml"
DEFAULT_OUT = "clutchjax-calibrate"
TARGETS_OUT = "clutchjax-calibrate-targets"
CHECKPOINT_KIND = "calibrate-checkpoint"


def _logit(x):
    return math.log(x / (1 - x))


def to_unconstrained(params, free=PAPER_FREE):
    """The unconstrained vector u of the ``free`` parameters of ``params`` (values within
    1e-3 of the range of a bound are moved that far inside)."""
    u = []
    for sub, field, lo, hi, _ in free:
        v = float(getattr(getattr(params, sub), field))
        frac = min(max((v - lo) / (hi - lo), 1e-3), 1 - 1e-3)
        u.append(_logit(frac))
    return jnp.asarray(u)


def to_params(u, base, free=PAPER_FREE):
    """``base`` with each ``free`` parameter set to lower + (upper − lower)·sigmoid(u_i)."""
    values = {}
    for i, (sub, field, lo, hi, _) in enumerate(free):
        values.setdefault(sub, {})[field] = lo + (hi - lo) * jax.nn.sigmoid(u[i])
    return dataclasses.replace(base, **{sub: dataclasses.replace(getattr(base, sub), **kw) for sub, kw in values.items()})


def simulate_cases(params, config, plan, remat=False, cases=None):
    """``{case: Result}`` of the named loading strategies (default: the paper's four)."""
    return {case: rollout(params, strategy(case), config, plan, remat) for case in (cases or _paper.CASES)}


def residuals(params, results, targets=None):
    """Relative residuals (ours − target)/|target| of the ``targets`` (default: the paper's)
    whose case is in ``results``, in the targets' order."""
    targets = _paper.TARGETS if targets is None else targets
    return jnp.stack([(t.measure(params, results[t.case]) - t.paper) / abs(t.paper) for t in targets if t.case in results])


def select_targets(targets=None, cases=None):
    """``(targets, cases)``: the targets of ``cases`` (default: all) and their cases in the
    order the targets first name them. An unknown, repeated or empty set of cases is a
    :class:`ParameterError`."""
    targets = tuple(_paper.TARGETS if targets is None else targets)
    known = tuple(dict.fromkeys(t.case for t in targets))
    if cases is None:
        return targets, known
    cases = tuple(cases)
    bad = [c for c in cases if c not in known]
    if not cases or bad or len(set(cases)) != len(cases):
        raise ParameterError(f"cases = {cases!r} must be distinct names among {', '.join(known)}")
    return tuple(t for t in targets if t.case in cases), tuple(c for c in known if c in cases)


def make_loss(base, config, plan, targets=None, free=PAPER_FREE):
    """``(value_and_grad, targets, weights)``: the jit-compiled loss
    Σ w_i·r_i² / Σ w_i over the relative residuals r of ``targets`` (default: the paper's)
    as a function of the unconstrained vector u of ``free``, with its gradient (and the
    residuals as auxiliary output)."""
    targets, cases = select_targets(targets)
    weights = np.array([t.weight for t in targets])

    def loss(u):
        params = to_params(u, base, free)
        res = residuals(params, simulate_cases(params, config, plan, remat=True, cases=cases), targets)
        return jnp.sum(weights * res**2) / np.sum(weights), res

    return jax.jit(jax.value_and_grad(loss, has_aux=True)), targets, weights


def _checkpoint(out, base, lr, config, free, targets, cases):
    """The run's checkpoint; its identity holds everything but the step count (a finished
    run can be extended with more steps) and the patience."""
    fitted = [(t.case, t.key, t.weight, t.paper) for t in targets]
    ident = run_identity(free=free, lr=lr, base=base, config=config, targets=fitted, cases=cases)
    return Checkpoint(Path(out) / CHECKPOINT_FILE, CHECKPOINT_KIND, ident, foreign="belongs to another configuration")


def _descend(fit, value_and_grad, opt, targets, weights, steps, checkpoint_every, patience, ckpt, log):
    """The paper fit's Adam steps (:func:`~clutchjax.studies.adam_fit.adam_steps`), each progress line naming the worst
    fitted target."""

    def step(u):
        (loss, res), grad = value_and_grad(u)
        loss = float(loss)
        if not math.isfinite(loss):
            raise ParameterError(f"the calibration loss became {loss} at step {fit.step}; check the parameters and the time step")
        worst = int(np.argmax(np.abs(np.asarray(res)) * (weights > 0)))
        t = targets[worst]
        return loss, grad, f"  worst fitted: {t.case} {t.key} {float(res[worst]) * 100:+.1f} %"

    adam_steps(fit, step, opt, steps, checkpoint_every, patience, lambda _: ckpt.save(fit.state, **fit.arrays()), log)


def calibrate(
    out=DEFAULT_OUT,
    steps: int = 150,
    lr: float = 0.05,
    checkpoint_every: int = 10,
    restart: bool = False,
    base=None,
    patience: int = 40,
    log=print,
    config: SimConfig = FIT_CONFIG,
    write_report: bool = True,
    cases=None,
    free=PAPER_FREE,
    targets=None,
) -> dict:
    """Run (or resume from ``out/checkpoint.npz``) the calibration of ``free`` against
    ``targets`` (default: the paper's) from ``base`` (default: :data:`START`), by adam at
    learning rate ``lr`` in the unconstrained space (gradients clipped to norm 1). Returns
    the report dict, or with ``write_report=False`` ``{"u": best unconstrained vector,
    "last_u": the last one, "loss": best loss, "steps": steps run}``. ``cases`` fits the
    targets of those cases only (a report needs all)."""
    base = base or load_params(START)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    plan = thermal_plan(base, config)
    if write_report and cases is not None:
        raise ParameterError("a calibration report compares every case: cases must be None with write_report=True")
    targets, cases_run = select_targets(targets, cases)
    value_and_grad, targets, weights = make_loss(base, config, plan, targets, free)
    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(lr))
    u = to_unconstrained(base, free)
    fit = AdamFit(u, opt.init(u), u)
    ckpt = _checkpoint(out, base, lr, config, free, targets, cases_run)
    resume_fit(fit, ckpt, restart, log)
    _descend(fit, value_and_grad, opt, targets, weights, steps, checkpoint_every, patience, ckpt, log)
    if not write_report:
        return {"u": np.asarray(fit.best_u), "last_u": np.asarray(fit.u), "loss": fit.best_loss, "steps": fit.step}
    fitted = to_params(fit.best_u, base, free)
    fitted = jax.tree_util.tree_map(lambda x: float(x) if isinstance(x, jax.Array) and x.ndim == 0 else x, fitted)
    report = build_report(fitted, fit.best_loss, fit.step, fit.history, config, free, targets)
    save_params(fitted, out / "calibrated.toml")
    atomic_write_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    atomic_write_text(out / "report.md", report_markdown(report))
    log(f"wrote {out / 'calibrated.toml'}, {out / 'report.md'}")
    return report


def evaluate(params, config=None, targets=None):
    """Every target (default: the paper's) on ``config`` (default: the default grid), as a
    list of rows: case, key, label, unit, the target value, ours, the error [%], weight, note."""
    targets, cases = select_targets(targets)
    config = config or SimConfig(snapshot_times_s=())
    plan = thermal_plan(params, config)
    results = simulate_cases(params, config, plan, cases=cases)
    rows = []
    for t in targets:
        ours = float(t.measure(params, results[t.case]))
        rows.append(
            {
                "case": t.case,
                "key": t.key,
                "label": t.label,
                "unit": t.unit,
                "paper": t.paper,
                "ours": ours,
                "error_pct": 100 * (ours - t.paper) / abs(t.paper),
                "weight": t.weight,
                "note": t.note,
            }
        )
    return rows


def summary(rows, fitted_only=False):
    """Median and worst |error| [%] over ``rows`` (with ``fitted_only``: the fitted ones)."""
    errs = np.array([abs(r["error_pct"]) for r in rows if r["weight"] > 0 or not fitted_only])
    return {"median_abs_error_pct": float(np.median(errs)), "worst_abs_error_pct": float(np.max(errs)), "n": int(errs.size)}


def build_report(params, loss, steps, history, fit_config=FIT_CONFIG, free=PAPER_FREE, targets=None):
    """The report of a fit: the fitted ``free`` parameters with their bounds, and every
    target on the fit grid and on the default grid (at the fit's driveline step)."""
    fit_rows = evaluate(params, fit_config, targets)
    rows = evaluate(params, with_step(SimConfig(snapshot_times_s=()), fit_config.dt_s), targets)
    fitted = [
        {"parameter": f"{sub}.{field}", "value": float(getattr(getattr(params, sub), field)), "lower": lo, "upper": hi, "bounds": why}
        for sub, field, lo, hi, why in free
    ]
    return {
        "loss": loss,
        "steps": steps,
        "loss_history": history,
        "free_parameters": fitted,
        "fit_grid": [fit_config.n_radial, fit_config.n_axial],
        "dt_s": fit_config.dt_s,
        "targets_fit_grid": fit_rows,
        "targets": rows,
        "summary_all": summary(rows),
        "summary_fitted": summary(rows, fitted_only=True),
    }


def report_markdown(report) -> str:
    """The report as Markdown: the fitted parameters, then every target beside ours."""
    lines = [
        "# Calibration report",
        "",
        f"Loss {report['loss']:.5g} after {report['steps']} steps (weighted mean squared relative residual, fit grid "
        f"{report['fit_grid'][0]} × {report['fit_grid'][1]}). Residuals below on the default 401 × 61 grid.",
        "",
        "| parameter | fitted | bounds | why these bounds |",
        "|---|---|---|---|",
    ]
    for f in report["free_parameters"]:
        lines.append(f"| `{f['parameter']}` | {f['value']:.5g} | [{f['lower']:g}, {f['upper']:g}] | {f['bounds']} |")
    lines += ["", "| case | quantity | paper | ours | error | fitted | note |", "|---|---|---|---|---|---|---|"]
    for r in report["targets"]:
        lines.append(
            f"| {r['case']} | {r['label']} [{r['unit']}] | {r['paper']:.5g} | {r['ours']:.5g} | {r['error_pct']:+.1f} % | "
            f"{'weight ' + format(r['weight'], 'g') if r['weight'] else 'no'} | {r['note']} |"
        )
    a, f = report["summary_all"], report["summary_fitted"]
    lines += [
        "",
        f"All {a['n']} numbers: median |error| {a['median_abs_error_pct']:.1f} %, worst {a['worst_abs_error_pct']:.1f} %.",
        f"The {f['n']} fitted numbers: median |error| {f['median_abs_error_pct']:.1f} %, worst {f['worst_abs_error_pct']:.1f} %.",
        "",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# Calibration to measured targets with standard uncertainties (χ² in σ units)
# ---------------------------------------------------------------------------------------

TARGETS_CHECKPOINT_KIND = "calibrate-targets-checkpoint"


def _theta(u, free):
    """Physical values of the ``free`` parameters from the unconstrained vector u."""
    lo = jnp.asarray([f.lower for f in free])
    hi = jnp.asarray([f.upper for f in free])
    return lo + (hi - lo) * jax.nn.sigmoid(u)


def _u_of(theta, free):
    return jnp.asarray([_logit(min(max((float(t) - f.lower) / (f.upper - f.lower), 1e-6), 1 - 1e-6)) for t, f in zip(theta, free)])


def _case_config(config: SimConfig, case) -> SimConfig:
    return dataclasses.replace(config, thermal=bool(case.thermal), snapshot_times_s=())


def case_plans(base, targets, config):
    """The thermal plan of every case of ``targets`` (None for a driveline-only case), from
    ``base`` with the case's speed and overrides."""

    return tuple(thermal_plan(case_params(base, c), _case_config(config, c)) if c.thermal else None for c in targets.cases)


def model_values(theta, base, free, targets, config, plans, remat=False):
    """Our value of every measured target of ``targets`` (a vector, in the targets' order)
    with the ``free`` parameters at ``theta``; each case simulated once."""

    params = with_free(base, free, theta)
    results = []
    for case, plan in zip(targets.cases, plans):
        p = case_params(params, case)
        results.append((p, rollout(p, case.profile, _case_config(config, case), plan, remat)))
    return jnp.stack([jnp.asarray(m.model(*results[m.case]), dtype=jnp.result_type(float)) for m in targets.measured])


def _priors(free):
    idx = [i for i, f in enumerate(free) if f.prior_mean is not None]
    return idx, np.array([free[i].prior_mean for i in idx]), np.array([free[i].prior_sigma for i in idx])


def make_residuals(base, free, targets, config, plans=None, remat=False):
    """``residuals(theta, values, sigmas)``: (model − values)/sigmas for the data, then
    (θ − prior mean)/prior σ for the free parameters with a prior. ``values`` and ``sigmas``
    are arguments, so that new data (a synthetic draw) reuse the compiled function."""
    plans = case_plans(base, targets, config) if plans is None else plans
    idx, pm, ps = _priors(free)

    def residuals_(theta, values, sigmas):
        r = (model_values(theta, base, free, targets, config, plans, remat) - values) / sigmas
        if idx:
            r = jnp.concatenate([r, (theta[jnp.asarray(idx)] - pm) / ps])
        return r

    return residuals_


@dataclasses.dataclass
class TargetFit:
    """The result of :func:`fit_targets`: the fitted parameter set ``params``, the
    ``posterior`` (:class:`~clutchjax.studies.posterior.Posterior`), the ``analysis`` dict of
    :func:`~clutchjax.studies.posterior.laplace`, one row per target (``rows``), the χ² history
    (``history``: Adam steps, then Levenberg–Marquardt iterations), the steps run, and whether
    the fit converged (``converged``, ``convergence``: why it stopped)."""

    params: object
    posterior: object
    analysis: dict
    rows: list
    history: list
    adam_steps: int
    lm_iterations: int
    targets: object
    free: tuple
    converged: bool = (
        False  #: the fit reached its optimum (:func:`predicted_decrease` below :data:`CONVERGENCE_CHI2`, or the model's resolution: :data:`RESOLUTION_CHI2`)
    )
    convergence: str = ""  #: why the fit stopped, in one line

    def report(self) -> dict:
        """The fit as JSON-ready data (what ``clutchjax calibrate --targets --json`` prints,
        less ``params_file``)."""
        a = self.analysis
        paths = [f.path for f in self.free]

        def fin(x):
            return float(x) if math.isfinite(float(x)) else None

        return {
            "chi2": a["chi2"],
            "dof": a["dof"],
            "chi2_with_priors": a["chi2_with_priors"],
            "converged": self.converged,
            "convergence": self.convergence,
            "fit_quality": fit_quality_text(a["chi2"], a["dof"]),
            "free": {
                f.path: {
                    "value": float(self.posterior.mean[i]),
                    "std": fin(a["std"][i]),
                    "at_bound": bool(a["at_bound"][i]),
                    "lower": f.lower,
                    "upper": f.upper,
                    "prior": None if f.prior_mean is None else {"mean": f.prior_mean, "sigma": f.prior_sigma},
                    "why": f.why,
                }
                for i, f in enumerate(self.free)
            },
            "correlation": {p: {q: fin(a["correlation"][i, j]) for j, q in enumerate(paths)} for i, p in enumerate(paths)},
            "fisher": [[float(x) for x in row] for row in a["fisher"]],
            "singular_values": [float(s) for s in a["singular_values"]],
            "combinations": [{p: float(v) for p, v in zip(paths, row)} for row in a["combinations"]],
            "condition_number": fin(a["condition_number"]),
            "identifiable": a["identifiable"],
            "identifiability": identifiability_text(a, paths),
            "residuals": self.rows,
            "adam_steps": self.adam_steps,
            "lm_iterations": self.lm_iterations,
            "chi2_history": self.history,
        }


CONVERGENCE_CHI2 = 1e-6  # a fit has converged when no Gauss-Newton step could lower chi2 by more
# ... or when it has reached the model's own resolution: the metrics are continuous but their
# slopes change where lock-up crosses a time step, so near the optimum of noisy data the
# linearised model can keep predicting a small gain that no step realises (seen: 1 of 12 noisy
# fits of tests/test_fit_targets.py predicting 1e-4 for 28 iterations while chi2 moved by
# 1e-5). Then the fit has converged if the last STALL_ITERATIONS iterations together lowered
# chi2 by less than CONVERGENCE_CHI2 (or no step lowers it) and the predicted gain is below
# RESOLUTION_CHI2: every parameter within about √RESOLUTION_CHI2 = 0.1 of its σ of the
# linearised optimum, which is what the data can tell.
RESOLUTION_CHI2 = 1e-2
STALL_ITERATIONS = 5


def predicted_decrease(jac, r, theta, lo, hi) -> float:
    """The decrease of χ² = |r|² that the undamped Gauss–Newton step predicts, |J δ|² with
    δ the least-squares solution of J δ = −r, over the parameters not held at a bound by
    the descent direction (J = ∂r/∂θ). In σ units it says how far the fit is from its
    optimum whatever the data's precision: below 1e-6, every parameter is within about
    1e-3 of its reported σ of where the linearised model puts the optimum."""
    g = jac.T @ r  # half the gradient of χ²; descent is −g
    width = hi - lo
    held = ((theta <= lo + 1e-5 * width) & (g > 0)) | ((theta >= hi - 1e-5 * width) & (g < 0))
    j = jac[:, ~held] * width[~held][None, :]
    if j.shape[1] == 0:
        return 0.0
    step = np.linalg.lstsq(j, -r, rcond=None)[0]
    return float(np.sum((j @ step) ** 2))


def levenberg_marquardt(theta, values, sigmas, free, jac_fn, iterations, log, tol=CONVERGENCE_CHI2, replans=lambda: 0):
    """Projected Levenberg–Marquardt from ``theta``, in parameters scaled by their bounds'
    width and kept a hair inside the bounds (not in the sigmoid variables, whose
    derivative vanishes at a bound and would freeze a parameter that starts near one):
    ``(theta, r, J, χ² history, iterations run, converged, why)``, J = ∂r/∂θ at the
    returned point. It stops when the fit has converged: the Gauss–Newton step predicts a
    decrease of χ² below ``tol`` (:func:`predicted_decrease`, in σ units: a test relative to
    the data's precision, not to χ² itself, which is near 0 for precise data), or it has
    reached the model's resolution (:data:`RESOLUTION_CHI2`: the predicted decrease below
    1e-2 while the last :data:`STALL_ITERATIONS` iterations lowered χ² by less than ``tol``,
    or no step lowers it); otherwise when no damped step lowers χ² or after
    ``iterations``, and says so (``why``).
    ``replans()`` counts the thermal re-plans: after one, the current point is evaluated again
    on the new plan, so that a step is never accepted for a change of discretisation."""
    lo = np.array([f.lower for f in free])
    hi = np.array([f.upper for f in free])
    width = hi - lo
    inside_lo, inside_hi = lo + 1e-6 * width, hi - 1e-6 * width
    theta = np.clip(np.asarray(theta, dtype=float), inside_lo, inside_hi)
    r, jac = (np.asarray(x) for x in jac_fn(jnp.asarray(theta), values, sigmas))
    chi2 = float(r @ r)
    lam, history, it = 1e-3, [], 0
    stalled = False

    def at_resolution(left):  # within RESOLUTION_CHI2, and the last STALL_ITERATIONS accepted steps gained less than tol in all
        return left <= RESOLUTION_CHI2 and len(history) > STALL_ITERATIONS and history[-STALL_ITERATIONS - 1] - history[-1] < tol

    for it in range(1, iterations + 1):
        left = predicted_decrease(jac, r, theta, lo, hi)
        if left <= tol or at_resolution(left):
            it -= 1
            break
        js = jac * width[None, :]
        a = js.T @ js
        g = js.T @ r
        improved = False
        for _ in range(12):
            step = np.linalg.solve(a + lam * np.diag(np.diag(a) + 1e-12 * np.trace(a) + 1e-300), -g)
            th_new = np.clip(theta + step * width, inside_lo, inside_hi)
            before = replans()
            r_new, jac_new = (np.asarray(x) for x in jac_fn(jnp.asarray(th_new), values, sigmas))
            chi2_new = float(r_new @ r_new)
            if replans() != before:  # the trial re-planned: compare on one discretisation
                r, jac = (np.asarray(x) for x in jac_fn(jnp.asarray(theta), values, sigmas))
                chi2 = float(r @ r)
            if math.isfinite(chi2_new) and chi2_new < chi2:
                improved = True
                break
            lam *= 10
        if not improved:
            it -= 1
            stalled = True
            break
        theta, r, jac, chi2, lam = th_new, r_new, jac_new, chi2_new, max(lam / 10, 1e-9)
        history.append(chi2)
        log(f"LM {it:3d}  chi2{'+priors' if len(r) > len(values) else ''} {chi2:.6g}  lambda {lam:.1e}")
    left = predicted_decrease(jac, r, theta, lo, hi)
    resolved = (stalled and left <= RESOLUTION_CHI2) or at_resolution(left)
    converged = left <= tol or resolved
    if left <= tol:
        why = f"converged: a Gauss-Newton step would lower chi2 by {left:.2g} (tolerance {tol:g}) after {it} Levenberg-Marquardt iterations"
    elif resolved:
        moved = (
            "no step lowers chi2 any more"
            if stalled
            else f"the last {STALL_ITERATIONS} iterations lowered chi2 by {history[-STALL_ITERATIONS - 1] - history[-1]:.2g} in all"
        )
        why = (
            f"converged to the model's resolution after {it} Levenberg-Marquardt iterations: {moved}, and a Gauss-Newton step predicts "
            f"{left:.2g} (at most {RESOLUTION_CHI2:g}: every parameter within about {math.sqrt(left):.2g} of its sigma of the linearised optimum); "
            "the metrics' slopes change where lock-up crosses a time step"
        )
    elif stalled:
        why = (
            f"not converged: no step lowers chi2 any more, though a Gauss-Newton step predicts {left:.3g} "
            "(a kink of a peak metric or a time-step effect); more Adam steps or a finer step may help"
        )
    else:
        why = (
            f"not converged: {iterations} Levenberg-Marquardt iterations run and a Gauss-Newton step would still lower chi2 by {left:.3g}; "
            "raise --lm (a peak metric among the targets, kinked where the peak crosses a time step, can keep a fit from converging)"
        )
    return theta, r, jac, history, it, converged, why


def fit_targets(
    targets,
    free,
    base=None,
    config: SimConfig | None = None,
    *,
    steps: int = 60,
    lr: float = 0.05,
    lm_iterations: int = 30,
    out=None,
    restart: bool = False,
    checkpoint_every: int = 10,
    patience: int = 30,
    log=print,
    compiled=None,
) -> TargetFit:
    """Fit the ``free`` parameters (:class:`~clutchjax.studies.targets.Free`) of ``base`` (default:
    the default set) to the measured ``targets`` (:class:`~clutchjax.studies.targets.Targets`) by
    weighted least squares in σ units, χ² = Σ ((model − value)/σ)² (+ the priors' terms):
    ``steps`` Adam steps (optax, learning rate ``lr``, gradients clipped to norm 1) in the
    box-unconstrained variables (value = lower + (upper − lower)·sigmoid(u)), then up to
    ``lm_iterations`` Levenberg–Marquardt iterations, then the Laplace posterior at the optimum
    (:func:`clutchjax.studies.posterior.laplace`).

    ``config`` (default: a 101 × 61 grid; driveline-only cases skip the thermal field) is
    shared by every case. With ``out``, the Adam phase is checkpointed there every
    ``checkpoint_every`` steps and a rerun with the same inputs resumes (``restart``: start
    afresh). ``compiled``: the ``(chi2_and_grad, jacobian)`` pair of :func:`compile_fit`, to
    reuse across fits of the same targets and free parameters with new values (synthetic draws).
    """

    base = base or default_params()
    config = config or FIT_CONFIG
    free = tuple(free)
    check_free(targets, free)
    values = jnp.asarray([m.value for m in targets.measured])
    sigmas = jnp.asarray([m.sigma for m in targets.measured])
    compiled = compiled or compile_fit(base, free, targets, config, log)
    chi2_grad, jac_fn = compiled
    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(lr))
    theta0 = np.array([float(get_param(base, f.path)) for f in free])
    u = _u_of(theta0, free)
    fit = AdamFit(u, opt.init(u), u)
    ckpt, since_best = _targets_checkpoint(fit, out, restart, log, free, lr, base, config, targets, values, sigmas)

    def step(u):
        loss, grad = chi2_grad(u, values, sigmas)
        loss = float(loss)
        if not math.isfinite(loss):
            raise ParameterError(f"chi2 became {loss} at step {fit.step}; check the targets, the bounds and the time step")
        return loss, grad, ""

    save = None if ckpt is None else (lambda since_best: ckpt.save(fit.state, **fit.arrays(), since_best=np.asarray(since_best)))
    name = "chi2+priors" if any(f.prior_mean is not None for f in free) else "chi2"  # what the loss is, as the log says
    adam_steps(fit, step, opt, steps, checkpoint_every, patience, save, log, name=name, spec=".6g", since_best=since_best)
    theta = np.asarray(_theta(fit.best_u, free))
    theta, r, jac, lm_history, lm_run, converged, why = levenberg_marquardt(
        theta, values, sigmas, free, jac_fn, lm_iterations, log, replans=lambda: getattr(compiled, "replans", 0)
    )
    log(f"Levenberg-Marquardt: {why}")
    n_data = len(targets.measured)
    analysis = laplace(jac, r, theta, free, n_data)
    fitted = with_free(base, free, [float(t) for t in theta])
    rows = _target_rows(targets, values, sigmas, r)
    summary = {k: analysis[k] for k in ("chi2", "dof", "condition_number", "identifiable", "singular_values")} | {
        "targets": targets.source,
        "n_targets": n_data,
    }
    posterior = Posterior(free, theta, analysis["cov"], fitted, summary)
    return TargetFit(fitted, posterior, analysis, rows, fit.history + lm_history, fit.step, lm_run, targets, free, converged, why)


def _profile_identity(profile):
    """What identifies a profile pytree in a checkpoint: its type and tree structure (the
    family and any static fields) with its numbers."""
    return {
        "type": f"{type(profile).__module__}.{type(profile).__qualname__}",
        "structure": str(jax.tree_util.tree_structure(profile)),
        "leaves": [np.asarray(x) for x in jax.tree_util.tree_leaves(profile)],
    }


def targets_identity(free, lr, base, config, targets, values, sigmas) -> str:
    """The identity of a targets fit: every input but the step count and the patience."""
    return run_identity(
        kind="targets",
        free=[dataclasses.asdict(f) for f in free],
        lr=lr,
        base=base,
        config=config,
        values=np.asarray(values),
        sigmas=np.asarray(sigmas),
        # the profile whole (its family as well as its numbers: a linear and a quartic law
        # of the same one number are different runs), and what each target measures
        cases=[(c.label, c.source, c.speed_rpm, c.overrides, _profile_identity(c.profile)) for c in targets.cases],
        metrics=[(m.case, m.metric) for m in targets.measured],
    )


def _targets_checkpoint(fit, out, restart, log, free, lr, base, config, targets, values, sigmas):
    """The checkpoint of a targets fit in ``out`` (None without ``out``), with ``fit``
    restored from it when it holds this run; returns ``(checkpoint, steps since the best)``.
    Its identity holds every input but the step count and the patience."""
    if out is None:
        return None, 0
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    ident = targets_identity(free, lr, base, config, targets, values, sigmas)
    ckpt = Checkpoint(
        out / CHECKPOINT_FILE, TARGETS_CHECKPOINT_KIND, ident, foreign="belongs to another calibration (other targets, free parameters, settings)"
    )
    data = resume_fit(fit, ckpt, restart, log, "chi2", ".6g")
    return ckpt, 0 if data is None else int(data["since_best"])


def _target_rows(targets, values, sigmas, r) -> list[dict]:
    """One row per measured target: its value, σ, the model's value and the normalised residual."""
    n_data = len(targets.measured)
    model = np.asarray(values) + np.asarray(r[:n_data]) * np.asarray(sigmas)
    names = targets.names()
    return [
        {
            "target": names[i],
            "case": targets.cases[m.case].label,
            "metric": m.metric,
            "unit": m.unit,
            "value": m.value,
            "model": float(model[i]),
            "sigma": m.sigma,
            "normalised_residual": float(r[i]),
            "note": m.note,
        }
        for i, m in enumerate(targets.measured)
    ]


def check_cases(base, targets, config) -> None:
    """Every case of ``targets`` (``base`` with its speed and overrides) runs at the step of
    ``config``: a :class:`ParameterError` naming the case otherwise (before any compilation)."""

    for case in targets.cases:
        try:
            check_step(case_params(base, case), config)
        except ParameterError as e:
            raise ParameterError(f"{targets.source}: case {case.label!r} cannot run at this step: {e}") from None


class CompiledFit:
    """The compiled χ² gradient and residual Jacobian of a fit (see :func:`compile_fit`).

    Each call first checks that the thermal plan is still stable at the parameters it is
    asked about: a fit that raises the conductivity (or thins the disc) would otherwise take
    an explicit step past the stability limit of Eq. 18 and return nonsense. When it is not,
    the plan is rebuilt at those parameters and the functions recompiled (said in ``log``).
    Unpacks as the pair ``(chi2_and_grad, jacobian)``."""

    def __init__(self, base, free, targets, config, log=None):
        self.base, self.free, self.targets, self.config, self.log = base, tuple(free), targets, config, log
        self.replans = 0
        check_cases(base, targets, config)
        self._build(case_plans(base, targets, config))

    def _build(self, plans):
        free = self.free
        self.plans = plans
        res = make_residuals(self.base, free, self.targets, self.config, plans, remat=True)
        res_fwd = make_residuals(self.base, free, self.targets, self.config, plans, remat=False)

        def chi2(u, values, sigmas):
            r = res(_theta(u, free), values, sigmas)
            return jnp.sum(r**2)

        # Forward mode (one tangent per free parameter) where it can run; the thermal
        # metrics read the field through a custom_vjp (metrics.faces_and_lines), which has no
        # forward mode, so a fit with a thermal case takes the Jacobian by reverse mode (one
        # cotangent per residual, rematerialised).
        thermal = any(p is not None for p in plans)
        jacobian_of, fn = (jax.jacrev, res) if thermal else (jax.jacfwd, res_fwd)

        def jac(theta, values, sigmas):
            j, r = jacobian_of(lambda t: (lambda rr: (rr, rr))(fn(t, values, sigmas)), has_aux=True)(theta)
            return r, j

        self._chi2_grad, self._jac = jax.jit(jax.value_and_grad(chi2)), jax.jit(jac)

    def ensure_stable(self, theta) -> bool:
        """Rebuild the plans when one is unstable at ``theta`` (SI values of the free
        parameters); True when it did."""
        import warnings

        params = with_free(self.base, self.free, [float(t) for t in np.asarray(theta)])
        # The driveline step, chosen for the starting set, must still resolve the shaft
        # periods where the fit goes (a stiffer shaft, a lighter disc): refused, not run.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StepWarning)
            for case in self.targets.cases:
                try:
                    check_step(case_params(params, case), self.config)
                except ParameterError as e:
                    moved = ", ".join(f"{f.path} = {float(t):.6g}" for f, t in zip(self.free, np.asarray(theta)))
                    raise ParameterError(
                        f"the fit reached {moved}, where case {case.label!r} cannot run at this step ({e}); give a smaller time step (dt_s) or tighter bounds"
                    ) from None
        if all(p is None for p in self.plans):
            return False
        for case, plan in zip(self.targets.cases, self.plans):
            if plan is not None and plan.dt_s > stable_step_s(case_params(params, case), self.config.n_radial, self.config.n_axial):
                break
        else:
            return False
        old = [p.dt_s for p in self.plans if p is not None]
        self.plans = case_plans(params, self.targets, self.config)
        self.replans += 1
        if self.log:
            new = [p.dt_s for p in self.plans if p is not None]
            self.log(f"the thermal step {min(old):.3g} s is unstable at these parameters: re-planned to {min(new):.3g} s and recompiling")
        self._build(self.plans)
        return True

    def chi2_and_grad(self, u, values, sigmas):
        self.ensure_stable(_theta(u, self.free))
        return self._chi2_grad(u, values, sigmas)

    def jacobian(self, theta, values, sigmas):
        self.ensure_stable(theta)
        return self._jac(theta, values, sigmas)

    def __iter__(self):
        return iter((self.chi2_and_grad, self.jacobian))

    def __getitem__(self, i):
        return (self.chi2_and_grad, self.jacobian)[i]


def compile_fit(base, free, targets, config=None, log=None) -> CompiledFit:
    """The jit-compiled functions of a fit of ``free`` to ``targets``' cases, unpacking as
    ``(chi2_and_grad(u, values, sigmas), jacobian(theta, values, sigmas) -> (r, J))``: the
    first by reverse mode (with rematerialisation) in the unconstrained variables, the second
    in the physical ones by forward mode (by reverse mode when a case solves the thermal field). New measured values and σ reuse them. The thermal
    plans follow the parameters (:class:`CompiledFit`)."""
    return CompiledFit(base, free, targets, config or FIT_CONFIG, log)
