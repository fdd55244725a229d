"""``clutchjax plot``: any saved variable of one or more run folders against time.

One panel per unit (variables that share a unit share a panel, so a speed and a fan speed
are compared on one axis), time on x; each run has its own line style, each variable its
own colour; the legend, beside the panels, names the run (its label) and the quantity;
each axis names its quantity and unit (pressure in MPa, other units on request). A line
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

__all__ = ["plot_variables", "LINE_STYLES", "DISPLAY_UNITS", "VARIABLE_LABELS"]

# What each stored variable is, for the legend (the file's names carry the unit, not the meaning).
VARIABLE_LABELS = {
    "pressure_Pa": "pressure",
    "speed_engine_rad_s": "engine speed",
    "speed_driving_rad_s": "driving-disc speed",
    "speed_driven_rad_s": "driven-disc speed",
    "speed_fan_rad_s": "fan speed",
    "friction_torque_Nm": "friction torque",
    "engine_torque_Nm": "engine torque",
    "input_shaft_torque_Nm": "input-shaft torque",
    "output_shaft_torque_Nm": "output-shaft torque",
    "fan_load_Nm": "fan load torque",
    "jerk_rad_s3": "sensor jerk",
    "friction_work_J": "friction work",
    "peak_temperature_C": "hottest face node",
    "max_axial_delta_C": "max axial temperature difference",
    "max_radial_delta_C": "max radial temperature difference",
    "uniformity_radial": "radial uniformity U_Tr",
    "uniformity_axial": "axial uniformity U_Tz",
    "radial_line_C": "hottest node of the radial line",
    "axial_line_C": "hottest node of the axial line",
    "min_temperature_C": "coldest node",
    "mean_temperature_C": "mean disc temperature",
}
# The quantity a panel of one unit shows, for its axis.
_QUANTITY = {"rad/s": "speed", "N·m": "torque", "Pa": "pressure", "°C": "temperature", "rad/s³": "jerk", "J": "energy", "-": "uniformity coefficient"}
# Units a panel may be shown in instead of the stored SI unit: name -> (stored unit, factor).
DISPLAY_UNITS = {
    "rad/s": ("rad/s", 1.0),
    "rpm": ("rad/s", 30.0 / 3.141592653589793),
    "Pa": ("Pa", 1.0),
    "MPa": ("Pa", 1e-6),
    "bar": ("Pa", 1e-5),
    "J": ("J", 1.0),
    "kJ": ("J", 1e-3),
}
_DEFAULT_DISPLAY = ("MPa",)  # a pressure of 1e6 Pa reads as MPa, not as ×10⁶ Pa
_SHOWN = {"rpm": "r/min"}


def _display_units(units) -> dict:
    """``{stored unit: (shown unit, factor)}`` from ``units`` (names of :data:`DISPLAY_UNITS`,
    over the defaults); refuses a name it does not know, and two for one quantity."""
    chosen = {}
    for name in (*_DEFAULT_DISPLAY, *(_as_list(units, "units") if units is not None else [])):
        if name not in DISPLAY_UNITS:
            raise ParameterError(f"units: {name!r} is not a unit plot can show; valid: {', '.join(DISPLAY_UNITS)}")
        stored, factor = DISPLAY_UNITS[name]
        chosen[stored] = (_SHOWN.get(name, name), factor)
    return chosen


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


def plot_variables(run_dirs, names, path, *, labels=None, units=None) -> Path:
    """Plot the variables ``names`` of the run folders ``run_dirs`` against time into the
    PNG ``path`` (written atomically) and return it.

    Args:
        run_dirs: a run folder or a list of them (written by :func:`clutchjax.io.export.write_run`;
            each is verified by :func:`~clutchjax.io.export.load_run` first).
        names: a variable name or a list of them (:func:`~clutchjax.io.export.plottable`).
        path: the PNG file.
        labels: one legend label per run (default: the folders' names).
        units: units to show instead of the stored SI ones, names of :data:`DISPLAY_UNITS`
            (``["rpm", "kJ"]``; pressure is shown in MPa unless ``"Pa"`` is given).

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
    shown_units = _display_units(units)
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
    # the legends stand to the right of the panels, off the data
    fig, axes = plt.subplots(len(panels), 1, figsize=(11.5, 2.8 * len(panels) + 0.6), sharex=True, squeeze=False)
    fig.subplots_adjust(left=0.09, right=0.72)
    k = 0
    for ax, (unit, group) in zip(axes[:, 0], panels.items()):
        shown_unit, factor = shown_units.get(unit, (unit, 1.0))
        for n in group:
            colour = colours[k % len(colours)]
            k += 1
            for i, (run, label) in enumerate(zip(runs, labels)):
                y = run.variables[n]
                if n in LINE_VARIABLES:
                    y = y.max(axis=1)
                marker = _MARKERS[(i // len(LINE_STYLES)) % len(_MARKERS)]
                ax.plot(
                    run.time_s,
                    y * factor,
                    LINE_STYLES[i % len(LINE_STYLES)],
                    color=colour,
                    marker=marker,
                    markevery=0.1,
                    label=f"{label}: {VARIABLE_LABELS.get(n, n)}",
                )
        _mark_coinciding(ax, shown_unit)
        quantity = VARIABLE_LABELS.get(group[0], group[0]) if len(group) == 1 else _QUANTITY.get(unit, "value")
        ax.set_ylabel(f"{quantity} [{shown_unit}]")
        # jerk (1e5 rad/s³) and pressure (1e5 Pa) read as 1e5 factors, not 6-digit ticks
        fmt = ScalarFormatter(useMathText=True)
        fmt.set_powerlimits((-3, 4))
        ax.yaxis.set_major_formatter(fmt)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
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
            ln.set_label(f"{ln.get_label()} (coincides with {other}: max |Δ| {d:.2g} {unit})")
            ln.set_marker(ln.get_marker() if ln.get_marker() not in (None, "None", "") else "x")
            ln.set_markevery((0.05, 0.1))
