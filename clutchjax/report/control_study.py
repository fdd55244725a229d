"""The robust control study as a job: ``clutchjax optimize --controller NAME [--robust]``.

:func:`study` runs the designs and the held-out Monte Carlo of :mod:`clutchjax.studies.robust`
and writes what the job leaves in its folder: the controller files, the Monte Carlo's table,
files and figures (:mod:`clutchjax.report.control_outputs`) and the summary.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ..io.controller_files import save_controller
from ..io.files import atomic_write_text, json_ready
from ..model.control import slip_reference_rad_s
from ..model.params import Params
from ..sim.simulate import Simulation
from ..studies.robust import MC_CONFIG, MC_FULL_CONFIG, RobustSettings, design_all, monte_carlo, nominal_row, with_fade
from . import control_outputs as co

__all__ = ["study", "summary_markdown"]


def study(
    params: Params, uncertainty, settings: RobustSettings, controller="slip-pi", robust=True, out=None, restart=False, plots=True, full_grid=False, log=print
) -> dict:
    """The whole ``clutchjax optimize --controller NAME [--robust]`` job: the designs
    (:func:`clutchjax.studies.robust.design_all`), each written to ``out/controller_<design>.json`` (readable by
    ``clutchjax simulate --controller``), their metrics on the nominal clutch, and with
    ``robust`` the Monte Carlo on held-out clutches (:func:`clutchjax.studies.robust.monte_carlo`:
    ``monte_carlo.json``/``.md``, ``distributions.png``, ``histories.png``); then
    ``summary.json`` and ``summary.md``. Returns the summary (JSON-ready)."""
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
    designs, train = design_all(params, uncertainty, settings, controller, robust, out, restart, log)
    nominal_sim = Simulation(with_fade(params, uncertainty.fade), MC_FULL_CONFIG if full_grid else MC_CONFIG)
    p_max = float(params.clutch.pressure_max_Pa)
    summary = {
        "format": "clutchjax-control-study/1",
        "controller": controller,
        "robust": bool(robust),
        "settings": dataclasses.asdict(settings),
        "uncertainty": uncertainty.describe(params),
        "evaluation_grid": "401 x 61, 3 s" if full_grid else "21 x 61, 3 s",
        "designs": {},
    }
    for name, d in designs.items():
        entry = {"steps": d.steps, "final_loss": d.history[-1] if d.history else None, "nominal": nominal_row(nominal_sim, d.controller)}
        if out is not None:
            path = save_controller(
                d.controller, Path(out) / f"controller_{name}.json", p_max, note=f"clutchjax optimize --controller {controller}: design {name}"
            )
            entry["controller_file"] = str(path)
        summary["designs"][name] = entry
    if robust:
        samples, histories, _ = monte_carlo(params, uncertainty, designs, settings, train, full_grid=full_grid, log=log)
        table = co.monte_carlo_table(samples, settings.deadline_s, settings.temperature_limit_C)
        summary["monte_carlo"] = table
        reference = "open_loop_nominal"
        summary["vs_open_loop_nominal"] = {
            name: {
                "lockup_spread_ratio": co.spread_ratio(table, name, reference),
                "mean_friction_work_change": table[name]["friction_work_J"]["mean"] / table[reference]["friction_work_J"]["mean"] - 1.0,
                "p95_peak_temperature_change": table[name]["peak_temperature_C"]["p95"] / table[reference]["peak_temperature_C"]["p95"] - 1.0,
                "p95_peak_jerk_change": table[name]["peak_jerk_rad_s3"]["p95"] / table[reference]["peak_jerk_rad_s3"]["p95"] - 1.0,
            }
            for name in table
            if name != reference
        }
        if out is not None:
            co.write_monte_carlo(
                Path(out), table, samples, settings.deadline_s, settings.temperature_limit_C, reference=reference, identity=summary["settings"]
            )
            if plots:
                co.distributions_figure(samples, Path(out) / "distributions.png", settings.deadline_s, settings.temperature_limit_C)
                ref = None
                if "closed_loop_robust" in designs:
                    t = histories["closed_loop_robust"]["time_s"]
                    ref = (t, np.asarray(slip_reference_rad_s(designs["closed_loop_robust"].controller, params, jnp.asarray(t))))
                co.histories_figure(histories, Path(out) / "histories.png", reference_slip=ref)
        summary["markdown"] = co.monte_carlo_markdown(table, settings.deadline_s, settings.temperature_limit_C, reference=reference)
    summary = json_ready(summary)
    if out is not None:
        atomic_write_text(Path(out) / "summary.json", json.dumps({k: v for k, v in summary.items() if k != "markdown"}, indent=1, allow_nan=False) + "\n")
        atomic_write_text(Path(out) / "summary.md", summary_markdown(summary))
    return summary


def summary_markdown(summary) -> str:
    lines = [f"# clutchjax optimize --controller {summary['controller']}{' --robust' if summary['robust'] else ''}", ""]
    lines += ["Uncertainty:", ""] + [f"- {line}" for line in summary["uncertainty"]] + [""]
    lines += [
        "| design | steps | final loss | nominal lock-up [s] | nominal W_f [J] | nominal peak jerk [rad/s³] | nominal peak temperature [°C] |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, d in summary["designs"].items():
        n = d["nominal"]
        loss = "–" if d["final_loss"] is None else f"{d['final_loss']:.5f}"
        row = [n["engagement_time_s"], n["friction_work_J"], n["peak_jerk_rad_s3"], n["peak_temperature_C"]]
        lines.append(f"| `{name}` | {d['steps']} | {loss} | " + " | ".join("–" if v is None else f"{v:.4g}" for v in row) + " |")
    if "markdown" in summary:
        lines += ["", summary["markdown"]]
    return "\n".join(lines) + "\n"
