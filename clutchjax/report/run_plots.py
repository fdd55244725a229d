"""``clutchjax plot``: any saved variable of one or more run folders against time.

One panel per unit (variables that share a unit share a panel, so a speed and a fan speed
are compared on one axis), time on x; each run has its own line style, each variable its
own colour; the legend names the run (its label) and the variable with its unit. A line
variable (``radial_line_C``, ``axial_line_C``: one temperature per node and saved time) is
drawn as its maximum over the nodes at each saved time (the hottest node of the line, the
quantity the paper's peak temperatures are); the whole line at chosen times is what
:mod:`clutchjax.report.plots` draws. matplotlib runs with the non-interactive Agg backend.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..io.export import LINE_VARIABLES, load_run, plottable
from ..io.files import atomic_save_figure
from ..model.params import ParameterError
from .plots import coincidences

__all__ = ["plot_variables", "LINE_STYLES"]

# one per run, in order; past the fourth run they repeat with markers
LINE_STYLES = ("-", "--", ":", "-.")
_MARKERS = (None, "o", "s", "^", "x")


def _as_list(x, what: str) -> list:
    if isinstance(x, (str, os.PathLike)):
        return [x]
    try:
        items = list(x)
    except TypeError:
        raise ParameterError(f"{what} must be a name or a list of them, got {type(x).__name__}") from None
    if not items:
        raise ParameterError(f"{what} must name at least one")
    return items


def plot_variables(run_dirs, names, path, *, labels=None) -> Path:
    """Plot the variables ``names`` of the run folders ``run_dirs`` against time into the
    PNG ``path`` (written atomically) and return it.

    Args:
        run_dirs: a run folder or a list of them (written by :func:`clutchjax.io.export.write_run`;
            each is verified by :func:`~clutchjax.io.export.load_run` first).
        names: a variable name or a list of them (:func:`~clutchjax.io.export.plottable`).
        path: the PNG file.
        labels: one legend label per run (default: the folders' names).

    Raises:
        ParameterError: a folder that is not a whole run, a name that one of the runs does
            not hold (the message lists the valid names), labels that do not match the runs,
            before anything is drawn.
    """
    run_dirs = [Path(p) for p in _as_list(run_dirs, "run_dirs")]
    names = [str(n) for n in _as_list(names, "names")]
    labels = [p.name or str(p) for p in run_dirs] if labels is None else [str(x) for x in _as_list(labels, "labels")]
    if len(labels) != len(run_dirs):
        raise ParameterError(f"labels has {len(labels)} entries for {len(run_dirs)} runs; give one label per run")
    units = {}
    for folder in run_dirs:
        valid = plottable(folder)
        unknown = [n for n in names if n not in valid]
        if unknown:
            raise ParameterError(f"{unknown[0]!r} is not a variable of run {str(folder)!r}; valid names: {', '.join(valid)}")
        for n in names:
            if units.setdefault(n, valid[n]) != valid[n]:
                raise ParameterError(f"{n!r} has unit {valid[n]!r} in {str(folder)!r} but {units[n]!r} in an earlier run")
    runs = [load_run(folder) for folder in run_dirs]

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import ScalarFormatter

    panels: dict[str, list[str]] = {}
    for n in dict.fromkeys(names):  # each variable once, in the order given
        panels.setdefault(units[n], []).append(n)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.8 * len(panels) + 0.6), sharex=True, squeeze=False)
    k = 0
    for ax, (unit, group) in zip(axes[:, 0], panels.items()):
        for n in group:
            colour = colours[k % len(colours)]
            k += 1
            for i, (run, label) in enumerate(zip(runs, labels)):
                y = run.variables[n]
                shown = n
                if n in LINE_VARIABLES:
                    y = y.max(axis=1)
                    shown = f"max over nodes of {n}"
                marker = _MARKERS[(i // len(LINE_STYLES)) % len(_MARKERS)]
                ax.plot(run.time_s, y, LINE_STYLES[i % len(LINE_STYLES)], color=colour, marker=marker, markevery=0.1, label=f"{label}: {shown} [{unit}]")
        _mark_coinciding(ax, unit)
        ax.set_ylabel(f"[{unit}]")
        # jerk (1e5 rad/s³) and pressure (1e5 Pa) read as 1e5 factors, not 6-digit ticks
        fmt = ScalarFormatter(useMathText=True)
        fmt.set_powerlimits((-3, 4))
        ax.yaxis.set_major_formatter(fmt)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    return atomic_save_figure(fig, path)


def _mark_coinciding(ax, unit):
    """A curve that lies on an earlier one of its panel (within 1 % of the panel's range,
    :func:`clutchjax.report.plots.coincidences`) would hide it: its legend entry says so, and its
    markers are moved between those of the curve it covers, so that both stay visible."""
    notes = coincidences(ax)
    for ln in ax.get_lines():
        note = notes.get(ln.get_label())
        if note is not None:
            other, d = note
            ln.set_label(f"{ln.get_label()} (coincides with {other.split(' [')[0]}: max |Δ| {d:.2g} {unit})")
            ln.set_marker(ln.get_marker() if ln.get_marker() not in (None, "None", "") else "x")
            ln.set_markevery((0.05, 0.1))
