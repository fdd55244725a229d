"""Figures like the paper's Figures 6–11, from :class:`~clutchjax.sim.results.Result` objects.

Every function writes one PNG atomically (a temporary file, then a rename) and returns its
path; with ``path=None`` it returns the matplotlib Figure instead, unsaved (the caller
closes it; the tests inspect figures this way). matplotlib runs with the non-interactive
Agg backend.

What the figures do so as not to mislead:

* one colour scale for all snapshots of a field (Fig. 7) and one colour bar;
* curves that coincide get distinct line styles and markers at staggered positions, and
  the legend says which curve each coincides with (within 1 % of the panel's range, found
  numerically on the data);
* torque and jerk axes in scientific notation (an "×10⁵" offset, not long digits);
* jerk panels: the start-up transient (the friction torque steps on at t = 0 and rings
  the shafts) is shaded and named, and the y-range is set from the data after it;
* with ``reported=`` (the paper's values by case, :data:`clutchjax.studies.paper.REPORTED`), the
  paper's numbers as star markers labelled "paper": filled at the paper's time where it
  gives one, hollow at our time of the same quantity where it gives only the value.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.ticker import MaxNLocator, ScalarFormatter  # noqa: E402

from ..sim.metric_table import metric_unit  # noqa: E402
from ..io.files import atomic_save_figure  # noqa: E402
from .coincidence import COINCIDE_REL, coinciding  # noqa: E402

__all__ = ["dynamics", "field_snapshots", "node_histories", "gradients_uniformity", "strategies_dynamics", "strategies_thermal"]

RPM = 30.0 / np.pi
COLORS = {"linear": "tab:blue", "sigmoid": "tab:orange", "exponential": "tab:green", "quartic": "tab:red"}
LINESTYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "v", "D", "P", "X")
STARTUP_S = 0.1  # the start-up transient of the jerk: shaded, and left out of the y-range
MIN_REL_SPAN = 0.10  # sweep panels of data of both signs: the y-range spans at least ± this fraction of the mean
PAPER_GID = "paper"


def _save(fig, path):
    if path is None:
        return fig
    return atomic_save_figure(fig, path, dpi=120)


def _a(x):
    return np.asarray(x)


def _sci(a, axis="y"):
    """Scientific notation with a ×10ⁿ offset from |values| ≥ 10³ (or < 10⁻³)."""
    f = ScalarFormatter(useMathText=True)
    f.set_powerlimits((-3, 3))
    (a.yaxis if axis == "y" else a.xaxis).set_major_formatter(f)


def _data_lines(a):
    return [ln for ln in a.get_lines() if ln.get_gid() != PAPER_GID and not ln.get_label().startswith("_")]


def coincidences(a, rel=COINCIDE_REL) -> dict:
    """``{label: (label it coincides with, max |difference|)}`` for the curves of axes ``a``
    that lie within ``rel`` of the panel's data range of an earlier curve
    (:func:`clutchjax.report.coincidence.coinciding` on the lines' data)."""
    lines = _data_lines(a)
    if not lines:
        return {}
    ys = {i: np.asarray(ln.get_ydata(), float) for i, ln in enumerate(lines)}
    xs = {i: np.asarray(ln.get_xdata(), float) for i, ln in enumerate(lines)}
    span = max(float(np.nanmax(y) - np.nanmin(y)) for y in ys.values()) or 1.0
    found = coinciding(ys, rel * span, xs)
    return {lines[i].get_label(): (lines[j].get_label(), d) for i, (j, d) in found.items()}


def _distinguish(a, unit, keep_colors=False, n_marks=7):
    """Distinct line styles and staggered markers for every curve of ``a``, and a
    "coincides with ..." note in the labels of curves that lie on an earlier one."""
    lines = _data_lines(a)
    notes = coincidences(a)
    for i, ln in enumerate(lines):
        n = len(ln.get_xdata())
        step = max(1, n // n_marks)
        ln.set_linestyle(LINESTYLES[i % len(LINESTYLES)])
        ln.set_marker(MARKERS[i % len(MARKERS)])
        ln.set_markersize(4.5)
        ln.set_markevery((int(step * i / max(1, len(lines))), step))
        if not keep_colors:
            ln.set_color(f"C{i}")
        label = ln.get_label()
        if label in notes:
            other, d = notes[label]
            diff = "identical" if d <= 1e-9 * max(1.0, abs(float(np.nanmax(np.abs(ln.get_ydata()))))) else f"max |Δ| {d:.2g} {unit}"
            ln.set_label(f"{label} (coincides with {other}: {diff})")
    return notes


def _paper_point(a, x, y, color="k", exact_time=True, text=None):
    """One reported value as a star: filled at the paper's time, hollow at ours."""
    (ln,) = a.plot(
        [x],
        [y],
        ls="none",
        marker="*",
        ms=13,
        mec="k" if exact_time else color,
        mew=0.9 if exact_time else 1.6,
        mfc=color if exact_time else "white",
        zorder=5,
        gid=PAPER_GID,
        label="_paper",
    )
    if text:
        a.annotate(text, (x, y), xytext=(6, 4), textcoords="offset points", fontsize=7)
    return ln


def _paper_legend_entries(a):
    """Label the first filled and the first hollow paper star of ``a`` for the legend."""
    seen = set()
    for ln in a.get_lines():
        if ln.get_gid() != PAPER_GID:
            continue
        hollow = ln.get_markerfacecolor() == "white"
        if hollow not in seen:
            seen.add(hollow)
            ln.set_label("paper (value only; at our time)" if hollow else "paper")


def paper_markers(fig) -> list:
    """``[(axes title, x, y)]`` of the paper's markers on ``fig`` (for tests and readers)."""
    return [(a.get_title(), float(ln.get_xdata()[0]), float(ln.get_ydata()[0])) for a in fig.axes for ln in a.get_lines() if ln.get_gid() == PAPER_GID]


def _jerk_panel(a, t, series, t_startup=STARTUP_S):
    """Scientific notation, the start-up transient shaded and named, and the y-range set
    from the data after it (and the paper's markers already drawn)."""
    _sci(a)
    t = np.asarray(t)
    marks = [abs(float(ln.get_ydata()[0])) for ln in a.get_lines() if ln.get_gid() == PAPER_GID]
    after = max([float(np.max(np.abs(np.asarray(y)[t >= t_startup]))) for y in series] + marks)
    before = max(float(np.max(np.abs(np.asarray(y)[t < t_startup]))) for y in series)
    lim = 1.12 * max(after, 1e-12)
    a.set_ylim(-lim, lim)
    a.axvspan(0.0, t_startup, color="0.85", alpha=0.6, zorder=0, lw=0)
    clipped = before > lim
    note = (
        f"shaded: start-up, t < {t_startup * 1e3:.0f} ms: the friction torque steps on at t = 0 and rings the shafts\n"
        f"(max |jerk| {before:.2g} rad/s³ there{', clipped' if clipped else ''}); y-range from the data after it"
    )
    a.text(0.99, 0.99, note, transform=a.transAxes, fontsize=6, va="top", ha="right", color="0.25")
    return before, after


def _our_time(t, y, mode="absmax"):
    y = np.abs(np.asarray(y)) if mode == "absmax" else np.asarray(y)
    return float(np.asarray(t)[int(np.argmax(y))])


def dynamics(result, path, title="Sigmoid loading, 6000 r/min", reported=None):
    """Paper Fig. 6: (a) speeds and pressure, (b) torques, (c) friction work, (d) jerk.
    ``reported``: the paper's values of this case (``paper.REPORTED["sigmoid"]``) to mark."""
    h = result.history
    t = _a(h.time_s)
    rep = reported or {}
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    a = ax[0, 0]
    for key, label in (
        ("speed_engine_rad_s", "engine"),
        ("speed_driving_rad_s", "driving discs"),
        ("speed_driven_rad_s", "driven discs"),
        ("speed_fan_rad_s", "lift fan"),
    ):
        a.plot(t, _a(getattr(h, key)) * RPM, label=label)
    _distinguish(a, "r/min")
    a.set(xlabel="time [s]", ylabel="rotation speed [r/min]", title="(a) speeds and engagement pressure")
    if "engagement_time_s" in rep:
        a.axvline(rep["engagement_time_s"], color="0.3", lw=0.9, ls=(0, (1, 2)), gid=PAPER_GID, label=f"paper: lock-up {rep['engagement_time_s']:g} s")
    b = a.twinx()
    b.plot(t, _a(h.pressure_Pa) / 1e6, "k--", lw=1.0, label="pressure (right axis)")
    b.set_ylabel("engagement pressure [MPa]")
    handles = a.get_legend_handles_labels()[0] + b.get_legend_handles_labels()[0]
    a.legend(handles=handles, loc="center right", fontsize=7)
    a = ax[0, 1]
    a.plot(t, _a(h.friction_torque_Nm), label="clutch friction torque T_f")
    a.plot(t, _a(h.fan_load_Nm), label="fan load T_v")
    a.plot(t, _a(h.engine_torque_Nm), label="engine torque T_e", alpha=0.8)
    _distinguish(a, "N·m")
    _sci(a)
    a.set(xlabel="time [s]", ylabel="torque [N·m]", title="(b) torque")
    t_peak = _our_time(t, h.friction_torque_Nm)
    if "peak_torque_Nm" in rep:
        _paper_point(a, t_peak, rep["peak_torque_Nm"], "tab:blue", exact_time=False, text=f"{rep['peak_torque_Nm']:g}")
    if "peak_torque_load_part_Nm" in rep:
        _paper_point(a, t_peak, rep["peak_torque_load_part_Nm"], "tab:orange", exact_time=False, text=f"{rep['peak_torque_load_part_Nm']:g}")
    if "initial_clutch_torque_Nm" in rep:
        _paper_point(a, 0.0, rep["initial_clutch_torque_Nm"], "tab:blue", text=f"{rep['initial_clutch_torque_Nm']:g} at t = 0")
    _paper_legend_entries(a)
    a.legend(fontsize=7)
    a = ax[1, 0]
    a.plot(t, _a(h.friction_work_J) / 1e3, label="ours")
    a.set(xlabel="time [s]", ylabel="friction work W_f [kJ]", title="(c) sliding friction work (Eq. 8)")
    if "friction_work_J" in rep:
        x = rep.get("engagement_time_s", float(result.metrics.engagement_time_s))
        _paper_point(a, x, rep["friction_work_J"] / 1e3, "tab:blue", exact_time="engagement_time_s" in rep, text=f"{rep['friction_work_J'] / 1e3:g} kJ")
        _paper_legend_entries(a)
        a.legend(fontsize=7, loc="lower right")
    a = ax[1, 1]
    jerk = _a(h.jerk_rad_s3)
    a.plot(t, jerk, label="ours")
    a.set(xlabel="time [s]", ylabel="jerk [rad/s³]", title="(d) jerk d²ω_c2/dt² (1 ms speed sensor)")
    if "peak_jerk_rad_s3" in rep:
        sign = np.sign(jerk[np.argmax(np.abs(jerk))]) or 1.0
        exact = "peak_jerk_time_s" in rep
        x = rep["peak_jerk_time_s"] if exact else _our_time(t, jerk)
        _paper_point(a, x, sign * rep["peak_jerk_rad_s3"], "tab:blue", exact_time=exact, text=f"|peak| {rep['peak_jerk_rad_s3']:.4g} (sign ours)")
        _paper_legend_entries(a)
    _jerk_panel(a, t, [jerk])
    a.legend(fontsize=7, loc="lower right")
    for x in ax.ravel():
        x.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


ISOTHERMS = 6  # about this many isotherms per snapshot, on its own range


def _nice_levels(lo, hi, n):
    """About ``n`` round levels covering [lo, hi] (1, 2, 2.5 or 5 × 10ᵏ apart)."""
    values = MaxNLocator(nbins=n, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
    return values


def field_snapshots(result, path, title="Temperature field of the friction disc", levels=30):
    """Paper Fig. 7: the field T(r, z) at the snapshot times, on one colour scale (the
    range of all snapshots, in round steps) with one colour bar; on each snapshot, white
    isotherms at round values of its own range, labelled, so that a snapshot whose range
    is a sliver of the shared scale (the first, 30–31 °C against 30–116 °C) still shows
    its field."""
    th = result.thermal
    times, fields = _a(th.snapshot_times_s), _a(th.field_C)
    r, z = _a(th.r_m) * 1e3, _a(th.z_m) * 1e3
    n = len(times)
    cols = 3
    rows = max(1, int(np.ceil(n / cols)))
    fig = plt.figure(figsize=(13.5, 3.4 * rows))
    gs = fig.add_gridspec(rows, cols + 1, width_ratios=[1.0] * cols + [0.045])
    ax = np.array([[fig.add_subplot(gs[i, j]) for j in range(cols)] for i in range(rows)])
    cax = fig.add_subplot(gs[:, cols])
    vmin, vmax = (float(fields.min()), float(fields.max())) if n else (0.0, 1.0)
    if vmax <= vmin:
        vmax = vmin + 1e-6
    bounds = _nice_levels(vmin, vmax, levels)
    norm = Normalize(vmin=float(bounds[0]), vmax=float(bounds[-1]))
    cs = None
    for i in range(rows * cols):
        a = ax.ravel()[i]
        if i >= n:
            a.axis("off")
            continue
        f = fields[i].T
        cs = a.contourf(r, z, f, levels=bounds, cmap="inferno", norm=norm)
        lo, hi = float(f.min()), float(f.max())
        if hi - lo > 1e-9 * max(1.0, abs(hi)):
            own = [v for v in _nice_levels(lo, hi, ISOTHERMS) if lo < v < hi]
            if own:
                lines = a.contour(r, z, f, levels=own, colors="white", linewidths=0.6, alpha=0.8)
                step = own[1] - own[0] if len(own) > 1 else 1.0
                a.clabel(lines, fontsize=6, fmt="%.0f" if step >= 1 else "%.1f" if step >= 0.1 else "%.2f")
        a.set(xlabel="radius r [mm]", ylabel="axial position z [mm]", title=f"({chr(97 + i)}) t = {times[i]:.2f} s, max {fields[i].max():.1f} °C")
    if cs is not None:
        bar = fig.colorbar(
            cs, cax=cax, label=f"T [°C], one scale for all snapshots ({vmin:.1f} to {vmax:.1f} °C); white: isotherms of each snapshot's own range"
        )
        ticks = _nice_levels(float(bounds[0]), float(bounds[-1]), 8)
        bar.set_ticks([v for v in ticks if bounds[0] - 1e-9 <= v <= bounds[-1] + 1e-9])
    else:
        cax.axis("off")
    fig.suptitle(title)
    return _save(fig, path)


def node_histories(result, path, title="Temperature histories along the paper's node lines", reported=None):
    """Paper Fig. 8: temperatures over time along the axial line (node (398, :)) and the
    radial line (node (:, 60), the face). ``reported``: the paper's values of this case."""
    th = result.thermal
    rep = reported or {}
    t = _a(result.history.time_s)
    ax_line, r_line = _a(th.history.axial_line_C), _a(th.history.radial_line_C)
    z, r = _a(th.z_m) * 1e3, _a(th.r_m) * 1e3
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8))
    for k in np.unique(np.linspace(0, len(z) - 1, 7).round().astype(int)):
        ax[0].plot(t, ax_line[:, k], label=f"z = {z[k]:.2f} mm")
    ax[0].set(xlabel="time [s]", ylabel="temperature [°C]", title=f"(a) axial line at r = {float(th.metrics.axial_line_r_m) * 1e3:.2f} mm (node 398 of 0…400)")
    for j in np.unique(np.linspace(0, len(r) - 1, 7).round().astype(int)):
        ax[1].plot(t, r_line[:, j], label=f"r = {r[j]:.1f} mm")
    ax[1].set(xlabel="time [s]", ylabel="temperature [°C]", title=f"(b) radial line at z = {float(th.metrics.radial_line_z_m) * 1e3:.2f} mm (the face)")
    for a in ax:
        _distinguish(a, "K")
    if "peak_temperature_C" in rep:
        exact = "peak_temperature_time_s" in rep
        x = rep["peak_temperature_time_s"] if exact else float(th.metrics.peak_temperature_time_s)
        _paper_point(ax[1], x, rep["peak_temperature_C"], "tab:red", exact_time=exact, text=f"peak {rep['peak_temperature_C']:g} °C")
        _paper_legend_entries(ax[1])
    for a in ax:
        a.legend(fontsize=6.5)
        a.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def gradients_uniformity(result, path, title="Temperature differences and uniformity coefficients", reported=None):
    """Paper Fig. 9: peak temperature with the radial and axial differences, and the radial
    and axial uniformity coefficients, over time. ``reported``: the paper's values."""
    th = result.thermal.history
    tm = result.thermal.metrics
    rep = reported or {}
    t = _a(result.history.time_s)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))

    def mark(a, key, time_key, color, our_time=None, label=None):
        if key not in rep:
            return
        exact = time_key is not None and time_key in rep
        x = rep[time_key] if exact else our_time
        if x is None:
            return
        _paper_point(a, x, rep[key], color, exact_time=exact, text=label or f"{rep[key]:g}")

    for a, key, label in ((ax[0, 0], "max_radial_delta_C", "radial"), (ax[0, 1], "max_axial_delta_C", "axial")):
        a.plot(t, _a(th.peak_temperature_C), label="peak temperature")
        a.plot(t, _a(getattr(th, key)), label=f"max − min along the {label} line")
        _distinguish(a, "K")
        a.set(xlabel="time [s]", ylabel="temperature [°C]", title=f"({'a' if label == 'radial' else 'b'}) temperature and {label} difference")
        mark(a, "peak_temperature_C", "peak_temperature_time_s", "C0", float(tm.peak_temperature_time_s))
        mark(a, "temperature_max_at_2s_C_approx", None, "C0", 2.0, f"≈{rep.get('temperature_max_at_2s_C_approx', 0):g} at 2 s")
        mark(a, "temperature_max_at_3s_C_approx", None, "C0", 3.0, f"≈{rep.get('temperature_max_at_3s_C_approx', 0):g} at 3 s")
        mark(a, key, key.replace("_C", "_time_s"), "C1", float(getattr(tm, key.replace("_C", "_time_s"))))
        _paper_legend_entries(a)
        a.legend(fontsize=7)
    ax[1, 0].plot(t, _a(th.uniformity_radial), label="ours")
    ax[1, 0].set(xlabel="time [s]", ylabel="U_T [-]", title="(c) radial uniformity coefficient (face row)")
    mark(ax[1, 0], "uniformity_radial_max", "uniformity_radial_max_time_s", "C0", float(tm.uniformity_radial_max_time_s))
    ax[1, 1].plot(t, _a(th.uniformity_axial), label="ours")
    ax[1, 1].set(xlabel="time [s]", ylabel="U_T [-]", title="(d) axial uniformity coefficient (node 398)")
    mark(ax[1, 1], "uniformity_axial_max", "uniformity_axial_max_time_s", "C0", float(tm.uniformity_axial_max_time_s))
    for a in ax[1]:
        if any(ln.get_gid() == PAPER_GID for ln in a.get_lines()):
            _paper_legend_entries(a)
            a.legend(fontsize=7)
    for a in ax.ravel():
        a.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def _strategy_panels(results: dict, panels, path, title, reported=None):
    """A 2 × 2 figure with one curve per strategy in each panel. ``panels``: four
    ``(series(result) -> array, ylabel, title, kind, paper)``; ``kind`` is "jerk",
    "torque" or None; ``paper`` is None or ``(value key by case, time key, our time(result),
    scale)`` for the paper's markers (value × scale, at the paper's time where it gives one,
    else at ours), drawn when ``reported`` (values by case) is given."""
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    for a, (series, ylabel, panel_title, kind, marks) in zip(ax.ravel(), panels):
        data = {name: _a(series(r)) for name, r in results.items()}
        for name, r in results.items():
            a.plot(_a(r.history.time_s), data[name], label=name, color=COLORS.get(name))
        _distinguish(a, ylabel.split("[")[-1].rstrip("]") if "[" in ylabel else "", keep_colors=True)
        a.set(xlabel="time [s]", ylabel=ylabel, title=panel_title)
        if reported and marks:
            value_keys, time_key, our_time, scale = marks
            for name, r in results.items():
                key = value_keys.get(name)
                if key is None or key not in reported.get(name, {}):
                    continue
                value = reported[name][key] * scale
                exact = time_key is not None and time_key in reported[name]
                x = reported[name][time_key] if exact else our_time(r)
                if kind == "jerk":
                    d = data[name]
                    value = (np.sign(d[np.argmax(np.abs(d))]) or 1.0) * value
                _paper_point(a, x, value, COLORS.get(name, "k"), exact_time=exact)
            _paper_legend_entries(a)
        if kind == "jerk":
            before, _ = _jerk_panel(a, _a(next(iter(results.values())).history.time_s), list(data.values()))
            _around_lockups(a, results, before)
        elif kind == "torque":
            _sci(a)
        if kind == "jerk":  # beside the panel: the markers reach its lower corners
            a.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        else:
            a.legend(fontsize=7, loc="best")
        a.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


LOCKUP_WINDOW_S = 0.3  # the jerk panel of Fig. 10 shows this much either side of the lock-ups


def _around_lockups(a, results, startup_peak):
    """The jerk panel of the strategy figure, narrowed to the lock-ups (each strategy's spike
    at its own time, apart from the others) without the markers along zero that had made
    the four curves a tangle; the start-up transient (t < 0.1 s) is left out of view and
    said so."""
    locks = [float(r.metrics.engagement_time_s) for r in results.values() if np.isfinite(float(r.metrics.engagement_time_s))]
    if not locks:
        return
    lo, hi = max(min(locks) - LOCKUP_WINDOW_S, 0.0), max(locks) + LOCKUP_WINDOW_S
    a.set_xlim(lo, hi)
    for ln in _data_lines(a):
        ln.set_marker("None")
        ln.set_linewidth(1.1)
    for t in a.texts:
        if t.get_text().startswith("shaded: start-up"):
            t.set_text(
                f"{lo:.2f}–{hi:.2f} s, around the lock-ups (dotted); the start-up transient\n"
                f"(t < {STARTUP_S * 1e3:.0f} ms, max |jerk| {startup_peak:.2g} rad/s³) is out of view"
            )
    for name, r in results.items():
        t_lock = float(r.metrics.engagement_time_s)
        if np.isfinite(t_lock):
            a.axvline(t_lock, color=COLORS.get(name, "k"), lw=0.6, ls=":", zorder=0)


def _time_of_absmax(field):
    return lambda r: _our_time(r.history.time_s, field(r))


def strategies_dynamics(results: dict, path, title="Loading strategies at 6000 r/min", reported=None):
    """Paper Fig. 10: pressure, fan speed, friction work and jerk for each strategy.
    ``reported``: the paper's values by case (``paper.REPORTED``) to mark W_f and jerk."""
    wf = {"linear": "friction_work_J", "sigmoid": "friction_work_J", "exponential": "friction_work_J", "quartic": "friction_work_J_approx"}
    jk = {"linear": "peak_jerk_rad_s3", "sigmoid": "peak_jerk_rad_s3", "exponential": "peak_jerk_rad_s3_approx", "quartic": "peak_jerk_rad_s3"}
    panels = (
        (lambda r: _a(r.history.pressure_Pa) / 1e6, "pressure [MPa]", "(a) engagement pressure", None, None),
        (lambda r: _a(r.history.speed_fan_rad_s) * RPM, "fan speed [r/min]", "(b) lift-fan speed", None, None),
        (
            lambda r: _a(r.history.friction_work_J) / 1e3,
            "W_f [kJ]",
            "(c) sliding friction work",
            None,
            (wf, "engagement_time_s", lambda r: float(r.metrics.engagement_time_s), 1e-3),
        ),
        (
            lambda r: r.history.jerk_rad_s3,
            "jerk [rad/s³]",
            "(d) jerk (1 ms speed sensor) around the lock-ups",
            "jerk",
            (jk, "peak_jerk_time_s", _time_of_absmax(lambda r: r.history.jerk_rad_s3), 1.0),
        ),
    )
    return _strategy_panels(results, panels, path, title, reported)


def strategies_thermal(results: dict, path, title="Thermal response of the loading strategies", reported=None):
    """Paper Fig. 11: peak temperature, axial difference, radial and axial uniformity.
    ``reported``: the paper's values by case to mark."""

    def same(key):
        return {c: key for c in COLORS}

    panels = (
        (
            lambda r: r.thermal.history.peak_temperature_C,
            "temperature [°C]",
            "(a) peak temperature",
            None,
            (same("peak_temperature_C"), "peak_temperature_time_s", lambda r: float(r.thermal.metrics.peak_temperature_time_s), 1.0),
        ),
        (
            lambda r: r.thermal.history.max_axial_delta_C,
            "temperature difference [°C]",
            "(b) max axial temperature difference",
            None,
            (same("max_axial_delta_C"), "max_axial_delta_time_s", lambda r: float(r.thermal.metrics.max_axial_delta_time_s), 1.0),
        ),
        (
            lambda r: r.thermal.history.uniformity_radial,
            "U_T [-]",
            "(c) radial uniformity coefficient",
            None,
            (same("uniformity_radial_max"), "uniformity_radial_max_time_s", lambda r: float(r.thermal.metrics.uniformity_radial_max_time_s), 1.0),
        ),
        (
            lambda r: r.thermal.history.uniformity_axial,
            "U_T [-]",
            "(d) axial uniformity coefficient",
            None,
            (same("uniformity_axial_max"), "uniformity_axial_max_time_s", lambda r: float(r.thermal.metrics.uniformity_axial_max_time_s), 1.0),
        ),
    )
    return _strategy_panels(results, panels, path, title, reported)


# name -> (panel label, scale, unit after scaling; None: clutchjax.sim.metric_table.metric_unit of the name)
SWEEP_LABELS = {
    "friction_work_J": ("friction work W_f", 1e-3, "kJ"),
    "peak_jerk_rad_s3": ("peak jerk (1 ms speed sensor)", 1.0, None),
    "engagement_time_s": ("engagement (lock-up) time", 1.0, None),
    "peak_temperature_C": ("peak temperature", 1.0, None),
    "max_axial_delta_C": ("max axial temperature difference", 1.0, None),
    "uniformity_axial_max": ("axial uniformity U_Tz, max", 1.0, None),
    "uniformity_radial_max": ("radial uniformity U_Tr, max", 1.0, None),
}


def sweep_label(key: str) -> str:
    """A metric's name for a figure, with its unit: "friction work W_f [kJ]"."""
    label, _, unit = SWEEP_LABELS.get(key, (key.replace("_", " "), 1.0, None))
    return f"{label} [{unit or metric_unit(key)}]"


def _honest_ylim(a, values, rel=MIN_REL_SPAN) -> tuple[float, str]:
    """y-limits that do not exaggerate small relative changes: from zero when the data are
    all of one sign (every sweep metric is), else spanning at least ± ``rel`` of the mean
    |value| about the data's middle. Returns (the data's spread in per cent of the mean
    |value|, a note saying which rule set the range)."""
    v = np.concatenate([np.ravel(np.asarray(x, float)) for x in values])
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), ""
    lo, hi = float(v.min()), float(v.max())
    mean = float(np.mean(np.abs(v)))
    spread = 100.0 * (hi - lo) / mean if mean > 0 else float("nan")
    if lo >= 0 and hi > 0:
        a.set_ylim(0.0, 1.08 * hi)
        return spread, "y-axis from 0"
    if hi <= 0 and lo < 0:
        a.set_ylim(1.08 * lo, 0.0)
        return spread, "y-axis to 0"
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo) * 1.08, rel * mean, 1e-12)
    a.set_ylim(mid - half, mid + half)
    return spread, f"y-range ≥ ±{rel * 100:.0f} % of the mean"


def sweep(result, path, title="Speed sweep", bands=None):
    """Metrics against the input speed (like the paper's Figures 12–13): friction work,
    peak jerk, peak temperature, axial difference, uniformity coefficients. Panels are
    named with units; each y-axis starts at zero (or, for data of both signs, spans at
    least ±10 % of the mean), and the panel states the data's spread, so that a change of
    a few per cent looks like one."""
    speed = np.asarray(result.samples["engine.speed_rpm"])
    m = result.metrics
    has_thermal = "peak_temperature_C" in m
    keys = ["friction_work_J", "peak_jerk_rad_s3", "engagement_time_s"]
    if has_thermal:
        keys += ["peak_temperature_C", "max_axial_delta_C", "uniformity_axial_max"]
    cols = 3
    banded = [k for k in keys if bands is not None and k in bands]
    rows = int(np.ceil(len(keys) / cols))
    band_rows = int(np.ceil(len(banded) / cols))
    fig, ax = plt.subplots(rows + band_rows, cols, figsize=(13, 3.9 * (rows + band_rows)), squeeze=False)
    for a, key in zip(ax[rows:].ravel(), banded):
        _relative_band(a, speed, np.asarray(m[key]), bands[key], SWEEP_LABELS[key][0])
    for a in ax[rows:].ravel()[len(banded) :]:
        a.axis("off")
    for a, key in zip(ax[:rows].ravel(), keys):
        label, scale, _ = SWEEP_LABELS[key]
        series = [(key, np.asarray(m[key]) * scale, "o-")]
        if key == "uniformity_axial_max" and "uniformity_radial_max" in m:
            series.append(("uniformity_radial_max", np.asarray(m["uniformity_radial_max"]), "s--"))
        for k, y, style in series:
            a.plot(speed, y, style, label=SWEEP_LABELS[k][0])
        if bands is not None and key in bands:
            b = bands[key]
            if "p5" in b:
                a.fill_between(speed, np.asarray(b["p5"]) * scale, np.asarray(b["p95"]) * scale, alpha=0.25, label="5–95 % of posterior draws")
            lin = 1.645 * np.asarray(b["std_linear"]) * scale
            a.plot(speed, series[0][1] - lin, "k:", lw=1, label="± 1.645 σ linearised")
            a.plot(speed, series[0][1] + lin, "k:", lw=1)
            a.legend(fontsize=7)
            width = (np.asarray(b["p95"]) - np.asarray(b["p5"])) / 2 if "p5" in b else 1.645 * np.asarray(b["std_linear"])
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = np.nanmax(np.abs(width / np.asarray(m[key])))
            label = f"{label}; 90 % band up to ±{100 * rel:.2g} %"
        if len(series) > 1:
            a.legend(fontsize=8)
            label = "uniformity coefficients U_T, max"
        extra = [np.asarray(bands[key][q]) * scale for q in ("p5", "p95") if q in bands[key]] if bands is not None and key in bands else []
        spread, rule = _honest_ylim(a, [y for _, y, _ in series] + extra)
        finite = np.abs(series[0][1])[np.isfinite(series[0][1])]  # a speed that never locks has NaN lock-up metrics
        if key == "peak_jerk_rad_s3" or (finite.size and finite.max() >= 1e4):
            _sci(a)
        a.set(xlabel="input speed [r/min]", ylabel=sweep_label(key) if len(series) == 1 else "U_T [-]")
        a.set_title(f"{label}\nspread {spread:.1f} % of the mean; {rule}", fontsize=10)
        a.grid(alpha=0.3)
    for a in ax[:rows].ravel()[len(keys) :]:
        a.axis("off")
    fig.suptitle(title)
    return _save(fig, path)


def _relative_band(a, speed, value, band, label):
    """One metric's posterior band relative to the fitted set's value, in per cent, on an
    axis about 0: on the metric's own axis, from 0, a band of ±2 % is a line's width."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if "p5" in band:
            a.fill_between(
                speed, 100 * (np.asarray(band["p5"]) / value - 1), 100 * (np.asarray(band["p95"]) / value - 1), alpha=0.25, label="5–95 % of posterior draws"
            )
        lin = 100 * 1.645 * np.asarray(band["std_linear"]) / np.abs(value)
    a.plot(speed, -lin, "k:", lw=1, label="± 1.645 σ linearised")
    a.plot(speed, lin, "k:", lw=1)
    a.axhline(0.0, color="C0", lw=1.2, label="the fitted set")
    a.set(xlabel="input speed [r/min]", ylabel="relative to the fitted set [%]")
    a.set_title(f"{label}: its 90 % band, relative", fontsize=10)
    a.grid(alpha=0.3)
    a.legend(fontsize=7)
