"""Figures of a sensitivity study: elasticity bars, Sobol' indices with their intervals, and
the indices against the number of base samples.

Every function writes one PNG atomically (:func:`clutchjax.io.files.atomic_save_figure`) and
returns its path. matplotlib runs with the non-interactive Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..io.files import atomic_save_figure  # noqa: E402

__all__ = ["elasticity_bars", "sobol_bars", "sobol_convergence"]

TOP_CONVERGENCE = 5  # parameters per panel of sobol_convergence: the ones with the largest totals
_YLIM = (-0.5, 1.5)  # indices lie in [0, 1]; estimates far outside are clipped on the plots (their intervals show it)


def _save(fig, path) -> Path:
    return fig if path is None else atomic_save_figure(fig, path, dpi=120)


def _mark_clipped(a, values, positions, color, vertical=False):
    """An estimate beyond the axis is drawn at its edge and labelled with its value, so that
    no point lies off the axes unmarked (μ_s's total index of 3.56 had ended at 1.5)."""
    for v, p in zip(np.asarray(values, dtype=float), positions):
        if np.isfinite(v) and not _YLIM[0] <= v <= _YLIM[1]:
            edge = _YLIM[1] if v > _YLIM[1] else _YLIM[0]
            text = f"{v:.2f} {'▲' if vertical else '▶'}" if v > 0 else f"{'▼' if vertical else '◀'} {v:.2f}"
            xy = (p, edge) if vertical else (edge, p)
            a.annotate(
                text,
                xy,
                ha="right" if v > 0 and not vertical else "left" if not vertical else "center",
                va="center" if not vertical else ("top" if v > 0 else "bottom"),
                fontsize=7,
                color=color,
                fontweight="bold",
            )


def elasticity_bars(table: dict, path, title="Elasticities ∂ln(metric)/∂ln(parameter)", top=12) -> Path:
    """One horizontal bar chart per metric of ``table`` ({metric: {parameter: elasticity}}),
    the ``top`` largest |elasticities| (negative ones red)."""
    metrics = list(table)
    fig, ax = plt.subplots(1, len(metrics), figsize=(4.6 * len(metrics), 5.2), squeeze=False)
    for a, name in zip(ax.ravel(), metrics):
        items = sorted(table[name].items(), key=lambda kv: -abs(kv[1]))[:top][::-1]
        a.barh([k for k, _ in items], [v for _, v in items], color=["tab:red" if v < 0 else "tab:blue" for _, v in items])
        a.axvline(0, color="k", lw=0.6)
        a.set(title=name, xlabel="elasticity [-]")
        a.tick_params(axis="y", labelsize=7)
        a.grid(alpha=0.3, axis="x")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _errors(values, ci):
    """Asymmetric error bars (2, d) from values and [lo, hi] intervals (never negative)."""
    v = np.asarray(values, dtype=float)
    ci = np.asarray(ci, dtype=float).reshape(-1, 2)
    return np.vstack([np.clip(v - ci[:, 0], 0, None), np.clip(ci[:, 1] - v, 0, None)])


def sobol_bars(study: dict, path, title=None) -> Path:
    """First-order and total Sobol' indices of each metric of a :func:`~clutchjax.studies.sensitivity.sobol_study`,
    with their bootstrap intervals as error bars; an estimate beyond the axis ([-0.5, 1.5]:
    indices lie in [0, 1]) ends at its edge with its value written there. ``path=None``
    returns the Figure."""
    names = list(study["metrics"])
    params = study["parameters"]
    y = np.arange(len(params))
    fig, ax = plt.subplots(1, len(names), figsize=(4.6 * len(names), 1.2 + 0.45 * len(params) + 1.5), squeeze=False, sharey=True)
    level = f"{100 * study.get('confidence', 0.95):g} %"
    for a, name in zip(ax.ravel(), names):
        s = study["metrics"][name]
        for off, kind, color, label in ((-0.18, "first", "tab:blue", "first order S_i"), (0.18, "total", "tab:orange", "total ST_i")):
            v = np.asarray(s[kind], dtype=float)
            shown = np.clip(v, *_YLIM)
            a.barh(y + off, shown, height=0.36, color=color, label=label)
            if f"{kind}_ci" in s:  # the interval as far as the axis goes, about the bar as drawn
                a.errorbar(shown, y + off, xerr=_errors(shown, np.clip(s[f"{kind}_ci"], *_YLIM)), fmt="none", ecolor="k", elinewidth=0.8, capsize=2)
            _mark_clipped(a, v, y + off, "k")
        a.axvline(0, color="k", lw=0.6)
        a.axvline(1, color="k", lw=0.4, ls=":")
        a.set(title=name, xlabel="Sobol' index [-]", xlim=_YLIM)
        a.set_yticks(y, params)
        a.tick_params(axis="y", labelsize=7)
        a.invert_yaxis()
        a.grid(alpha=0.3, axis="x")
    ax.ravel()[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(title or f"Sobol' indices, N = {study['n']} base samples ({study['runs']} runs), bars: {level} bootstrap intervals")
    fig.tight_layout()
    return _save(fig, path)


def sobol_convergence(study: dict, path, title="Sobol' indices against the number of base samples") -> Path:
    """Total (solid) and first-order (dashed) indices of each metric against N, with their
    bootstrap intervals as bands (for the totals) and bars (for the first-order indices).
    The estimates at N/2, N/4, ... are powers of two, so even a small study shows several.
    Each panel shows the :data:`TOP_CONVERGENCE` parameters with the largest final totals
    (all of them had overlapped into a blur). ``path=None`` returns the Figure."""
    names = list(study["metrics"])
    fig, ax = plt.subplots(1, len(names), figsize=(4.6 * len(names), 4.2), squeeze=False, sharey=True)
    for a, name in zip(ax.ravel(), names):
        conv = study["metrics"][name]["convergence"]
        ns = sorted(int(k) for k in conv)
        entry = {m: conv[m] if m in conv else conv[str(m)] for m in ns}
        final = np.nan_to_num(np.asarray(entry[ns[-1]]["total"], dtype=float), nan=-np.inf)
        for rank, j in enumerate(np.argsort(-final)[:TOP_CONVERGENCE]):  # the largest totals: more overlapped into a blur
            p, color = study["parameters"][j], f"C{rank}"
            total = np.array([entry[m]["total"][j] for m in ns], dtype=float)
            first = np.array([entry[m]["first"][j] for m in ns], dtype=float)
            a.plot(ns, np.clip(total, *_YLIM), "-o", ms=3, color=color, label=p)
            a.plot(ns, np.clip(first, *_YLIM), "--s", ms=2.5, color=color, lw=0.9)
            _mark_clipped(a, total[-1:], ns[-1:], color, vertical=True)
            if "total_ci" in entry[ns[-1]]:
                ci = np.array([entry[m]["total_ci"][j] for m in ns], dtype=float)
                a.fill_between(ns, np.clip(ci[:, 0], *_YLIM), np.clip(ci[:, 1], *_YLIM), color=color, alpha=0.15, lw=0)
        a.axhline(0, color="k", lw=0.5)
        a.axhline(1, color="k", lw=0.4, ls=":")
        a.set(xscale="log", xlabel="base samples N", title=name, ylim=_YLIM, xlim=(ns[0] / 1.4, ns[-1] * 1.4))
        a.set_xticks(ns, [str(m) for m in ns])
        a.minorticks_off()
        a.grid(alpha=0.3)
    ax.ravel()[0].set_ylabel("index [-]")
    ax.ravel()[0].legend(fontsize=6)
    shown = min(TOP_CONVERGENCE, len(study["parameters"]))
    fig.suptitle(f"{title}: the {shown} largest total indices of {len(study['parameters'])} (solid: total, band: its interval; dashed: first order)")
    fig.tight_layout()
    return _save(fig, path)
