"""Figures of a duty cycle (:class:`~clutchjax.studies.cycle.CycleResult`): what the disc's
temperature does over the whole cycle, how the engagements compare with each other, and
how far the faces have worn.

- :func:`temperature_envelope` (``cycle_temperature.png``): the disc's hottest node, its
  heat-capacity-weighted mean and its coldest node against the cycle's time, the phases
  shaded by kind, each engagement's peak marked; below it the speeds of the two sides and
  the pressure. This is the figure for the thermal question of a cycle: does the disc cool
  back down in the coasts, or does each engagement start hotter than the one before
  (ratcheting towards fade and material limits)? The hottest node is the face temperature
  that sets μ(T) and the material limit; the mean is the stored heat the coasts have to
  remove; the spread between hottest and coldest is the gradient that distorts the disc.
  Coasts last minutes and engagements a second or two, so when the cycle is more than ten
  times longer than its pressed time (engage, hold, release) the linear overview gets two
  rows of small zoomed axes, one column per engagement (at most six: temperatures above,
  speeds and pressure below), each on its own linear time axis from the engagement's
  start: the overview shows the cool-down between engagements, the zooms the heating and
  the lock-up. (No log or symlog time axis: it would distort the cool-down curves.)
- :func:`engagements` (``cycle_engagements.png``): per engagement, the lock-up time, the
  friction work and the disc's hottest node at the start and at its peak. Fade shows up
  here as a lock-up time and a friction work that grow from one engagement to the next,
  and insufficient cooling as a start temperature that does.
- :func:`wear_profile` (``cycle_wear.png``): the wear depth of each friction face against
  radius after each engagement, deepest at the outer radius (the energy wear law, depth
  ∝ r, :mod:`clutchjax.model.wear`), with the wear limit and the engagements it allows in the
  title: the service-life side of the cycle.

:func:`write_cycle_figures` writes all three. Every function writes one PNG atomically (a
temporary file, then a rename) and returns its path; matplotlib runs with the
non-interactive Agg backend. The arrays of the result may be jax arrays.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from ..io.files import atomic_save_figure  # noqa: E402

__all__ = ["temperature_envelope", "engagements", "wear_profile", "write_cycle_figures", "PHASE_COLORS"]

RPM = 30.0 / np.pi
# the codes of clutchjax.studies.cycle.KIND_CODES (not imported: this module needs only matplotlib and numpy)
_KINDS = {0: "engage", 1: "hold", 2: "release", 3: "coast"}
PHASE_COLORS = {"engage": "#fbd9d5", "hold": "#fcebcb", "release": "#dcefd6", "coast": "#eef3f8"}
_ZOOM_RATIO = 10.0  # zoom on the engagements when the cycle is longer than this × its pressed time
_MAX_ZOOMS = 6  # at most this many zoomed engagements (evenly chosen, first and last included)
_MAX_LABELLED = 8  # engagements up to which the bars and markers carry their values


def _save(fig, path) -> Path:
    return atomic_save_figure(fig, path, dpi=120)


def _a(x):
    return np.asarray(x, dtype=float)


def _phases(result) -> dict:
    p = result.phases
    return {
        "kind": np.rint(_a(p.kind_code)).astype(int),
        "start": _a(p.start_time_s),
        "duration": _a(p.duration_s),
    }


def _groups(kinds) -> list[list[int]]:
    """The phases of each engagement: an engage phase and the holds and releases that follow
    it (up to the next engage or coast)."""
    groups = []
    for i, k in enumerate(kinds):
        if _KINDS.get(int(k)) == "engage":
            groups.append([i])
        elif _KINDS.get(int(k)) in ("hold", "release") and groups and groups[-1][-1] == i - 1:
            groups[-1].append(i)
    return groups


def _shade(ax, ph, t_lo=-np.inf, t_hi=np.inf, t0=0.0):
    """Shade the phases by kind between ``t_lo`` and ``t_hi`` (cycle time [s]), drawn at
    times from ``t0``."""
    for kind, start, duration in zip(ph["kind"], ph["start"], ph["duration"]):
        a, b = max(start, t_lo), min(start + duration, t_hi)
        if b > a:
            ax.axvspan(a - t0, b - t0, color=PHASE_COLORS[_KINDS[int(kind)]], lw=0, zorder=0)


def _shading_legend(kinds):
    present = [_KINDS[int(k)] for k in sorted(set(int(k) for k in kinds))]
    return [Patch(color=PHASE_COLORS[k], label=k) for k in present]


def _has_field(result) -> bool:
    return bool(np.any(np.isfinite(_a(result.history.max_temperature_C))))


def _no_field(ax):
    ax.text(
        0.5,
        0.5,
        "no disc temperatures: the run had\nno temperature field (SimConfig.thermal = False)",
        ha="center",
        va="center",
        transform=ax.transAxes,
        color="0.35",
    )
    ax.set_yticks([])


def _peaks(result, ph, groups):
    """(time from the cycle's start [s], temperature [°C]) of each engagement's hottest
    moment: the phase of the group with the highest ``peak_temperature_C``."""
    peak = _a(result.phases.peak_temperature_C)
    at = _a(result.phases.peak_temperature_time_s)
    out = []
    for g in groups:
        vals = peak[g]
        if not np.any(np.isfinite(vals)):
            out.append((np.nan, np.nan))
            continue
        i = g[int(np.nanargmax(vals))]
        out.append((ph["start"][i] + at[i], peak[i]))
    return np.array(out).reshape(-1, 2)


def _plot_temperatures(ax, t, h):
    hot, mean, cold = _a(h.max_temperature_C), _a(h.mean_temperature_C), _a(h.min_temperature_C)
    ax.fill_between(t, cold, hot, color="tab:red", alpha=0.12, lw=0, label="coldest–hottest band")
    ax.plot(t, hot, color="tab:red", lw=1.3, label="hottest node")
    ax.plot(t, mean, color="k", lw=1.1, label="mean (heat-capacity weighted)")
    ax.plot(t, cold, color="tab:blue", lw=1.1, label="coldest node")


def _plot_speeds(ax, t, h, lw=1.2):
    ax.plot(t, _a(h.speed_driving_rad_s) * RPM, color="tab:blue", lw=lw, label="driving discs")
    ax.plot(t, _a(h.speed_driven_rad_s) * RPM, color="tab:orange", lw=lw * 1.8, label="driven discs")
    ax.plot(t, _a(h.speed_fan_rad_s) * RPM, color="darkgreen", lw=lw * 0.9, ls=(0, (2, 2)), label="lift fan")
    twin = ax.twinx()
    twin.plot(t, _a(h.pressure_Pa) / 1e6, color="k", lw=lw * 0.9, ls="--", label="pressure")
    return twin


def _pick(n, most):
    if n <= most:
        return list(range(n))
    return sorted(set(np.linspace(0, n - 1, most).round().astype(int).tolist()))


def temperature_envelope(result, path) -> Path:
    """The disc's hottest node, heat-capacity-weighted mean and coldest node [°C] over the
    whole cycle (the band between hottest and coldest filled), the phases shaded by kind and
    each engagement's peak marked with a dot and its value; below, the speeds of the driving
    discs, the driven discs and the lift fan [r/min] and the pressure [MPa, right axis],
    on the same linear time axis [s].

    The time axis stays linear (a log or symlog axis would distort the cool-down curves).
    When the cycle is more than 10× longer than its pressed time (engage + hold + release),
    two further rows of small axes zoom on each engagement (at most six, evenly chosen with
    the first and the last), from 5 % before its engage phase to 5 % after its last release:
    temperatures above, speeds and pressure below, the time from the engagement's start [s].
    Without the temperature field the temperature axes say so.
    """
    h = result.history
    t = _a(h.time_s)
    ph = _phases(result)
    groups = _groups(ph["kind"])
    field = _has_field(result)
    t_end = float(ph["start"][-1] + ph["duration"][-1]) if len(ph["start"]) else float(t[-1])
    pressed = float(np.sum(ph["duration"][ph["kind"] != 3]))
    zoom = _pick(len(groups), _MAX_ZOOMS) if (groups and t_end > _ZOOM_RATIO * pressed) else []
    fig, top, bottom, zgs = _envelope_figure(field, len(zoom))

    for ax in (top, bottom):
        _shade(ax, ph)
        ax.grid(alpha=0.3)
    peaks = _peaks(result, ph, groups)
    _overview_temperatures(top, t, h, ph, peaks, field)
    _overview_speeds(bottom, t, h, t_end)
    if zoom:
        for col, k in enumerate(zoom):
            _zoom_engagement(fig, zgs, col, len(zoom), k, t, h, ph, groups[k], peaks[k], field)
        shown = "all engagements" if len(zoom) == len(groups) else f"engagements {', '.join(str(k + 1) for k in zoom)} of {len(groups)}"
        fig.supxlabel(f"(c) zoomed: {shown} (engage, hold and release; the cycle is {t_end / pressed:.0f}× its pressed time)", fontsize=9)
    fig.suptitle(f"Duty cycle: {len(groups)} engagement{'s' if len(groups) != 1 else ''} in {t_end:.1f} s")
    return _save(fig, path)


def _envelope_figure(field: bool, n_zoom: int):
    """The figure of :func:`temperature_envelope`: ``(fig, top, bottom, zgs)``, the
    temperature axes over the speed axes (sharing the time axis) and, with ``n_zoom``
    zoomed engagements, the nested grid of their rows and columns below (else None)."""
    zoom_rows = ([1.9, 1.6] if field else [1.6]) if n_zoom else []
    rows = [3.0 if field else 1.0, 2.2] + ([sum(zoom_rows) + 0.3] if n_zoom else [])
    fig = plt.figure(figsize=(13, 1.2 * sum(rows) + 0.8))
    gs = fig.add_gridspec(len(rows), 1, height_ratios=rows)
    top = fig.add_subplot(gs[0])
    bottom = fig.add_subplot(gs[1], sharex=top)
    zgs = None
    if n_zoom:
        # nested, so that tight_layout spaces the three blocks and the zoom rows stay close
        zgs = gs[2].subgridspec(len(zoom_rows), n_zoom, height_ratios=zoom_rows, hspace=0.12, wspace=0.3)
    return fig, top, bottom, zgs


def _overview_temperatures(top, t, h, ph, peaks, field: bool) -> None:
    """Panel (a) of :func:`temperature_envelope`: the hottest node, the mean and the coldest
    node over the cycle with each engagement's peak marked (labelled up to 12 engagements),
    or a note that the run had no temperature field; the legend of the phase shading."""
    if field:
        _plot_temperatures(top, t, h)
        ok = np.isfinite(peaks[:, 1])
        top.plot(peaks[ok, 0], peaks[ok, 1], "o", color="darkred", ms=5, zorder=5, label="engagement peak")
        if len(peaks) <= 12:
            for k, (tp, Tp) in enumerate(peaks, 1):
                if np.isfinite(Tp):
                    top.annotate(f"{k}: {Tp:.0f} °C", (tp, Tp), xytext=(4, 4), textcoords="offset points", fontsize=7, color="darkred")
        lo, hi = np.nanmin(_a(h.min_temperature_C)), np.nanmax(np.r_[_a(h.max_temperature_C), peaks[:, 1]])
        top.set_ylim(lo - 0.04 * (hi - lo), hi + 0.3 * (hi - lo))
        top.set_ylabel("disc temperature [°C]")
        lines = top.legend(loc="upper left", fontsize=7, ncol=2)
        top.add_artist(lines)
    else:
        _no_field(top)
    top.legend(handles=_shading_legend(ph["kind"]), loc="upper right", fontsize=7, title="phases (shading)", title_fontsize=7, ncol=4)
    top.set_title("(a) disc temperature over the cycle: hottest node, mean and coldest node")
    plt.setp(top.get_xticklabels(), visible=False)


def _overview_speeds(bottom, t, h, t_end: float) -> None:
    """Panel (b) of :func:`temperature_envelope`: the speeds and, on the right axis, the
    pressure over the whole cycle."""
    twin = _plot_speeds(bottom, t, h)
    bottom.set(xlabel="time in the cycle [s]", ylabel="speed [r/min]", title="(b) speeds and engagement pressure")
    bottom.set_xlim(0.0, t_end)
    # from 0, unless a speed dips below it (the driven discs ring back through 0 at a release)
    lowest = min([float(np.nanmin(ln.get_ydata())) for ln in bottom.get_lines() if len(ln.get_ydata())] + [0.0])
    bottom.set_ylim(bottom=lowest - 0.02 * abs(bottom.get_ylim()[1]) if lowest < 0 else 0.0)
    twin.set_ylabel("pressure [MPa]")
    twin.set_ylim(bottom=0.0)
    handles = bottom.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    bottom.legend(handles=handles, loc="center right", fontsize=7)


def _zoom_engagement(fig, zgs, col: int, n_zoom: int, k: int, t, h, ph, g, peak, field: bool) -> None:
    """Column ``col`` of the zoom rows of :func:`temperature_envelope`: engagement ``k``
    (its phases ``g``, its ``peak`` (time, temperature)) from 5 % before its engage phase to
    5 % after its last release, on a time axis from its start: the temperatures (with the
    field) above the speeds and pressure."""
    g0 = float(ph["start"][g[0]])
    g1 = float(ph["start"][g[-1]] + ph["duration"][g[-1]])
    pad = 0.05 * (g1 - g0)
    lo_t, hi_t = g0 - pad, g1 + pad
    sel = (t >= lo_t) & (t <= hi_t)
    ts = t[sel] - g0
    sub = _Rows(h, sel)
    axes = []
    if field:
        za = fig.add_subplot(zgs[0, col])
        _shade(za, ph, lo_t, hi_t, g0)
        _plot_temperatures(za, ts, sub)
        tp, Tp = peak
        if np.isfinite(Tp):
            za.plot([tp - g0], [Tp], "o", color="darkred", ms=4, zorder=5)
        za.set_title(f"engagement {k + 1} (from t = {g0:.1f} s)", fontsize=8)
        za.set_ylabel("temperature [°C]" if col == 0 else "", fontsize=8)
        plt.setp(za.get_xticklabels(), visible=False)
        axes.append(za)
    zb = fig.add_subplot(zgs[-1, col], sharex=axes[0] if axes else None)
    _shade(zb, ph, lo_t, hi_t, g0)
    zt = _plot_speeds(zb, ts, sub, lw=1.0)
    zb.set_ylim(bottom=0.0)
    zt.set_ylim(bottom=0.0)
    zb.set_xlim(-pad, g1 - g0 + pad)
    zb.set_xlabel("time from engage start [s]", fontsize=8)
    zb.set_ylabel("speed [r/min]" if col == 0 else "", fontsize=8)
    zt.set_ylabel("pressure [MPa]" if col == n_zoom - 1 else "", fontsize=8)
    if not field:
        zb.set_title(f"engagement {k + 1} (from t = {g0:.1f} s)", fontsize=8)
    axes.append(zb)
    for a in (*axes, zt):
        a.tick_params(labelsize=7)
    for a in axes:
        a.grid(alpha=0.3)


class _Rows:
    """The rows ``sel`` of a history's arrays (attribute access like the history)."""

    def __init__(self, h, sel):
        self._h, self._sel = h, sel

    def __getattr__(self, name):
        return _a(getattr(self._h, name))[self._sel]


def engagements(result, path) -> Path:
    """Per engagement (the engage phases, numbered 1..n), three panels: (a) the lock-up time
    from the engage phase's start [s] (an engagement not locked by the end of its engage
    phase is a red × at the phase's length, marked 'not locked'; the grey dashes are the
    phase lengths); (b) the friction work W_f [kJ] of the engage phase, with what its hold
    and release added stacked on top; (c) the disc's hottest node at the engagement's start
    and its peak over the engagement (engage, hold and release) [°C]."""
    ph = _phases(result)
    p = result.phases
    groups = _groups(ph["kind"])
    n = len(groups)
    k = np.arange(1, n + 1)
    first = np.array([g[0] for g in groups], dtype=int)
    lock = _a(p.engagement_time_s)[first] if n else np.zeros(0)
    length = ph["duration"][first] if n else np.zeros(0)
    work = _a(p.friction_work_J)
    w_engage = work[first] / 1e3 if n else np.zeros(0)
    w_after = np.array([np.sum(work[g[1:]]) for g in groups]) / 1e3 if n else np.zeros(0)
    peak_T = _a(p.peak_temperature_C)
    t_start = _a(p.start_temperature_max_C)[first] if n else np.zeros(0)
    t_peak = np.array([np.nanmax(peak_T[g]) if np.any(np.isfinite(peak_T[g])) else np.nan for g in groups])

    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    a = ax[0]
    locked = np.isfinite(lock)
    a.bar(k[locked], lock[locked], width=0.6, color="tab:blue", label="lock-up time")
    a.plot(k, length, "_", color="0.4", ms=22, mew=1.5, label="engage phase length")
    if np.any(~locked):
        a.plot(k[~locked], length[~locked], "x", color="tab:red", ms=10, mew=2, label="not locked")
        for kk, ll in zip(k[~locked], length[~locked]):
            a.annotate("not locked", (kk, ll), xytext=(0, 8), textcoords="offset points", ha="center", fontsize=7, color="tab:red")
    label = n <= _MAX_LABELLED
    for kk, v in zip(k[locked] if label else [], lock[locked]):
        a.annotate(f"{v:.3g} s", (kk, v), xytext=(0, 2), textcoords="offset points", ha="center", fontsize=7)
    a.set(xlabel="engagement", ylabel="lock-up time [s]", title="(a) lock-up time from the engage start")
    a.set_ylim(0.0, 1.4 * max(np.nanmax(length) if n else 1.0, np.nanmax(lock) if np.any(locked) else 0.0))
    a.legend(fontsize=7, loc="upper center", ncol=3)

    a = ax[1]
    a.bar(k, w_engage, width=0.6, color="tab:orange", label="engage phase")
    a.bar(k, w_after, width=0.6, bottom=w_engage, color="tab:olive", label="its hold and release")
    after = np.any(w_after >= 0.005)
    for kk, we, wa in zip(k if label else [], w_engage, w_after):
        text = f"{we:.1f} + {wa:.2f}" if after else f"{we:.1f}"
        a.annotate(text, (kk, we + wa), xytext=(0, 2), textcoords="offset points", ha="center", fontsize=7)
    a.set(xlabel="engagement", ylabel="friction work W_f [kJ]", title="(b) sliding friction work" + (" (engage + hold/release)" if after and label else ""))
    a.set_ylim(0.0, 1.3 * max(float(np.max(w_engage + w_after)) if n else 1.0, 1e-9))
    a.legend(fontsize=7, loc="upper center", ncol=2)

    a = ax[2]
    if np.any(np.isfinite(t_peak)):
        for kk, lo_, hi_ in zip(k, t_start, t_peak):
            a.plot([kk, kk], [lo_, hi_], color="0.75", lw=3, zorder=1)
        a.plot(k, t_start, "o-", color="tab:blue", label="at the start (hottest node)")
        a.plot(k, t_peak, "s-", color="tab:red", label="peak during the engagement")
        for kk, v0, v in zip(k if label else [], t_start, t_peak):
            a.annotate(f"{v:.0f}", (kk, v), xytext=(6, 0), textcoords="offset points", va="center", fontsize=7, color="tab:red")
            a.annotate(f"{v0:.0f}", (kk, v0), xytext=(6, 0), textcoords="offset points", va="center", fontsize=7, color="tab:blue")
        lo, hi = np.nanmin(t_start), np.nanmax(t_peak)
        a.set_ylim(lo - 0.05 * (hi - lo), hi + 0.3 * (hi - lo))
        a.legend(fontsize=7, loc="upper center", ncol=2)
        a.set_ylabel("disc temperature [°C]")
    else:
        _no_field(a)
    a.set(xlabel="engagement", title="(c) disc temperature, start and peak")
    for a in ax:
        if n <= 20:
            a.set_xticks(k)
        else:
            a.xaxis.set_major_locator(MaxNLocator(integer=True))
        a.set_xlim(0.4, n + 0.6)
        a.grid(alpha=0.3, axis="y")
    fig.suptitle(f"The {n} engagement{'s' if n != 1 else ''} of the cycle")
    return _save(fig, path)


def wear_profile(result, path, wear_limit_m) -> Path:
    """The wear depth of each friction face [µm] against radius [mm] after each engagement.

    The profile's shape is fixed (depth ∝ r, :mod:`clutchjax.model.wear`), so the profile after
    engagement k is ``result.wear_depth_m`` scaled to the depth at the outer radius at that
    point: the wear the faces had when the cycle started plus the cumulative
    ``phases.wear_depth_max_m`` up to the phase before the next engage phase (or the end).
    The title gives ``wear_limit_m`` [m] and ``result.engagements_to_wear_limit``."""
    ph = _phases(result)
    r = _a(result.wear_r_m) * 1e3
    final = _a(result.wear_depth_m)
    per_phase = np.nan_to_num(_a(result.phases.wear_depth_max_m))
    cum = np.cumsum(per_phase)
    engage_idx = [g[0] for g in _groups(ph["kind"])]
    n = len(engage_idx)
    ends = [j - 1 for j in engage_idx[1:]] + [len(per_phase) - 1]
    outer = float(final[-1]) if final.size else 0.0
    before = max(outer - (float(cum[-1]) if cum.size else 0.0), 0.0)  # wear the faces started the cycle with
    depth_at = [before + float(cum[e]) for e in ends] if n else []
    limit = float(wear_limit_m)
    left = np.asarray(result.engagements_to_wear_limit).item()

    fig, ax = plt.subplots(figsize=(8, 5))
    if outer > 0:
        cmap = ListedColormap(plt.get_cmap("viridis")(np.linspace(0.0, 0.85, 256)))  # without the pale yellow end
        if before > 0:
            ax.plot(r, final * before / outer, color="0.5", ls="--", label=f"before the cycle ({before * 1e6:.3g} µm at r₂)")
        norm = plt.Normalize(1, max(n, 2))
        for k, d in enumerate(depth_at):
            color = cmap(norm(k + 1))
            label = f"after engagement {k + 1}: {d * 1e6:.3g} µm at r₂ ({100 * d / limit:.2g} % of the limit)" if n <= 12 else None
            ax.plot(r, final * d / outer * 1e6, color=color, lw=1.5, label=label)
        if n > 12:
            sm = plt.cm.ScalarMappable(cmap=cmap, norm=norm)
            fig.colorbar(sm, ax=ax, label="after engagement")
        else:
            ax.legend(fontsize=8, loc="upper left")
        ax.set_ylim(bottom=0.0)
    else:
        ax.text(0.5, 0.5, "no wear in this cycle", ha="center", va="center", transform=ax.transAxes, color="0.35")
    ax.set(xlabel="radius r [mm]", ylabel="wear depth of each face [µm]")
    if r.size:
        ax.set_xlim(r[0], r[-1])
    ax.grid(alpha=0.3)
    if np.isfinite(left) and left > 0:
        mean = float(cum[-1]) / max(n, 1)  # what result.engagements_to_wear_limit divides the limit by
        reach = f"reached after {left:,.0f} engagements from new faces\n(at this cycle's mean wear, {mean * 1e6:.3g} µm per engagement at r₂)"
    else:
        reach = "no wear: the limit is never reached"
    ax.set_title(f"Wear of each friction face after each engagement\nwear limit {limit * 1e6:g} µm per face; {reach}", fontsize=10)
    return _save(fig, path)


def write_cycle_figures(result, out_dir, wear_limit_m) -> list[Path]:
    """The three figures of a cycle in ``out_dir``: ``cycle_temperature.png``
    (:func:`temperature_envelope`), ``cycle_engagements.png`` (:func:`engagements`) and
    ``cycle_wear.png`` (:func:`wear_profile`, with ``wear_limit_m`` [m])."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        temperature_envelope(result, out / "cycle_temperature.png"),
        engagements(result, out / "cycle_engagements.png"),
        wear_profile(result, out / "cycle_wear.png", wear_limit_m),
    ]
