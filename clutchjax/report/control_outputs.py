"""What a Monte Carlo comparison of engagement-control designs leaves on disk, and its figures.

Each design (``open_loop_nominal``, ``open_loop_robust``, ``closed_loop_robust``, … any
names; their order is kept everywhere) is run on the same held-out clutch samples, and
gives one value per sample of each metric of :data:`MC_METRICS` (NumPy arrays of shape
``(n,)``):

- :func:`mc_statistics` / :func:`monte_carlo_table`: mean, std (``ddof=1``), p5 and p95 of
  each metric over its finite values, the count of non-finite ones, and the fractions of
  samples that miss the lock-up deadline and the temperature limit;
- :func:`spread_ratio`: the p5–p95 spread of a metric of one design over that of another
  (the robustness question: does the design narrow the spread of the lock-up time?);
- :func:`monte_carlo_markdown` and :func:`write_monte_carlo` (``monte_carlo.json`` with
  every sample, ``monte_carlo.md`` for people), each written atomically;
- :func:`distributions_figure`: the distributions of the lock-up time and of the peak
  temperature per design, with the deadline and the limit;
- :func:`histories_figure`: the plate pressure and the slip against time of a few samples
  per design.

A sample whose lock-up time is NaN or infinite never locked: it misses the deadline. A NaN
peak temperature (a run without a temperature field) is not a miss of the temperature limit;
an infinite one is. Everything here is NumPy and matplotlib (the Agg backend, imported on
first use); the arrays may be jax arrays.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..io.files import atomic_save_figure, atomic_write_text, json_ready
from ..sim.metric_table import metric_label, metric_unit
from .coincidence import COINCIDE_REL, coinciding

__all__ = [
    "MC_METRICS",
    "MC_FORMAT",
    "MC_FILES",
    "mc_statistics",
    "monte_carlo_table",
    "spread_ratio",
    "monte_carlo_markdown",
    "write_monte_carlo",
    "distributions_figure",
    "histories_figure",
]

# key -> (label, unit), from the one metric table
MC_METRICS = {k: (metric_label(k, short=True), metric_unit(k)) for k in ("engagement_time_s", "friction_work_J", "peak_jerk_rad_s3", "peak_temperature_C")}
MC_FORMAT = "clutchjax-monte-carlo/1"
MC_FILES = ("monte_carlo.json", "monte_carlo.md")

_STATS = ("mean", "std", "p5", "p95")


class _Figures:
    """``subplots`` on a bare :class:`matplotlib.figure.Figure`: no pyplot, so drawing these
    files never selects a backend (a notebook keeps its inline figures)."""

    @staticmethod
    def subplots(nrows=1, ncols=1, figsize=None, **kw):
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
        return fig, fig.subplots(nrows, ncols, **kw)


def _pyplot():
    return _Figures


def _a(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _colors(names) -> dict:
    cycle = [f"C{i}" for i in range(10)]
    return {name: cycle[i % len(cycle)] for i, name in enumerate(names)}


_STYLES = ("-", "--", ":", "-.")


def _styles(names) -> dict:
    """One line style per design, so that a design drawn under another still shows."""
    return {name: _STYLES[i % len(_STYLES)] for i, name in enumerate(names)}


def _note(name, notes, unit, within="max |Δ|") -> str:
    if name not in notes:
        return ""
    other, d = notes[name]
    return f" (coincides with {other}: {within} {d:.2g} {unit})"


def _metric_stats(values: np.ndarray) -> dict:
    finite = values[np.isfinite(values)]
    k = finite.size
    return {
        "mean": float(np.mean(finite)) if k else math.nan,
        "std": float(np.std(finite, ddof=1)) if k > 1 else math.nan,
        "p5": float(np.percentile(finite, 5)) if k else math.nan,
        "p95": float(np.percentile(finite, 95)) if k else math.nan,
        "nonfinite": int(values.size - k),
    }


def mc_statistics(samples: dict[str, np.ndarray], deadline_s: float, temperature_limit_C: float) -> dict:
    """Statistics of one design's samples ``{metric: (n,) array}``.

    Returns ``{metric: {"mean", "std", "p5", "p95", "nonfinite"}}`` for each key of
    :data:`MC_METRICS` present (the statistics over the finite values, ``np.percentile``'s
    default linear interpolation, std with ``ddof=1``; NaN where too few finite values),
    ``"deadline_miss_fraction"`` (lock-up later than ``deadline_s``, or never: NaN or
    infinite), ``"temperature_miss_fraction"`` (peak temperature above
    ``temperature_limit_C``; NaN is not a miss), each None when its metric is absent, and
    ``"samples"`` (n). Keys not in :data:`MC_METRICS` are ignored; the arrays must be 1-D
    and of one length."""
    arrays = {key: _a(samples[key]) for key in MC_METRICS if key in samples}
    if not arrays:
        raise ValueError(f"no metric of {', '.join(MC_METRICS)} among the samples ({', '.join(map(str, samples)) or 'none'})")
    for key, v in arrays.items():
        if v.ndim != 1:
            raise ValueError(f"samples[{key!r}] must be one value per sample (shape (n,)), got shape {v.shape}")
    lengths = {v.size for v in arrays.values()}
    if len(lengths) != 1:
        raise ValueError("the metrics hold different numbers of samples: " + ", ".join(f"{k}: {v.size}" for k, v in arrays.items()))
    n = lengths.pop()
    if n == 0:
        raise ValueError("no samples")
    out: dict = {key: _metric_stats(v) for key, v in arrays.items()}
    lockup = arrays.get("engagement_time_s")
    temperature = arrays.get("peak_temperature_C")
    with np.errstate(invalid="ignore"):
        out["deadline_miss_fraction"] = None if lockup is None else float(np.mean(~np.isfinite(lockup) | (lockup > deadline_s)))
        out["temperature_miss_fraction"] = None if temperature is None else float(np.mean(temperature > temperature_limit_C))
    out["samples"] = int(n)
    return out


def monte_carlo_table(designs: dict[str, dict[str, np.ndarray]], deadline_s: float, temperature_limit_C: float) -> dict[str, dict]:
    """``{design: mc_statistics(samples)}``, in the order of ``designs``."""
    return {name: mc_statistics(samples, deadline_s, temperature_limit_C) for name, samples in designs.items()}


def _stat(table: dict, design: str, metric: str, stat: str) -> float:
    if design not in table:
        raise KeyError(f"no design {design!r} in the table (designs: {', '.join(table)})")
    if metric not in table[design]:
        raise KeyError(f"design {design!r} has no metric {metric!r}")
    v = table[design][metric][stat]
    return math.nan if v is None else float(v)


def spread_ratio(table: dict, design: str, reference: str, metric: str = "engagement_time_s") -> float:
    """``(p95 − p5)`` of ``metric`` for ``design`` over that of ``reference``: below 1, the
    design narrows the spread. Infinite when only the reference has no spread, NaN when
    neither has one (or a value is missing)."""
    num = _stat(table, design, metric, "p95") - _stat(table, design, metric, "p5")
    den = _stat(table, reference, metric, "p95") - _stat(table, reference, metric, "p5")
    if not (math.isfinite(num) and math.isfinite(den)):
        return math.nan
    if den == 0:
        return math.nan if num == 0 else math.inf
    return num / den


def _g(x, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits, without an exponent between 1e-3 and 1e7."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x == 0 or 1e-3 <= abs(x) < 1e7:
        return np.format_float_positional(x, precision=digits, unique=False, fractional=False, trim="-")
    return format(x, f".{digits}g")


def _percent_change(value: float, reference: float) -> str:
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0:
        return "n/a"
    change = round(100 * (value - reference) / abs(reference), 1) + 0.0  # no "-0.0"
    return f"{change:+.1f} %"


def _fraction(f) -> str:
    return "n/a" if f is None else f"{100 * f:.1f} %"


def monte_carlo_markdown(table: dict, deadline_s: float, temperature_limit_C: float, reference: str | None = None) -> str:
    """The table as Markdown: one row per design, one column per metric (each cell ``mean ±
    std (p5 – p95)``, the number of non-finite samples noted); then per design the fractions
    of samples that miss the deadline and the temperature limit; with ``reference``, each
    other design against it (lock-up spread ratio, changes of the mean W_f and of the p95
    peak temperature and peak jerk)."""
    metrics = [m for m in MC_METRICS if any(m in stats for stats in table.values())]
    n = {stats["samples"] for stats in table.values()}
    lines = [
        "# Monte Carlo comparison of engagement-control designs",
        "",
        f"{len(table)} designs on {' / '.join(str(k) for k in sorted(n))} held-out clutch samples; "
        f"lock-up deadline {deadline_s:g} s, temperature limit {temperature_limit_C:g} °C.",
        "Each cell: mean ± std (p5 – p95) over the finite samples.",
        "",
        "| design | " + " | ".join(f"{MC_METRICS[m][0]} [{MC_METRICS[m][1]}]" for m in metrics) + " |",
        "|---|" + "---|" * len(metrics),
    ]
    for name, stats in table.items():
        cells = []
        for m in metrics:
            s = stats.get(m)
            if s is None:
                cells.append("—")
                continue
            cell = f"{_g(s['mean'])} ± {_g(s['std'], 3)} ({_g(s['p5'])} – {_g(s['p95'])})"
            if s.get("nonfinite"):
                cell += f" [{s['nonfinite']} non-finite]"
            cells.append(cell)
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    lines += ["", "## Misses", ""]
    for name, stats in table.items():
        n_s = stats["samples"]
        d, t = stats.get("deadline_miss_fraction"), stats.get("temperature_miss_fraction")
        d_count = "" if d is None else f" ({round(d * n_s)} of {n_s})"
        t_count = "" if t is None else f" ({round(t * n_s)} of {n_s})"
        lines.append(
            f"- `{name}`: lock-up later than {deadline_s:g} s (or never) in {_fraction(d)}{d_count}; "
            f"peak temperature above {temperature_limit_C:g} °C in {_fraction(t)}{t_count}."
        )
    if reference is not None:
        if reference not in table:
            raise KeyError(f"no reference design {reference!r} in the table (designs: {', '.join(table)})")
        lines += [
            "",
            f"## vs reference `{reference}`",
            "",
            "| design | lock-up spread (p95 − p5) ratio | mean W_f | p95 peak temperature | p95 peak jerk |",
            "|---|---|---|---|---|",
        ]
        ref = table[reference]

        def change(stats, metric, stat):
            if metric not in stats or metric not in ref:
                return "n/a"
            v, r = stats[metric][stat], ref[metric][stat]
            return _percent_change(math.nan if v is None else v, math.nan if r is None else r)

        for name, stats in table.items():
            if name == reference:
                continue
            ratio = spread_ratio(table, name, reference) if "engagement_time_s" in stats and "engagement_time_s" in ref else math.nan
            lines.append(
                f"| `{name}` | ×{_g(ratio, 3)} | {change(stats, 'friction_work_J', 'mean')} | "
                f"{change(stats, 'peak_temperature_C', 'p95')} | {change(stats, 'peak_jerk_rad_s3', 'p95')} |"
            )
        lines += ["", "Changes in percent of the reference's value; a spread ratio below 1 means a narrower lock-up time distribution."]
    return "\n".join(lines) + "\n"


def write_monte_carlo(
    out,
    table: dict,
    samples: dict,
    deadline_s: float,
    temperature_limit_C: float,
    reference: str | None = None,
    identity: dict | None = None,
) -> list[Path]:
    """Write ``monte_carlo.json`` (format :data:`MC_FORMAT`: the identity, the deadline and
    limit, the table and every sample, NaN and infinities as null) and ``monte_carlo.md``
    (:func:`monte_carlo_markdown`) into the folder ``out``, each atomically; returns their
    paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": MC_FORMAT,
        "identity": identity or {},
        "deadline_s": float(deadline_s),
        "temperature_limit_C": float(temperature_limit_C),
        "table": table,
        "samples": {design: {metric: _a(v).tolist() for metric, v in metrics.items()} for design, metrics in samples.items()},
    }
    text = json.dumps(json_ready(payload), indent=1, allow_nan=False, ensure_ascii=False) + "\n"
    return [
        atomic_write_text(out / MC_FILES[0], text),
        atomic_write_text(out / MC_FILES[1], monte_carlo_markdown(table, deadline_s, temperature_limit_C, reference)),
    ]


def _save(fig, path) -> Path:
    if path is None:  # the Figure itself, unsaved (the tests inspect it)
        return fig
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_save_figure(fig, path, dpi=120)


def distributions_figure(samples: dict, path, deadline_s: float | None = None, temperature_limit_C: float | None = None) -> Path:
    """Two panels side by side, the lock-up time and the peak temperature: per design a step
    histogram (bins shared by the designs) with its p5–p95 range drawn as a bar above it
    (the dot: the median), and the deadline and the limit as dashed vertical lines. Samples
    that never locked are counted in the legend. Writes a PNG atomically; returns its path."""
    plt = _pyplot()
    colors, styles = _colors(samples), _styles(samples)
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.4))
    panels = (("engagement_time_s", deadline_s, "deadline"), ("peak_temperature_C", temperature_limit_C, "limit"))
    for ax, (metric, line, line_name) in zip(axes, panels):
        label, unit = MC_METRICS[metric]
        data = {name: _a(s[metric]).ravel() for name, s in samples.items() if metric in s}
        finite = {name: v[np.isfinite(v)] for name, v in data.items()}
        pooled = np.concatenate([v for v in finite.values()]) if finite else np.empty(0)
        top = 0.0
        if pooled.size:
            lo, hi = float(pooled.min()), float(pooled.max())
            if hi <= lo:
                lo, hi = lo - 0.5 * max(abs(lo), 1e-9), hi + 0.5 * max(abs(hi), 1e-9)
            n_bins = int(np.clip(np.sqrt(max(len(v) for v in finite.values())) * 2, 10, 50))
            bins = np.linspace(lo, hi, n_bins + 1)
            for name, v in finite.items():
                if v.size:
                    counts, _, _ = ax.hist(v, bins=bins, histtype="step", lw=1.5, color=colors[name], ls=styles[name])
                    top = max(top, float(counts.max()))
            bar_y = top * 1.08 if top > 0 else 1.0
            step = max(top * 0.07, 0.07)
            for i, (name, v) in enumerate(finite.items()):
                if v.size:
                    p5, p50, p95 = np.percentile(v, [5, 50, 95])
                    y = bar_y + i * step
                    ax.plot([p5, p95], [y, y], color=colors[name], lw=2.5, ls=styles[name], solid_capstyle="butt", dash_capstyle="butt", marker="|", ms=10)
                    ax.plot([p50], [y], "o", color=colors[name], ms=4)
            ax.set_ylim(0, bar_y + len(finite) * step + step)
        else:
            ax.text(0.5, 0.5, f"no finite {label} values", ha="center", va="center", transform=ax.transAxes, color="0.35")
        # designs whose sorted samples (their quantiles) lie on another's: said in the legend
        span = float(pooled.max() - pooled.min()) if pooled.size else 1.0
        same = coinciding({name: np.sort(v) for name, v in finite.items()}, COINCIDE_REL * (span or 1.0))
        for name, v in data.items():  # legend entries (also for designs with no finite value)
            bad = int(v.size - finite[name].size)
            note = _note(name, same, unit, within="quantiles within")
            if bad:
                note += f" ({bad} never locked)" if metric == "engagement_time_s" else f" ({bad} non-finite)"
            ax.plot([], [], color=colors[name], lw=1.5, ls=styles[name], label=f"{name}{note}")
        if line is not None:
            ax.axvline(line, ls="--", color="k", lw=1.2, label=f"{line_name} {line:g} {unit}")
        ax.set(xlabel=f"{label} [{unit}]", ylabel="samples [-]", title=f"{label}: histogram, p5–p95 bar (• median)")
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    return _save(fig, path)


def histories_figure(histories: dict, path, reference_slip=None) -> Path:
    """Two rows sharing the time axis: the plate pressure [MPa] and the slip [rad/s] of a few
    samples per design (``histories = {design: {"time_s": (T,), "pressure_Pa": (k, T),
    "slip_rad_s": (k, T)}}``), one colour per design, one thin line per sample; the optional
    ``reference_slip = (time_s, slip_rad_s)`` is drawn dashed black on the slip panel.
    Writes a PNG atomically; returns its path."""
    plt = _pyplot()
    colors, styles = _colors(histories), _styles(histories)
    fig, (ax_p, ax_s) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    panels = ((ax_p, "pressure_Pa", 1e-6, "MPa"), (ax_s, "slip_rad_s", 1.0, "rad/s"))
    for ax, key, scale, unit in panels:
        rows = {}
        for name, h in histories.items():
            t = _a(h["time_s"]).ravel()
            rows[name] = np.atleast_2d(_a(h[key])) * scale
            if rows[name].shape[-1] != t.size:
                raise ValueError(f"{name}: {rows[name].shape[-1]} values per sample for {t.size} times")
        finite = [r[np.isfinite(r)] for r in rows.values() if r.size]
        span = float(max(r.max() for r in finite) - min(r.min() for r in finite)) if finite and all(r.size for r in finite) else 1.0
        same = coinciding(rows, COINCIDE_REL * (span or 1.0))
        for name, h in histories.items():
            t = _a(h["time_s"]).ravel()
            for j, row in enumerate(rows[name]):
                label = f"{name} ({len(rows[name])} samples){_note(name, same, unit)}" if j == 0 else None
                ax.plot(t, row, color=colors[name], ls=styles[name], lw=1.0 if styles[name] == "-" else 1.3, alpha=0.8, label=label)
    if reference_slip is not None:
        t_ref, slip_ref = reference_slip
        ax_s.plot(_a(t_ref).ravel(), _a(slip_ref).ravel(), "k--", lw=1.5, label="reference slip")
    ax_s.axhline(0.0, color="0.6", lw=0.6)
    ax_p.set(ylabel="plate pressure [MPa]", title="engagements of sampled clutches per design")
    ax_s.set(xlabel="time [s]", ylabel="slip [rad/s]")
    for ax in (ax_p, ax_s):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="best")
        ax.grid(alpha=0.3)
    return _save(fig, path)
