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

_YLIM = (-0.5, 1.5)  # indices lie in [0, 1]; estimates far outside are clipped on the plots (their intervals show it)


def _save(fig, path) -> Path:
    return atomic_save_figure(fig, path, dpi=120)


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
    with their bootstrap intervals as error bars."""
    names = list(study["metrics"])
    params = study["parameters"]
    y = np.arange(len(params))
    fig, ax = plt.subplots(1, len(names), figsize=(4.6 * len(names), 1.2 + 0.45 * len(params) + 1.5), squeeze=False, sharey=True)
    level = f"{100 * study.get('confidence', 0.95):g} %"
    for a, name in zip(ax.ravel(), names):
        s = study["metrics"][name]
        for off, kind, color, label in ((-0.18, "first", "tab:blue", "first order S_i"), (0.18, "total", "tab:orange", "total ST_i")):
            v = np.asarray(s[kind], dtype=float)
            a.barh(y + off, np.clip(v, *_YLIM), height=0.36, color=color, label=label)
            if f"{kind}_ci" in s:
                a.errorbar(np.clip(v, *_YLIM), y + off, xerr=_errors(v, s[f"{kind}_ci"]), fmt="none", ecolor="k", elinewidth=0.8, capsize=2)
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
    The estimates at N/2, N/4, ... are powers of two, so even a small study shows several."""
    names = list(study["metrics"])
    fig, ax = plt.subplots(1, len(names), figsize=(4.6 * len(names), 4.2), squeeze=False, sharey=True)
    for a, name in zip(ax.ravel(), names):
        conv = study["metrics"][name]["convergence"]
        ns = sorted(int(k) for k in conv)
        entry = {m: conv[m] if m in conv else conv[str(m)] for m in ns}
        for j, p in enumerate(study["parameters"]):
            color = f"C{j % 10}"
            total = np.array([entry[m]["total"][j] for m in ns], dtype=float)
            first = np.array([entry[m]["first"][j] for m in ns], dtype=float)
            a.plot(ns, np.clip(total, *_YLIM), "-o", ms=3, color=color, label=p)
            a.plot(ns, np.clip(first, *_YLIM), "--s", ms=2.5, color=color, lw=0.9)
            if "total_ci" in entry[ns[-1]]:
                ci = np.array([entry[m]["total_ci"][j] for m in ns], dtype=float)
                a.fill_between(ns, np.clip(ci[:, 0], *_YLIM), np.clip(ci[:, 1], *_YLIM), color=color, alpha=0.12, lw=0)
                fci = np.array([entry[m]["first_ci"][j] for m in ns], dtype=float)
                shown = np.clip(first, *_YLIM)
                bars = _errors(shown, np.clip(fci, *_YLIM))
                a.errorbar(np.array(ns) * 1.04, shown, yerr=bars, fmt="none", ecolor=color, elinewidth=0.6, alpha=0.7)
        a.axhline(0, color="k", lw=0.5)
        a.axhline(1, color="k", lw=0.4, ls=":")
        a.set(xscale="log", xlabel="base samples N", title=name, ylim=_YLIM, xlim=(ns[0] / 1.4, ns[-1] * 1.4))
        a.set_xticks(ns, [str(m) for m in ns])
        a.minorticks_off()
        a.grid(alpha=0.3)
    ax.ravel()[0].set_ylabel("index [-]")
    ax.ravel()[0].legend(fontsize=6)
    fig.suptitle(title + " (solid: total, band: its interval; dashed: first order, bars: its interval)")
    fig.tight_layout()
    return _save(fig, path)
