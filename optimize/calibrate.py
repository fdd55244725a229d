"""Calibrate the unknown parameters to the numbers the paper reports, by gradient descent
through the coupled model (optax).

    python -m optimize.calibrate [--out DIR] [--steps N] [--restart]
    clutchjax calibrate [...]            # the same

The paper's Table 1 is lost; the parameters it does state (fan inertia, load curve, input
speed, power, P_max, the pressure strategies) stay fixed. The free parameters below are
bounded by a sigmoid transform to physically plausible ranges (the friction material's
published ranges for its properties). The loss is the weighted sum of squared relative
residuals of the targets in :data:`clutchjax.paper.TARGETS` (weight 0: shown, not fitted),
over the sigmoid case and the four strategies at 6000 r/min, on a reduced thermal grid
(101 × 61, checked against the default grid in the report).

Outputs in DIR (default ``optimize/results/calibration``), each written atomically:
``checkpoint.npz`` every few steps (a rerun resumes from it), ``calibrated.toml`` (the fitted
parameter set, commented), ``report.json`` and ``report.md`` (every target's residual on the
fit grid and on the default grid).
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

# (subsystem, field, lower bound, upper bound, why these bounds)
FREE = (
    ("clutch", "mu_static", 0.15, 0.60, "dry copper-based sintered material on steel: 0.2–0.5"),
    ("clutch", "mu_coulomb", 0.15, 0.60, "dry copper-based sintered material on steel: 0.2–0.5"),
    ("clutch", "stribeck_speed_rad_s", 5.0, 600.0, "Stribeck velocity; within the slip range of the engagement"),
    ("clutch", "stribeck_exponent", 1.0, 3.0, "Stribeck exponent; 1–2 in the literature"),
    ("clutch", "inertia_driven_kg_m2", 0.02, 0.30, "driven discs and hub of a 0.1 m clutch pack"),
    ("clutch", "radius_inner_m", 0.03, 0.085, "inner friction radius, below r2 = 0.1 m"),
    ("shafts", "output_stiffness_N_m_rad", 1.0e4, 2.0e5, "hollow steel shaft, 0.5–2 m"),
    ("fan", "damping_N_m_s", 1e-4, 0.05, "bearing and seal drag of the fan rotor"),
    ("thermal", "thickness_m", 3e-3, 4e-2, "friction disc thickness"),
    ("thermal", "density_kg_m3", 5000.0, 7500.0, "copper-based sintered friction material, porous to dense"),
    ("thermal", "specific_heat_J_kg_K", 380.0, 550.0, "copper-based sintered friction material"),
    ("thermal", "conductivity_W_m_K", 15.0, 60.0, "copper-based sintered friction material"),
    ("thermal", "heat_partition", 0.3, 1.0, "share of the interface heat entering the disc"),
)

# The fit grid keeps the paper's 61 axial nodes: the uniformity coefficient (Eq. 19) is a
# plain standard deviation over the nodes of a line, so it depends on their number (first
# order); on 101 × 16 it reads 9 % above the default grid. 101 radial nodes cost little.
FIT_CONFIG = cj.SimConfig(n_radial=101, n_axial=61, snapshot_times_s=())
DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "calibration"
# The fit starts from our engineering estimates (not from the fitted defaults), so that
# rerunning it reproduces the committed result.
START = Path(__file__).resolve().parent / "calibration_start.toml"
CHECKPOINT_KIND = "calibrate-checkpoint"
_SOURCE = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()  # a checkpoint belongs to this calibration's code


def _logit(x):
    return math.log(x / (1 - x))


def to_unconstrained(params):
    u = []
    for sub, field, lo, hi, _ in FREE:
        v = float(getattr(getattr(params, sub), field))
        frac = min(max((v - lo) / (hi - lo), 1e-3), 1 - 1e-3)
        u.append(_logit(frac))
    return jnp.asarray(u)


def to_params(u, base):
    """Parameters from the unconstrained vector: each value lo + (hi − lo)·sigmoid(u)."""
    values = {}
    for i, (sub, field, lo, hi, _) in enumerate(FREE):
        values.setdefault(sub, {})[field] = lo + (hi - lo) * jax.nn.sigmoid(u[i])
    return dataclasses.replace(base, **{sub: dataclasses.replace(getattr(base, sub), **kw) for sub, kw in values.items()})


def simulate_cases(params, config, plan, remat=False, cases=None):
    return {case: cj.rollout(params, cj.strategy(case), config, plan, remat) for case in (cases or cj.paper.CASES)}


def residuals(params, results):
    """Relative residuals (ours − paper)/|paper| of every target of the cases in
    ``results``, in TARGETS order."""
    return jnp.stack([(t.measure(params, results[t.case]) - t.paper) / abs(t.paper) for t in cj.paper.TARGETS if t.case in results])


def _check_cases(cases):
    if cases is None:
        return None
    cases = tuple(cases)
    bad = [c for c in cases if c not in cj.paper.CASES]
    if not cases or bad or len(set(cases)) != len(cases):
        raise cj.ParameterError(f"cases = {cases!r} must be distinct names among {', '.join(cj.paper.CASES)}")
    return tuple(c for c in cj.paper.CASES if c in cases)  # the targets' order


def make_loss(base, config, plan, cases=None):
    """The loss over the paper's targets of ``cases`` (default: all four strategies)."""
    cases = _check_cases(cases)
    targets = [t for t in cj.paper.TARGETS if cases is None or t.case in cases]
    weights = np.array([t.weight for t in targets])

    def loss(u):
        params = to_params(u, base)
        res = residuals(params, simulate_cases(params, config, plan, remat=True, cases=cases))
        return jnp.sum(weights * res**2) / np.sum(weights), res

    return jax.jit(jax.value_and_grad(loss, has_aux=True)), targets, weights


def _fingerprint(base, lr, config):
    # The step count is not part of it: a finished run can be extended with more steps.
    return json.dumps(
        {
            "free": FREE,
            "lr": lr,
            "base": cj.params_to_dict(base),
            "grid": [config.n_radial, config.n_axial],
            "targets": [(t.case, t.key, t.weight) for t in cj.paper.TARGETS],
        },
        sort_keys=True,
    )


def calibrate(
    out: Path = DEFAULT_OUT,
    steps: int = 300,
    lr: float = 0.05,
    checkpoint_every: int = 10,
    restart: bool = False,
    base: cj.Params | None = None,
    patience: int = 40,
    log=print,
    config: cj.SimConfig = FIT_CONFIG,
    write_report: bool = True,
    cases=None,
) -> dict:
    """Run (or resume) the calibration; returns the report dict (or, with
    ``write_report=False``, ``{"u": best unconstrained vector, "loss": best loss, "steps": n}``).
    ``cases`` fits the targets of those paper cases only (default: all; a report needs all)."""
    base = base or cj.load_params(START)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cj.remove_stale_temporaries(out)
    plan = cj.thermal_plan(base, config)
    if write_report and cases is not None:
        raise cj.ParameterError("a calibration report compares every paper case: cases must be None with write_report=True")
    cases = _check_cases(cases)
    value_and_grad, targets, weights = make_loss(base, config, plan, cases)
    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(lr))
    fingerprint = _fingerprint(base, lr, config)
    ckpt = out / "checkpoint.npz"
    u = to_unconstrained(base)
    state = opt.init(u)
    step, history, best_u, best_loss = 0, [], u, math.inf
    # the whole configuration, not only its grid, and the cases fitted
    ident = cj.record_identity(fingerprint=fingerprint, config=config, cases=cases, source=_SOURCE, optax=optax.__version__)
    found = checkpoint.load(ckpt, CHECKPOINT_KIND, ident, state, {"u": u}, log, "belongs to another configuration") if ckpt.exists() and not restart else None
    if found is not None:
        state, data = found
        u, best_u = jnp.asarray(data["u"]), jnp.asarray(data["best_u"])
        step, best_loss, history = int(data["step"]), float(data["best_loss"]), [float(x) for x in data["history"]]
        log(f"resuming from {ckpt} at step {step} (best loss {best_loss:.4g})")

    def save_checkpoint():
        checkpoint.save(
            ckpt,
            CHECKPOINT_KIND,
            ident,
            state,
            u=np.asarray(u),
            best_u=np.asarray(best_u),
            step=np.asarray(step),
            best_loss=np.asarray(best_loss),
            history=np.asarray(history, dtype=float),
        )

    t0 = time.perf_counter()
    since_best = 0
    while step < steps:
        (loss, res), grad = value_and_grad(u)
        loss = float(loss)
        if not math.isfinite(loss):
            raise cj.ParameterError(f"the calibration loss became {loss} at step {step}; check the parameters and the time step")
        history.append(loss)
        if loss < best_loss * (1 - 1e-4):
            best_loss, best_u, since_best = loss, u, 0
        else:
            since_best += 1
        updates, state = opt.update(grad, state, u)
        u = optax.apply_updates(u, updates)
        step += 1
        worst = int(np.argmax(np.abs(np.asarray(res)) * (weights > 0)))
        t = targets[worst]
        log(
            f"step {step:4d}/{steps}  loss {loss:.5f}  best {best_loss:.5f}  worst fitted: {t.case} {t.key} "
            f"{float(res[worst]) * 100:+.1f} %  ({time.perf_counter() - t0:.0f} s)"
        )
        if step % checkpoint_every == 0 or step == steps:
            save_checkpoint()
        if since_best >= patience:
            log(f"no improvement in {patience} steps: stopping early")
            save_checkpoint()
            break
    if not write_report:
        return {"u": np.asarray(best_u), "last_u": np.asarray(u), "loss": best_loss, "steps": step}
    fitted = to_params(best_u, base)
    fitted = jax.tree_util.tree_map(lambda x: float(x) if isinstance(x, jax.Array) and x.ndim == 0 else x, fitted)
    report = build_report(fitted, best_loss, step, history, config)
    cj.save_params(fitted, out / "calibrated.toml")
    cj.atomic_write_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    cj.atomic_write_text(out / "report.md", report_markdown(report))
    log(f"wrote {out / 'calibrated.toml'}, {out / 'report.md'}")
    return report


def evaluate(params, config=None):
    """Every target on ``config`` (default: the default grid), as a list of rows."""
    config = config or cj.SimConfig(snapshot_times_s=())
    plan = cj.thermal_plan(params, config)
    results = simulate_cases(params, config, plan)
    measured = cj.paper.measure(params, results)
    rows = []
    for t in cj.paper.TARGETS:
        ours = float(measured[(t.case, t.key)])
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
    errs = np.array([abs(r["error_pct"]) for r in rows if r["weight"] > 0 or not fitted_only])
    return {"median_abs_error_pct": float(np.median(errs)), "worst_abs_error_pct": float(np.max(errs)), "n": int(errs.size)}


def build_report(params, loss, steps, history, fit_config=FIT_CONFIG):
    fit_rows = evaluate(params, fit_config)
    # the default grid, at the fit's driveline step
    rows = evaluate(params, cj.with_step(cj.SimConfig(snapshot_times_s=()), fit_config.dt_s))
    free = [
        {"parameter": f"{sub}.{field}", "value": float(getattr(getattr(params, sub), field)), "lower": lo, "upper": hi, "bounds": why}
        for sub, field, lo, hi, why in FREE
    ]
    return {
        "loss": loss,
        "steps": steps,
        "loss_history": history,
        "free_parameters": free,
        "fit_grid": [fit_config.n_radial, fit_config.n_axial],
        "dt_s": fit_config.dt_s,
        "targets_fit_grid": fit_rows,
        "targets": rows,
        "summary_all": summary(rows),
        "summary_fitted": summary(rows, fitted_only=True),
    }


def report_markdown(report) -> str:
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


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def main(argv=None) -> int:
    jax.config.update("jax_enable_x64", True)
    parser = _Parser(prog="clutchjax calibrate", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (checkpoint, fitted parameters, report)")
    parser.add_argument("--steps", type=int, default=150, help="optimiser steps (default 150)")
    parser.add_argument("--lr", type=float, default=0.05, help="adam learning rate in the unconstrained space")
    parser.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    parser.add_argument("--params", type=Path, help=f"starting parameter file (default: {START.relative_to(START.parent.parent)})")
    parser.add_argument(
        "--dt", type=float, default=None, help="driveline time step [s], at most 5e-4 (default 1e-4, or smaller where the parameter set needs it)"
    )
    args = parser.parse_args(argv)
    try:
        if args.steps < 1:
            raise cj.ParameterError(f"--steps = {args.steps} must be at least 1")
        if not (0 < args.lr < 10):
            raise cj.ParameterError(f"--lr = {args.lr:g} must be in (0, 10)")
        if args.out.exists() and not args.out.is_dir():
            raise cj.ParameterError(f"--out {str(args.out)!r} exists and is not a folder")
        base = cj.load_params(args.params) if args.params else cj.load_params(START)
        log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
        dt, note = cj.choose_step(base, args.dt)
        if note:
            log(f"clutchjax calibrate: note: {note}")
        config = cj.with_step(FIT_CONFIG, dt)
        report = calibrate(args.out, args.steps, args.lr, restart=args.restart, base=base, log=log, config=config)
    except (cj.ParameterError, OSError) as e:
        print(f"clutchjax calibrate: error: {e}".replace("\n", " "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("clutchjax calibrate: interrupted (rerun the same command to resume from the last checkpoint)", file=sys.stderr)
        return 130
    s = report["summary_all"]
    print(f"calibrated: median |error| {s['median_abs_error_pct']:.1f} %, worst {s['worst_abs_error_pct']:.1f} % over {s['n']} numbers")
    return 0


if __name__ == "__main__":
    sys.exit(main())
