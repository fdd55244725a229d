"""Figures of the pressure-profile optimisation: the optimised profiles against the paper's
strategies, the loss per step, and the 2D projections of a Pareto front. Each function
writes one PNG atomically and returns its path; matplotlib runs with the Agg backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..io.files import atomic_save_figure  # noqa: E402

__all__ = ["COLORS", "profiles", "progress", "pareto"]

COLORS = {"linear": "tab:blue", "sigmoid": "tab:orange", "exponential": "tab:green", "quartic": "tab:red"}
_LABELS = {"friction_work_J": "friction work W_f [kJ]", "peak_jerk_rad_s3": "peak jerk [10³ rad/s³]", "peak_temperature_C": "peak temperature [°C]"}
_SCALE = {"friction_work_J": 1e-3, "peak_jerk_rad_s3": 1e-3, "peak_temperature_C": 1.0}


def _save(fig, path) -> Path:
    return atomic_save_figure(fig, path, dpi=110)


def profiles(results, names, path):
    """Pressure [MPa], driven-disc speed [r/min] and sensor jerk [10³ rad/s³] against time of
    each paper strategy (dashed; ``results[name]``) and of the profile optimised against it
    (solid; ``results["optimised vs " + name]``)."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for name in names:
        for key, style in ((name, "--"), (f"optimised vs {name}", "-")):
            h = results[key].history
            t = np.asarray(h.time_s)
            label = name if style == "--" else f"optimised vs {name}"
            axes[0].plot(t, np.asarray(h.pressure_Pa) / 1e6, style, color=COLORS[name], label=label)
            axes[1].plot(t, np.asarray(h.speed_driven_rad_s) * 30 / np.pi, style, color=COLORS[name])
            axes[2].plot(t, np.asarray(h.jerk_rad_s3) / 1e3, style, color=COLORS[name])
    axes[0].set_ylabel("engagement pressure [MPa]")
    axes[1].set_ylabel("driven disc speed [r/min]")
    axes[2].set_ylabel("sensor jerk [10³ rad/s³]")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.set_xlim(0, 2.0)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Paper strategies (dashed) and the profiles optimised against them (solid), default grid")
    return _save(fig, path)


def progress(history, names, path):
    """The loss per step of each problem (``history[:, i, 0]``; below 0: every objective
    beats the problem's reference by its margin), on a symmetric log axis (linear within ±1,
    logarithmic beyond): a penalty spike of 10⁴ in the first steps had flattened everything
    after it on a linear axis. ``path=None`` returns the Figure."""
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for i, name in enumerate(names):
        ax.plot(np.arange(1, history.shape[0] + 1), history[:, i, 0], color=COLORS.get(name), label=f"against {name}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=1.0, linscale=3.0)  # ±1, where a converged run ends, keeps most of the height
    ax.set_xlabel("step")
    ax.set_ylabel("loss (dominance + penalties; linear within ±1, log beyond)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return fig if path is None else _save(fig, path)


def pareto(front, strategies, path, title=""):
    """2D projections of a front (``front``: metric dicts with W_f [J], peak jerk [rad/s³],
    peak temperature [°C]) with the paper's strategies (``strategies``: name -> metric dict)."""
    keys = list(_LABELS)
    pairs = [(0, 1), (0, 2), (1, 2)]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))
    for ax, (a, b) in zip(axes, pairs):
        ka, kb = keys[a], keys[b]
        xs = [p[ka] * _SCALE[ka] for p in front]
        ys = [p[kb] * _SCALE[kb] for p in front]
        ax.scatter(xs, ys, c="k", s=18, label="optimised (front)")
        for name, m in strategies.items():
            ax.scatter([m[ka] * _SCALE[ka]], [m[kb] * _SCALE[kb]], marker="*", s=160, color=COLORS.get(name), label=name, edgecolor="k")
        ax.set_xlabel(_LABELS[ka])
        ax.set_ylabel(_LABELS[kb])
        # the jerk spans decades across the front (a weight of 0 on it lets it grow 30-fold)
        if ka == "peak_jerk_rad_s3":
            ax.set_xscale("log")
        if kb == "peak_jerk_rad_s3":
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return _save(fig, path)
