"""What ``clutchjax design`` leaves on disk and prints: the chosen design's parameter file and
the duty cycle it was designed for (each loadable by the other commands), the mass-against-life
front (CSV and figure), the chosen design's cycle (tables and figures), a Markdown summary and
the JSON summary."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..io.files import atomic_save_figure, atomic_write_text, save_params  # noqa: E402
from ..model.params import ParameterError  # noqa: E402
from ..studies.cycle import Cycle  # noqa: E402
from ..studies.design import MARGINS  # noqa: E402
from ..studies.design_search import INERTIA_SLACK, inertia_margins  # noqa: E402
from ..studies.schedule import schedule_to_toml  # noqa: E402
from .cycle_outputs import write_cycle_outputs  # noqa: E402

__all__ = ["design_of", "summary_dict", "write_design_outputs", "front_rows", "plot_front", "PARAMS_FILE", "SCHEDULE_FILE", "FRONT_FILE"]

PARAMS_FILE, SCHEDULE_FILE, FRONT_FILE = "design_params.toml", "design_schedule.toml", "front.csv"
_FRONT_COLUMNS = (
    "label",
    "n_pairs",
    "radius_inner_m",
    "radius_outer_m",
    "thickness_m",
    "pressure_max_Pa",
    "mass_kg",
    "inertia_kg_m2",
    "engagements_to_wear_limit",
    "peak_temperature_C",
    "slowest_engagement_s",
    "meets_nominal",
)


def design_of(problem, verification) -> dict:
    """The design variables of a verification (every one, bounded or not): r1, r2, H_f [m],
    N, P_max [Pa]."""
    p = problem.params_for(verification.values, verification.n_pairs)
    return {
        "radius_inner_m": float(p.clutch.radius_inner_m),
        "radius_outer_m": float(p.clutch.radius_outer_m),
        "thickness_m": float(p.thermal.thickness_m),
        "n_pairs": int(verification.n_pairs),
        "pressure_max_Pa": float(p.clutch.pressure_max_Pa),
    }


def _numbers(problem, v) -> dict:
    m = v.metrics
    return {
        "design": design_of(problem, v),
        "mass_kg": m["mass_kg"],
        "inertia_kg_m2": m["inertia_kg_m2"],
        "capacity_Nm": m["capacity_Nm"],
        "axial_force_N": m["axial_force_N"],
        "peak_temperature_C": m["peak_temperature_C"],
        "engagements_to_wear_limit": m["engagements_to_wear_limit"],
        "engagement_time_s": list(m["engagement_time_s"]),
        "margins": dict(v.margins),
        "nominal_margins": dict(v.nominal_margins),
        "verified": bool(v.verified),
        "binding": v.binding,
        # how far each side's inertia is above its valid range's lower end (the search keeps
        # both >= 0.02): where one sits at 0.02, that range, not a requirement, stopped the search
        "inertia_range_margins": dict(zip(("driven", "driving"), (float(x) for x in inertia_margins(problem, v.values, float(v.n_pairs))))),
    }


def summary_dict(outcome, problem, out=None) -> dict:
    """The JSON summary: the chosen design's numbers (nominal clutch, re-simulated on the full
    configuration), its margins (at the requirements' quantile of the scattered clutches),
    ``verified``, the requirement that binds, the starting clutch's numbers, the front and the
    files (``None`` without ``out``)."""
    r = problem.requirements
    out = None if out is None else Path(out)
    s = _numbers(problem, outcome.chosen)
    start = _numbers(problem, outcome.start)
    s.update(
        objective=r.objective,
        samples=outcome.chosen.samples,
        quantile=r.quantile if outcome.chosen.samples else None,
        requirements={
            "lockup_deadline_s": r.lockup_deadline_s,
            "temperature_limit_C": r.temperature_limit_C,
            "wear_life_engagements": r.wear_life_engagements,
            "holding_margin": r.holding_margin,
        },
        start=start,
        lighter_than_start_pct=100.0 * (1.0 - s["mass_kg"] / start["mass_kg"]),
        front=front_rows(outcome, problem),
        rounds=len(outcome.verifications),
        time_s=outcome.time_s,
        params_file=None if out is None else str(out / PARAMS_FILE),
        schedule_file=None if out is None else str(out / SCHEDULE_FILE),
        front_file=None if out is None else str(out / FRONT_FILE),
        out=None if out is None else str(out),
    )
    return s


def front_rows(outcome, problem) -> list[dict]:
    """One row per design on the front (the starting clutch, the chosen one, the front's
    points), with the columns of ``front.csv``."""
    rows = []
    for label, v in [("start", outcome.start), ("chosen", outcome.chosen)] + [(f"front{j + 1}", v) for j, v in enumerate(outcome.front)]:
        m = v.metrics
        rows.append(
            {
                "label": label,
                **design_of(problem, v),
                "mass_kg": m["mass_kg"],
                "inertia_kg_m2": m["inertia_kg_m2"],
                "engagements_to_wear_limit": m["engagements_to_wear_limit"],
                "peak_temperature_C": m["peak_temperature_C"],
                "slowest_engagement_s": max(m["engagement_time_s"]),
                "meets_nominal": all(v.nominal_margins[k] >= 0 for k in MARGINS),
            }
        )
    return rows


def _csv(rows) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_FRONT_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()


def plot_front(rows, wear_life_engagements, path, objective="mass") -> Path:
    """Mass (or inertia) against wear life, each design coloured by its peak temperature over
    the cycle; the starting clutch a star, the chosen design a ring, the required life a
    dashed line."""
    key, unit = ("mass_kg", "kg") if objective == "mass" else ("inertia_kg_m2", "kg·m²")
    life = np.array([r["engagements_to_wear_limit"] for r in rows])
    y = np.array([r[key] for r in rows])
    temp = np.array([r["peak_temperature_C"] for r in rows])
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    order = [i for i, r in enumerate(rows) if r["label"].startswith("front") or r["label"] == "chosen"]
    order.sort(key=lambda i: life[i])
    ax.plot(life[order], y[order], color="0.6", lw=1.0, zorder=1, label="designs for longer lives (nominal clutch)")
    sc = ax.scatter(life, y, c=temp, cmap="inferno_r", s=60, zorder=2, edgecolors="k", linewidths=0.6)
    for i, r in enumerate(rows):
        if r["label"] == "start":
            ax.scatter(life[i], y[i], marker="*", s=320, facecolors="none", edgecolors="tab:blue", linewidths=1.6, zorder=3, label="the starting clutch")
        elif r["label"] == "chosen":
            ax.scatter(life[i], y[i], marker="o", s=260, facecolors="none", edgecolors="tab:green", linewidths=1.8, zorder=3, label="the chosen design")
        ax.annotate(f"N={r['n_pairs']}", (life[i], y[i]), textcoords="offset points", xytext=(6, -12), fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("engagements to the wear limit (log)")
    ax.set_ylabel(f"disc pack {objective} [{unit}]")
    ax.set_title("The lightest disc pack for each wear life")
    fig.colorbar(sc, ax=ax, label="peak temperature over the cycle [°C]")
    lo, hi = min(life.min(), wear_life_engagements), max(life.max(), wear_life_engagements)
    ax.set_xlim(lo / 1.4, hi * 1.4)
    pad = 0.08 * (y.max() - y.min() if y.max() > y.min() else abs(y.max()) + 1e-9)
    y_lo, y_hi = y.min() - pad, y.max() + 3 * pad
    ax.plot([wear_life_engagements] * 2, [y_lo, y_hi], ls="--", color="tab:red", lw=1.0, label=f"required life ({wear_life_engagements:g})")
    ax.set_ylim(y_lo, y_hi)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    path = atomic_save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def _markdown(s: dict) -> str:
    d, st = s["design"], s["start"]["design"]
    rows = [
        ("inner radius r1", "mm", d["radius_inner_m"] * 1e3, st["radius_inner_m"] * 1e3, "{:.2f}"),
        ("outer radius r2", "mm", d["radius_outer_m"] * 1e3, st["radius_outer_m"] * 1e3, "{:.2f}"),
        ("friction disc thickness H_f", "mm", d["thickness_m"] * 1e3, st["thickness_m"] * 1e3, "{:.2f}"),
        ("friction pairs N", "-", d["n_pairs"], st["n_pairs"], "{:d}"),
        ("maximum pressure P_max", "MPa", d["pressure_max_Pa"] / 1e6, st["pressure_max_Pa"] / 1e6, "{:.3f}"),
        ("disc pack mass", "kg", s["mass_kg"], s["start"]["mass_kg"], "{:.3f}"),
        ("disc pack inertia", "kg·m²", s["inertia_kg_m2"], s["start"]["inertia_kg_m2"], "{:.5f}"),
        ("torque capacity at P_max", "N·m", s["capacity_Nm"], s["start"]["capacity_Nm"], "{:.1f}"),
        ("clamp force at P_max", "kN", s["axial_force_N"] / 1e3, s["start"]["axial_force_N"] / 1e3, "{:.2f}"),
        ("peak temperature over the cycle", "°C", s["peak_temperature_C"], s["start"]["peak_temperature_C"], "{:.1f}"),
        ("engagements to the wear limit", "-", s["engagements_to_wear_limit"], s["start"]["engagements_to_wear_limit"], "{:.0f}"),
        ("slowest lock-up", "s", max(s["engagement_time_s"]), max(s["start"]["engagement_time_s"]), "{:.3f}"),
    ]
    q = f"at the {100 * s['quantile']:g}th percentile of {s['samples']} scattered clutches" if s["samples"] else "for the nominal clutch"
    lines = [
        "# clutchjax design",
        "",
        f"**{'Verified' if s['verified'] else 'NOT verified'}**: every requirement re-simulated on the full grid {q}; "
        f"the binding requirement is **{s['binding']}**"
        + (f" (margin {s['margins'][s['binding']]:+.3f}). " if s["binding"] in s["margins"] else ". ")
        + f"The design is {s['lighter_than_start_pct']:.1f} % lighter than the starting clutch.",
        "",
        "| | unit | design | starting clutch |",
        "|---|---|---|---|",
    ]
    lines += [f"| {name} | {unit} | {fmt.format(a)} | {fmt.format(b)} |" for name, unit, a, b, fmt in rows]
    lines += ["", f"Margins ({q}; relative, > 0 met):", "", "| requirement | design | starting clutch |", "|---|---|---|"]
    lines += [f"| {k} | {s['margins'][k]:+.4f} | {s['start']['margins'][k]:+.4f} |" for k in MARGINS]
    r = s["inertia_range_margins"]
    lines += [
        "",
        f"Inertias above the lower end of their valid range (0.02 kg·m²): driven {r['driven']:+.3f}, driving {r['driving']:+.3f} (relative); "
        + (
            "the driven side's sits at the search's floor: that range, not a requirement, stopped the search."
            if r["driven"] < 2 * INERTIA_SLACK
            else "neither limited the search."
        ),
    ]
    lines += ["", f"Front: {len(s['front'])} designs in {FRONT_FILE} and front.png; the run took {s['time_s']:.0f} s.", ""]
    return "\n".join(lines)


def write_design_outputs(outcome, problem, out, summary: dict | None = None, figures: bool = True) -> list[Path]:
    """Write into ``out``: the design's parameter file and its duty cycle, the front (CSV and,
    with ``figures``, front.png), the chosen design's cycle re-run on ``problem``'s
    configuration (``cycle/``: tables and figures), summary.md and summary.json."""
    import json

    out = Path(out)
    s = summary_dict(outcome, problem, out) if summary is None else summary
    params = problem.params_for(outcome.chosen.values, outcome.chosen.n_pairs)
    written = [atomic_write_text(out / SCHEDULE_FILE, schedule_to_toml(problem.schedule))]
    try:
        written.append(save_params(params, out / PARAMS_FILE))
    except ParameterError:  # a design outside the valid ranges (reported as binding): no file to load
        (out / PARAMS_FILE).unlink(missing_ok=True)
        s["params_file"] = None
        written.append(atomic_write_text(out / "summary.json", json.dumps(s, indent=2, default=_json_default) + "\n"))
        return written
    written.append(atomic_write_text(out / FRONT_FILE, _csv(s["front"])))
    if figures:
        written.append(plot_front(s["front"], problem.requirements.wear_life_engagements, out / "front.png", problem.requirements.objective))
    result = Cycle(params, problem.schedule, problem.config)()
    (out / "cycle").mkdir(exist_ok=True)
    written += write_cycle_outputs(result, problem.schedule, params, out / "cycle", figures=figures)
    written.append(atomic_write_text(out / "summary.md", _markdown(s)))
    written.append(atomic_write_text(out / "summary.json", json.dumps(s, indent=2, default=_json_default) + "\n"))
    return written


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x).__name__)
