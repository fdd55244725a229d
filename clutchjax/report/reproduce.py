"""``clutchjax reproduce``: the paper's Section 3.2 case and the four loading strategies of
Section 4.1 at 6000 r/min, with a table like the paper's Table 2, every number the paper
reports beside ours, and figures like its Figures 6–11.
"""

from __future__ import annotations

import csv
import io
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from ..studies import paper
from . import plots
from ..model.config import SimConfig
from ..model.driveline import check_step
from ..io.files import atomic_write_text, output_folder, rename_into_place, track_inflight, untrack_inflight
from ..model.params import ParameterError, Params, default_params, validate
from ..model.pressure import strategy
from ..sim.metric_table import METRICS, metric_unit
from ..sim.simulate import rollout
from ..model.thermal import thermal_plan

__all__ = ["run_cases", "table2_rows", "target_rows", "error_summary", "reproduce", "write_figures", "TABLE2"]

# The paper's Table 2: (its label, our metric, {case: reported key}); the unit and where the
# metric is computed come from the one metric table (clutchjax.sim.metric_table).
_TABLE2 = (
    ("engagement time", "engagement_time_s", {"sigmoid": "engagement_time_s"}),
    (
        "friction work W_f",
        "friction_work_J",
        {"linear": "friction_work_J", "sigmoid": "friction_work_J", "exponential": "friction_work_J", "quartic": "friction_work_J_approx"},
    ),
    ("peak torque", "peak_torque_Nm", {"sigmoid": "peak_torque_Nm"}),
    (
        "peak jerk",
        "peak_jerk_rad_s3",
        {"linear": "peak_jerk_rad_s3", "sigmoid": "peak_jerk_rad_s3", "exponential": "peak_jerk_rad_s3_approx", "quartic": "peak_jerk_rad_s3"},
    ),
    ("peak temperature", "peak_temperature_C", {"linear": "peak_temperature_C", "sigmoid": "peak_temperature_C", "exponential": "peak_temperature_C"}),
    (
        "peak temperature time",
        "peak_temperature_time_s",
        {"sigmoid": "peak_temperature_time_s", "exponential": "peak_temperature_time_s", "quartic": "peak_temperature_time_s"},
    ),
    ("max axial temperature difference", "max_axial_delta_C", {"linear": "max_axial_delta_C", "sigmoid": "max_axial_delta_C"}),
    ("max radial temperature difference", "max_radial_delta_C", {"sigmoid": "max_radial_delta_C"}),
    (
        "radial uniformity U_Tr, max",
        "uniformity_radial_max",
        {"linear": "uniformity_radial_max", "sigmoid": "uniformity_radial_max", "exponential": "uniformity_radial_max"},
    ),
    (
        "axial uniformity U_Tz, max",
        "uniformity_axial_max",
        {"linear": "uniformity_axial_max", "sigmoid": "uniformity_axial_max", "exponential": "uniformity_axial_max"},
    ),
)
# (label, unit, where, metric, {case: reported key})
TABLE2 = tuple((label, metric_unit(m), "metrics" if METRICS[m].layer == "driveline" else "thermal", m, rep) for label, m, rep in _TABLE2)


def _progress(msg):
    print(msg, file=sys.stderr, flush=True)


def run_cases(params: Params, config: SimConfig | None = None, progress=_progress) -> dict:
    """Simulate the four strategies (the sigmoid one is also the Section 3.2 case)."""
    config = config or SimConfig()
    validate(params)
    check_step(params, config)
    plan = thermal_plan(params, config)
    results = {}
    for i, case in enumerate(paper.CASES, 1):
        t0 = time.perf_counter()
        results[case] = jax.block_until_ready(rollout(params, strategy(case), config, plan))
        progress(f"[{i}/{len(paper.CASES)}] {case}: simulated 3 s (driveline + {config.n_radial} x {config.n_axial} field) in {time.perf_counter() - t0:.1f} s")
    return results


def _pct(ours, ref):
    return 100.0 * (ours - ref) / abs(ref)


def table2_rows(results: dict) -> list[dict]:
    """Table 2 of the paper: metrics by strategy, with the paper's number where reported."""
    rows = []
    for label, unit, where, key, reported in TABLE2:
        for case in ("linear", "sigmoid", "exponential", "quartic"):
            r = results[case]
            ours = float(getattr(r.metrics if where == "metrics" else r.thermal.metrics, key))
            ref = paper.REPORTED[case].get(reported[case]) if case in reported else None
            rows.append(
                {"metric": label, "unit": unit, "strategy": case, "ours": ours, "paper": ref, "difference_pct": None if ref is None else _pct(ours, ref)}
            )
    return rows


def target_rows(params: Params, results: dict) -> list[dict]:
    """Every number the paper reports (docs/MODEL.md §8) with ours beside it."""
    measured = paper.measure(params, results)
    return [
        {
            "case": t.case,
            "quantity": t.label,
            "unit": t.unit,
            "key": t.key,
            "paper": t.paper,
            "ours": float(measured[(t.case, t.key)]),
            "difference_pct": _pct(float(measured[(t.case, t.key)]), t.paper),
            "fitted": t.weight > 0,
            "note": t.note,
        }
        for t in paper.TARGETS
    ]


def error_summary(rows: list[dict]) -> dict:
    errs = np.array([abs(r["difference_pct"]) for r in rows])
    fitted = np.array([abs(r["difference_pct"]) for r in rows if r["fitted"]])
    worst = max(rows, key=lambda r: abs(r["difference_pct"]))
    return {
        "n": int(errs.size),
        "median_abs_pct": float(np.median(errs)),
        "worst_abs_pct": float(errs.max()),
        "worst": f"{worst['case']} {worst['quantity']}",
        "n_fitted": int(fitted.size),
        "median_abs_pct_fitted": float(np.median(fitted)),
        "worst_abs_pct_fitted": float(fitted.max()),
        "within_5pct": int(np.sum(errs <= 5)),
        "within_15pct": int(np.sum(errs <= 15)),
    }


def _fmt(v):
    if v is None:
        return "–"
    if v == 0 or 1e-2 <= abs(v) < 1e5:
        return f"{v:.4g}"
    return f"{v:.4g}"


def table2_markdown(rows) -> str:
    cases = ("linear", "sigmoid", "exponential", "quartic")
    head = "| metric | unit | " + " | ".join(f"{c}: ours | paper | Δ" for c in cases) + " |"
    sep = "|---|---|" + "---|---|---|" * len(cases)
    lines = [head, sep]
    by = {(r["metric"], r["strategy"]): r for r in rows}
    for label, unit, *_ in TABLE2:
        cells = []
        for c in cases:
            r = by[(label, c)]
            diff = "" if r["difference_pct"] is None else f"{r['difference_pct']:+.1f} %"
            cells += [_fmt(r["ours"]), _fmt(r["paper"]), diff]
        lines.append(f"| {label} | {unit} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def targets_markdown(rows, summary) -> str:
    lines = ["| case | quantity | unit | paper | ours | Δ | fitted | note |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['quantity']} | {r['unit']} | {_fmt(r['paper'])} | {_fmt(r['ours'])} | {r['difference_pct']:+.1f} % | "
            f"{'yes' if r['fitted'] else 'no'} | {r['note']} |"
        )
    lines += [
        "",
        f"All {summary['n']} reported numbers: median |Δ| {summary['median_abs_pct']:.1f} %, worst {summary['worst_abs_pct']:.1f} % "
        f"({summary['worst']}); {summary['within_5pct']} within 5 %, {summary['within_15pct']} within 15 %.",
        f"The {summary['n_fitted']} numbers the calibration fits: median |Δ| {summary['median_abs_pct_fitted']:.1f} %, "
        f"worst {summary['worst_abs_pct_fitted']:.1f} %.",
    ]
    return "\n".join(lines) + "\n"


def _csv(rows) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return buf.getvalue()


OUTPUTS = (
    "table2.md",
    "table2.csv",
    "targets.md",
    "targets.csv",
    "fig06_dynamics.png",
    "fig07_temperature_field.png",
    "fig08_node_histories.png",
    "fig09_differences_uniformity.png",
    "fig10_strategies_dynamics.png",
    "fig11_strategies_thermal.png",
)


def write_figures(results: dict, folder) -> list[Path]:
    """Figures 6–11 of ``results`` (by case) into ``folder``, with the paper's reported
    values (:data:`clutchjax.studies.paper.REPORTED`) marked where it gives them."""
    folder = Path(folder)
    sig, rep = results["sigmoid"], paper.REPORTED
    return [
        plots.dynamics(sig, folder / "fig06_dynamics.png", reported=rep["sigmoid"]),
        plots.field_snapshots(sig, folder / "fig07_temperature_field.png"),
        plots.node_histories(sig, folder / "fig08_node_histories.png", reported=rep["sigmoid"]),
        plots.gradients_uniformity(sig, folder / "fig09_differences_uniformity.png", reported=rep["sigmoid"]),
        plots.strategies_dynamics(results, folder / "fig10_strategies_dynamics.png", reported=rep),
        plots.strategies_thermal(results, folder / "fig11_strategies_thermal.png", reported=rep),
    ]


def _prepare_out(out: Path | None, force: bool) -> tuple[Path, Path]:
    """(final folder, folder to write into). A new folder is written in a temporary sibling
    and renamed into place at the end; an existing one (--force) file by file."""
    out = output_folder(out, force, "clutchjax-reproduce")
    if out.exists():
        # --force: overwrite. The old outputs go first, so that an interrupted run never
        # leaves new tables beside another run's figures; other files there stay.
        for name in OUTPUTS:
            (out / name).unlink(missing_ok=True)
        return out, out
    work = Path(tempfile.mkdtemp(dir=out.resolve().parent, prefix=f".{out.name}."))
    track_inflight(work)  # removed if the process is interrupted before the rename
    return out, work


def reproduce(out=None, force=False, params: Params | None = None, config: SimConfig | None = None, progress=_progress) -> dict:
    """Run the paper's cases and write the tables and figures into ``out``. Returns the
    summary (also printed by the CLI)."""
    params = params or default_params()
    final, work = _prepare_out(out, force)
    try:
        results = run_cases(params, config, progress)
        t2 = table2_rows(results)
        targets = target_rows(params, results)
        summary = error_summary(targets)
        atomic_write_text(work / "table2.md", table2_markdown(t2))
        atomic_write_text(work / "table2.csv", _csv(t2))
        atomic_write_text(work / "targets.md", targets_markdown(targets, summary))
        atomic_write_text(work / "targets.csv", _csv(targets))
        progress("writing figures")
        write_figures(results, work)
        if work != final:
            rename_into_place(work, final)
    except BaseException:
        if work != final:
            shutil.rmtree(work, ignore_errors=True)
        raise
    finally:
        untrack_inflight(work)
    summary["out"] = str(final)
    summary["cases"] = {
        c: {
            "locked": bool(r.metrics.locked),
            "final_fan_speed_rad_s": float(r.metrics.final_fan_speed_rad_s),
            "engagement_time_s": float(r.metrics.engagement_time_s),
            "friction_work_J": float(r.metrics.friction_work_J),
            "peak_jerk_rad_s3": float(r.metrics.peak_jerk_rad_s3),
            "peak_temperature_C": float(r.thermal.metrics.peak_temperature_C),
        }
        for c, r in results.items()
    }
    if not all(math.isfinite(float(v)) for c in summary["cases"].values() for v in c.values()):
        raise ParameterError("a reproduced case did not lock up or went non-finite; see targets.md")
    return summary
