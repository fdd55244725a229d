"""What ``clutchjax optimize`` leaves in its folder: the optimised profiles re-simulated on the
final grid (:func:`summarise`), one profile file per strategy, ``summary.json``,
``summary.md`` and the figures (:mod:`clutchjax.report.optimization_plots`).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..io.files import atomic_write_text, save_profile
from ..studies.profile_optimization import FINAL_CONFIG, KEYS, OPT_CONFIG, STRATEGY_NAMES, dominates, make_profile, resimulate
from . import optimization_plots

__all__ = ["summarise", "summary_markdown"]

_KEEP = ("engagement_time_s", "friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C", "peak_torque_Nm")


def _entry(params, settings, theta, span, rate, name, m, rows, out):
    """Write the profile optimised against strategy ``name`` (metrics ``m``) and return its
    summary entry."""
    prof = make_profile(settings.family, theta, span, rate)
    fname = out / f"profile_{name}.json"
    save_profile(
        prof,
        fname,
        float(params.clutch.pressure_max_Pa),
        note=f"optimised against the paper's {name} strategy (clutchjax optimize, {settings.family}, {settings.knots} parameters)",
        metrics_default_grid={k: m[k] for k in _KEEP},
    )
    return {
        "against": name,
        "profile_file": str(fname),
        **{k: m[k] for k in _KEEP},
        "strategy": {k: rows[name][k] for k in _KEEP},
        "margins_pct": {k: 100.0 * (m[k] - rows[name][k]) / rows[name][k] for k in KEYS},
        "engagement_time_margin_s": None if m["engagement_time_s"] is None else m["engagement_time_s"] - rows[name]["engagement_time_s"],
        "dominates": [s for s in STRATEGY_NAMES if dominates(m, rows[s])],
    }


def summarise(params, settings, best_theta, problem, history, out, plots=True, opt_config=OPT_CONFIG, final_config=FINAL_CONFIG):
    """Re-simulate on ``final_config`` (default: the default grid), write the profile files,
    the summary and the figures into ``out``; returns the summary dict."""
    out = Path(out)
    rows, optimised, results = resimulate(params, settings, best_theta, problem, final_config)
    entries = [
        _entry(params, settings, best_theta[i], float(problem["t_span_s"][i]), problem["rate"], name, optimised[name], rows, out)
        for i, name in enumerate(STRATEGY_NAMES)
    ]
    best = max(entries, key=lambda e: (len(e["dominates"]), -max(e["margins_pct"].values())))
    summary = {
        "family": settings.family,
        "knots": settings.knots,
        "optimizer": settings.optimizer,
        "steps_run": int(history.shape[0]),
        "optimisation_grid": [opt_config.n_radial, opt_config.n_axial, opt_config.t_end_s],
        "final_grid": [final_config.n_radial, final_config.n_axial, final_config.t_end_s],
        "dt_s": final_config.dt_s,
        **{k: best[k] for k in ("friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C", "engagement_time_s", "profile_file", "dominates", "against")},
        "profiles": entries,
    }
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    atomic_write_text(out / "summary.md", summary_markdown(summary))
    if plots:
        optimization_plots.profiles(results, STRATEGY_NAMES, out / "profiles.png")
        optimization_plots.progress(history, STRATEGY_NAMES, out / "progress.png")
    return summary


def summary_markdown(s) -> str:
    """The summary as a Markdown table (W_f in kJ, jerk in rad/s³, temperatures in °C)."""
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
