"""What limits the closed loop: the robust slip-PI design on held-out clutches with one limit
of the loop varied at a time, everything else as designed.

    python -m optimize.control_limits [--controllers DIR] [--samples 64] [--seed 0] [--out DIR]

reads ``controller_closed_loop_robust.json`` (the design studied) and
``controller_open_loop_nominal.json`` (the reference) from ``--controllers`` (default
``optimize/results/control``, written by ``clutchjax optimize --controller slip-pi --robust``)
and runs them on ``--samples`` held-out clutches (the "test" stream of ``--seed`` of
:func:`clutchjax.default_uncertainty`, the stream the Monte Carlo of the design uses), driveline
only (``SimConfig(thermal=False, t_end_s=3.0, save_dt_s=1e-2)``: without the field the μ(T)
fade is off: the samples differ in friction, fan load and inertia, and their initial disc
temperature, which acts through the field, does not matter). One limit is varied at a time:

- the actuator's time constant τ_a ∈ {0, 0.01, 0.03, 0.06, 0.1} s,
- the actuator's rate limit ∈ {∞, 3e7, 1e7, 3e6, 1e6} Pa/s,
- the slip sensor's time constant (``SimConfig.jerk_filter_s``) ∈ {0.5, 1, 5, 20} ms; the
  jerk metric is read through the same sensor, so peak jerk is not comparable along this row,
- P_max ∈ {0.8, 0.9, 1.0, 1.2} × the default ``clutch.pressure_max_Pa`` (the command's clamp
  and the scale of the feedforward profile),

the design's own value in each list (the controller file's actuator, the default sensor and
P_max), and the open-loop nominal design at the design values for reference. Per variant:
the lock-up time's spread p95 − p5 and mean (∞ when a clutch does not lock), the mean
friction work W_f, the p95 peak jerk and the mean over clutches of the fraction of the slip
phase (saved points with slip > 1 rad/s) in which the plate pressure is at P_max
(≥ 0.999·P_max). Each variant is one ``jax.vmap`` over the batch; variants that share a
configuration share one compilation (the controller and the parameters are arguments).

Outputs in ``--out`` (default ``optimize/results/control_limits``), written atomically:
``limits.json`` (the controller files with the SHA-256 of their contents, the settings, the
numbers per variant) and ``limits.md`` (one table per limit and conclusions computed from the
numbers), which is also printed.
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

import clutchjax as cj

__all__ = ["DEFAULT_CONTROLLERS", "DEFAULT_OUT", "CLOSED_LOOP_FILE", "OPEN_LOOP_FILE", "limits_study", "limits_markdown", "main"]

HERE = Path(__file__).resolve().parent
DEFAULT_CONTROLLERS = HERE / "results" / "control"
DEFAULT_OUT = HERE / "results" / "control_limits"
CLOSED_LOOP_FILE = "controller_closed_loop_robust.json"
OPEN_LOOP_FILE = "controller_open_loop_nominal.json"
FORMAT = "clutchjax-control-limits/1"

CONFIG = cj.SimConfig(thermal=False, t_end_s=3.0, save_dt_s=1e-2, snapshot_times_s=())
TIME_CONSTANTS_S = (0.0, 0.01, 0.03, 0.06, 0.1)
RATE_LIMITS_PA_S = (math.inf, 3e7, 1e7, 3e6, 1e6)
SENSOR_TIME_CONSTANTS_S = (0.5e-3, 1e-3, 5e-3, 2e-2)
PRESSURE_FACTORS = (0.8, 0.9, 1.0, 1.2)
SATURATION_FRACTION = 0.999  # the plate pressure counts as at P_max from 0.999·P_max
SLIP_THRESHOLD_RAD_S = 1.0  # the slip phase: saved points with slip above this

# limit -> (heading, column label, how a value prints, name in a sentence)
LIMITS = {
    "actuator_time_constant_s": ("Actuator time constant τ_a", "τ_a", lambda v: f"{v:g} s", "the actuator time constant"),
    "actuator_rate_limit_Pa_s": ("Actuator rate limit", "rate limit", lambda v: "∞" if math.isinf(v) else f"{v:.0e} Pa/s", "the actuator rate limit"),
    "sensor_time_constant_s": ("Slip sensor time constant (config.jerk_filter_s)", "sensor τ", lambda v: f"{1e3 * v:g} ms", "the slip sensor time constant"),
    "pressure_max_factor": ("P_max", "P_max", lambda v: f"{v:g}·P_max", "P_max"),
}
METRICS = ("lockup_spread_s", "lockup_mean_s", "friction_work_mean_J", "peak_jerk_p95_rad_s3", "saturated_fraction_mean", "locked_fraction")


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def in_axes(batched, paths):
    """``vmap``'s ``in_axes`` for a batch from :func:`clutchjax.sample_params`: axis 0 on the
    uncertain ``paths`` ("subsystem.field"), every other leaf shared."""

    def axis(key_path, _):
        name = ".".join(str(getattr(k, "name", k)) for k in key_path)
        return 0 if name in paths else None

    return jax.tree_util.tree_map_with_path(axis, batched)


def _per_clutch(result, params):
    """The per-clutch numbers of one run (traced)."""
    m, h = result.metrics, result.history
    slip = h.speed_driving_rad_s - h.speed_driven_rad_s
    slipping = slip > SLIP_THRESHOLD_RAD_S
    at_max = h.pressure_Pa >= SATURATION_FRACTION * params.clutch.pressure_max_Pa
    n_slip = jnp.sum(slipping)
    return {
        "engagement_time_s": jnp.where(m.locked, m.engagement_time_s, jnp.inf),
        "friction_work_J": m.friction_work_J,
        "peak_jerk_rad_s3": m.peak_jerk_rad_s3,
        "saturated_fraction": jnp.where(n_slip > 0, jnp.sum(slipping & at_max) / jnp.maximum(n_slip, 1), 0.0),
    }


def _runner(params, config, axes):
    """``run(controller, batched) -> dict of (n,) arrays``, jitted once per configuration (the
    controller and the parameters are arguments: a new value of either reuses the program)."""
    sim = cj.Simulation(params, config)
    return jax.jit(jax.vmap(lambda c, q: _per_clutch(sim(c, q), q), in_axes=(None, axes)))


def _quantile(t, q):
    """The q-quantile of lock-up times with ∞ for clutches that never lock."""
    big = 1e300
    v = float(np.quantile(np.where(np.isfinite(t), t, big), q))
    return math.inf if v > 1e299 else v


def summarise(rows: dict) -> dict:
    """The reported numbers of one variant from its per-clutch arrays."""
    t = np.asarray(rows["engagement_time_s"], float)
    p5, p95 = _quantile(t, 0.05), _quantile(t, 0.95)
    return {
        "lockup_spread_s": p95 - p5 if math.isfinite(p95) else math.inf,
        "lockup_p5_s": p5,
        "lockup_p95_s": p95,
        "lockup_mean_s": float(np.mean(t)) if np.all(np.isfinite(t)) else math.inf,
        "locked_fraction": float(np.mean(np.isfinite(t))),
        "friction_work_mean_J": float(np.mean(rows["friction_work_J"])),
        "peak_jerk_p95_rad_s3": float(np.quantile(np.asarray(rows["peak_jerk_rad_s3"], float), 0.95)),
        "saturated_fraction_mean": float(np.mean(rows["saturated_fraction"])),
    }


def _with_design(values, design, descending=False):
    """``values`` with the design's own value in it (added, in order, when the list lacks it)."""
    values = list(values)
    if design not in values:
        values = sorted([*values, design], reverse=descending)
    return values


def limits_study(controllers_dir, samples=64, seed=0, log=print) -> dict:
    """Run every variant (module docstring); returns the limits.json dictionary."""
    controllers_dir = Path(controllers_dir)
    files = {"closed_loop_robust": controllers_dir / CLOSED_LOOP_FILE, "open_loop_nominal": controllers_dir / OPEN_LOOP_FILE}
    closed = cj.load_controller(files["closed_loop_robust"])
    opened = cj.load_controller(files["open_loop_nominal"])
    if not isinstance(closed, cj.SlipPI):
        raise cj.ParameterError(f"{files['closed_loop_robust']}: expected a slip-pi controller, got {closed.name}")
    params = cj.default_params()
    unc = cj.default_uncertainty()
    batched, _ = cj.sample_params(unc, params, samples, seed, "test")
    nominal = cj.set_param(params, "thermal.coupling", cj.get_param(batched, "thermal.coupling"))
    for i in range(samples):
        cj.check_step(cj.sample_member(batched, i), CONFIG)
    axes = in_axes(batched, unc.paths)
    p_max = float(params.clutch.pressure_max_Pa)
    design = {
        "actuator_time_constant_s": float(closed.actuator.time_constant_s),
        "actuator_rate_limit_Pa_s": float(closed.actuator.rate_limit_Pa_s),
        "sensor_time_constant_s": float(CONFIG.jerk_filter_s),
        "pressure_max_factor": 1.0,
    }
    runners = {}

    def run(controller, config=CONFIG, q=batched):
        if config not in runners:
            runners[config] = _runner(nominal, config, axes)
        t0 = time.perf_counter()
        rows = jax.tree_util.tree_map(np.asarray, runners[config](controller, q))
        return summarise(rows), time.perf_counter() - t0

    variants = {name: [] for name in LIMITS}
    t_all = time.perf_counter()
    base, dt = run(closed)
    log(f"closed loop as designed: {dt:.1f} s (with compilation)")
    ref, dt = run(opened)
    log(f"open-loop nominal as designed: {dt:.1f} s (with compilation)")

    def record(limit, value, numbers, dt):
        is_design = value == design[limit]
        variants[limit].append({"value": value, "label": LIMITS[limit][2](value), "design": bool(is_design), **numbers})
        took = "the design's run" if is_design else f"{dt:.1f} s"
        log(f"{limit} = {LIMITS[limit][2](value)}: lock-up spread {numbers['lockup_spread_s']:.4g} s ({took})")

    act = closed.actuator
    for limit, values, make in (
        ("actuator_time_constant_s", TIME_CONSTANTS_S, lambda v: cj.Actuator(v, act.rate_limit_Pa_s)),
        ("actuator_rate_limit_Pa_s", RATE_LIMITS_PA_S, lambda v: cj.Actuator(act.time_constant_s, v)),
    ):
        for v in _with_design(values, design[limit], descending=limit == "actuator_rate_limit_Pa_s"):
            if v == design[limit]:
                record(limit, v, base, 0.0)
            else:
                record(limit, v, *run(dataclasses.replace(closed, actuator=make(float(v)))))
    for v in _with_design(SENSOR_TIME_CONSTANTS_S, design["sensor_time_constant_s"]):
        if v == design["sensor_time_constant_s"]:
            record("sensor_time_constant_s", v, base, 0.0)
        else:
            record("sensor_time_constant_s", v, *run(closed, dataclasses.replace(CONFIG, jerk_filter_s=float(v))))
    for f in PRESSURE_FACTORS:
        if f == 1.0:
            record("pressure_max_factor", f, base, 0.0)
            continue
        q = cj.set_param(batched, "clutch.pressure_max_Pa", f * p_max)
        cj.validate(q)
        record("pressure_max_factor", f, *run(closed, q=q))
    log(f"all variants: {time.perf_counter() - t_all:.0f} s")
    return {
        "format": FORMAT,
        "controllers": {name: {"file": str(path), "name": path.name, "sha256": sha256(path)} for name, path in files.items()},
        "settings": {
            "samples": samples,
            "seed": seed,
            "stream": "test",
            "uncertainty": unc.describe(params),
            "config": {"thermal": CONFIG.thermal, "t_end_s": CONFIG.t_end_s, "save_dt_s": CONFIG.save_dt_s, "dt_s": CONFIG.dt_s},
            "fade": "off: driveline only (thermal=False), so the μ(T) fade of the uncertainty (thermal.coupling two-way) does not act",
            "pressure_max_Pa_default": p_max,
            "saturation": (
                f"plate pressure >= {SATURATION_FRACTION}·P_max while slip > {SLIP_THRESHOLD_RAD_S:g} rad/s (saved points every {CONFIG.save_dt_s:g} s)"
            ),
            "design": design,
            "pressure_max_note": (
                "P_max is set on every clutch (clutch.pressure_max_Pa): it is the command's clamp and also scales the feedforward profile, "
                "whose coefficients are fractions of P_max"
            ),
            "sensor_note": "the peak jerk is read through the same speed sensor as the slip, so it is not comparable across sensor time constants",
        },
        "open_loop_nominal": ref,
        "closed_loop_design": base,
        "variants": variants,
    }


def _fmt(v, spec):
    if v is None or (isinstance(v, float) and math.isinf(v)):
        return "∞"
    return format(v, spec)


def _row(label, n, extra=""):
    return (
        f"| {label}{extra} | {_fmt(1e3 * n['lockup_spread_s'], '.1f')} | {_fmt(n['lockup_mean_s'], '.4f')} | {n['friction_work_mean_J'] / 1e3:.3f} | "
        f"{n['peak_jerk_p95_rad_s3']:.4g} | {100 * n['saturated_fraction_mean']:.1f} | {100 * n['locked_fraction']:.0f} |"
    )


HEADER = "| lock-up spread p95−p5 [ms] | mean lock-up [s] | mean W_f [kJ] | p95 peak jerk [rad/s³] | slip phase at P_max [%] | locked [%] |"


def conclusions(result) -> list[str]:
    """3–5 sentences computed from the numbers."""
    base, ref, variants = result["closed_loop_design"], result["open_loop_nominal"], result["variants"]
    s0 = base["lockup_spread_s"]
    out = []
    if math.isfinite(s0) and math.isfinite(ref["lockup_spread_s"]) and ref["lockup_spread_s"] > 0:
        out.append(
            f"As designed the closed loop's lock-up spread is {1e3 * s0:.1f} ms against {1e3 * ref['lockup_spread_s']:.1f} ms for the open-loop nominal design "
            f"({s0 / ref['lockup_spread_s']:.2f}×), at {base['friction_work_mean_J'] / 1e3:.3f} vs {ref['friction_work_mean_J'] / 1e3:.3f} kJ mean W_f."
        )
    worst = {}
    for limit, rows in variants.items():
        others = [r for r in rows if not r["design"]]
        if not others:
            continue
        w = max(others, key=lambda r: r["lockup_spread_s"])
        worst[limit] = w
    if worst and math.isfinite(s0) and s0 > 0:
        ranked = sorted(worst.items(), key=lambda kv: kv[1]["lockup_spread_s"], reverse=True)
        limit, w = ranked[0]
        ws = w["lockup_spread_s"]
        change = "∞" if math.isinf(ws) else f"{ws / s0:.2f}×"
        out.append(
            f"The limit that widens the spread most over its tested range is {LIMITS[limit][3]}: at {LIMITS[limit][2](w['value'])} "
            f"the spread is {_fmt(1e3 * ws, '.1f')} ms ({change} the design's); the least is "
            f"{LIMITS[ranked[-1][0]][3]} (at most {_fmt(1e3 * ranked[-1][1]['lockup_spread_s'], '.1f')} ms)."
        )
    best = min((r for rows in variants.values() for r in rows if not r["design"]), key=lambda r: r["lockup_spread_s"], default=None)
    if best is not None and best["lockup_spread_s"] < s0:
        limit = next(k for k, rows in variants.items() if any(r is best for r in rows))
        out.append(
            f"Relaxing a limit helps most for {LIMITS[limit][3]}: at {LIMITS[limit][2](best['value'])} the spread falls to "
            f"{1e3 * best['lockup_spread_s']:.1f} ms from {1e3 * s0:.1f} ms."
        )
    pm = {r["value"]: r for r in variants["pressure_max_factor"]}
    lo, hi = pm[min(pm)], pm[max(pm)]
    out.append(
        f"The plate pressure sits at P_max for {100 * base['saturated_fraction_mean']:.1f} % of the slip phase as designed, "
        f"{100 * lo['saturated_fraction_mean']:.1f} % at {min(pm):g}·P_max and {100 * hi['saturated_fraction_mean']:.1f} % at {max(pm):g}·P_max "
        f"(mean lock-up {_fmt(lo['lockup_mean_s'], '.3f')} s and {_fmt(hi['lockup_mean_s'], '.3f')} s): "
        + (
            "the loop runs into the clamp, so the available pressure is a real limit."
            if max(base["saturated_fraction_mean"], lo["saturated_fraction_mean"]) > 0.05
            else "the clamp is rarely reached, so P_max is not what limits the loop here."
        )
    )
    out.append(
        "Driveline only (thermal=False): the μ(T) fade is off, so these numbers leave out the fade the design was trained with; "
        "peak jerk is read through the same sensor as the slip and is not comparable along the sensor row."
    )
    return out


def limits_markdown(result) -> str:
    st = result["settings"]
    names = ", ".join(f"`{c['name']}` (sha256 {c['sha256'][:12]}…)" for c in result["controllers"].values())
    lines = [
        "# What limits the closed loop",
        "",
        f"{names}; {st['samples']} held-out clutches (stream '{st['stream']}', seed {st['seed']}), driveline only "
        f"(thermal=False, {st['config']['t_end_s']:g} s): the μ(T) fade is off. One limit varied at a time, everything else as designed; "
        f"saturation = {st['saturation']}.",
        "",
        "| design | " + HEADER.lstrip("| "),
        "|---|---|---|---|---|---|---|",
        _row("open-loop nominal", result["open_loop_nominal"]),
        _row("closed-loop robust", result["closed_loop_design"]),
    ]
    for limit, rows in result["variants"].items():
        heading, label, show, _ = LIMITS[limit]
        lines += ["", f"## {heading}", ""]
        if limit == "sensor_time_constant_s":
            lines += [f"{st['sensor_note'].capitalize()}.", ""]
        if limit == "pressure_max_factor":
            lines += [f"{st['pressure_max_note']}.", ""]
        lines += [f"| {label} | " + HEADER.lstrip("| "), "|---|---|---|---|---|---|---|"]
        lines += [_row(show(r["value"]), r, " (design)" if r["design"] else "") for r in rows]
    lines += ["", "## Conclusions", "", " ".join(conclusions(result))]
    return "\n".join(lines) + "\n"


def _json_ready(x):
    if isinstance(x, dict):
        return {k: _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_ready(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None  # ∞ (never locked, or no rate limit) is written as null
    return x


def _parser():
    ap = argparse.ArgumentParser(prog="python -m optimize.control_limits", description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", type=Path, default=DEFAULT_CONTROLLERS, help=f"folder with {CLOSED_LOOP_FILE} and {OPEN_LOOP_FILE}")
    ap.add_argument("--samples", type=int, default=64, help="held-out clutches (default 64)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the held-out 'test' stream (default 0)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    return ap


def main(argv=None) -> int:
    """The study from the command line: exit status 0, 2 for bad input (one line), 130 when interrupted."""
    jax.config.update("jax_enable_x64", True)
    a = _parser().parse_args(argv)
    prog = "python -m optimize.control_limits"
    try:
        if not 2 <= a.samples <= 100000:
            raise cj.ParameterError(f"--samples = {a.samples} must be in [2, 100000]")
        t0 = time.perf_counter()
        result = limits_study(a.controllers, a.samples, a.seed, log=lambda m: print(m, file=sys.stderr, flush=True))
        result["runtime_s"] = time.perf_counter() - t0
        md = limits_markdown(result)
        a.out.mkdir(parents=True, exist_ok=True)
        cj.atomic_write_text(a.out / "limits.json", json.dumps(_json_ready(result), indent=1, allow_nan=False) + "\n")
        cj.atomic_write_text(a.out / "limits.md", md)
    except (cj.ParameterError, OSError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    print(f"total {result['runtime_s']:.0f} s", file=sys.stderr)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
