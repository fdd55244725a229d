"""Figures like the paper's Figures 6–11, from :class:`~clutchjax.simulate.Result` objects.

Every function writes one PNG atomically (a temporary file, then a rename) and returns its
path. matplotlib runs with the non-interactive Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .files import atomic_save_figure  # noqa: E402

__all__ = ["dynamics", "field_snapshots", "node_histories", "gradients_uniformity", "strategies_dynamics", "strategies_thermal"]

RPM = 30.0 / np.pi
COLORS = {"linear": "tab:blue", "sigmoid": "tab:orange", "exponential": "tab:green", "quartic": "tab:red"}


def _save(fig, path) -> Path:
    return atomic_save_figure(fig, path, dpi=120)


def _a(x):
    return np.asarray(x)


def dynamics(result, path, title="Sigmoid loading, 6000 r/min"):
    """Paper Fig. 6: (a) speeds and pressure, (b) torques, (c) friction work, (d) jerk."""
    h = result.history
    t = _a(h.time_s)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    a = ax[0, 0]
    for key, label in (
        ("speed_engine_rad_s", "engine"),
        ("speed_driving_rad_s", "driving discs"),
        ("speed_driven_rad_s", "driven discs"),
        ("speed_fan_rad_s", "lift fan"),
    ):
        a.plot(t, _a(getattr(h, key)) * RPM, label=label)
    a.set(xlabel="time [s]", ylabel="rotation speed [r/min]", title="(a) speeds and engagement pressure")
    b = a.twinx()
    b.plot(t, _a(h.pressure_Pa) / 1e6, "k--", label="pressure")
    b.set_ylabel("engagement pressure [MPa]")
    a.legend(loc="center right", fontsize=8)
    a = ax[0, 1]
    a.plot(t, _a(h.friction_torque_Nm), label="clutch friction torque T_f")
    a.plot(t, _a(h.fan_load_Nm), label="fan load T_v")
    a.plot(t, _a(h.engine_torque_Nm), label="engine torque T_e", alpha=0.7)
    a.set(xlabel="time [s]", ylabel="torque [N·m]", title="(b) torque")
    a.legend(fontsize=8)
    a = ax[1, 0]
    a.plot(t, _a(h.friction_work_J) / 1e3)
    a.set(xlabel="time [s]", ylabel="friction work W_f [kJ]", title="(c) sliding friction work (Eq. 8)")
    a = ax[1, 1]
    a.plot(t, _a(h.jerk_rad_s3))
    a.set(xlabel="time [s]", ylabel="jerk [rad/s³]", title="(d) jerk d²ω_c2/dt² (1 ms speed sensor)")
    for x in ax.ravel():
        x.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def field_snapshots(result, path, title="Temperature field of the friction disc"):
    """Paper Fig. 7: the field T(r, z) at the snapshot times."""
    th = result.thermal
    times, fields = _a(th.snapshot_times_s), _a(th.field_C)
    r, z = _a(th.r_m) * 1e3, _a(th.z_m) * 1e3
    n = len(times)
    cols = 3
    rows = max(1, int(np.ceil(n / cols)))
    fig, ax = plt.subplots(rows, cols, figsize=(13, 3.4 * rows), squeeze=False)
    for i in range(rows * cols):
        a = ax.ravel()[i]
        if i >= n:
            a.axis("off")
            continue
        cs = a.contourf(r, z, fields[i].T, levels=30, cmap="inferno")
        fig.colorbar(cs, ax=a, label="T [°C]")
        a.set(xlabel="radius r [mm]", ylabel="axial position z [mm]", title=f"({chr(97 + i)}) t = {times[i]:.2f} s, max {fields[i].max():.1f} °C")
    fig.suptitle(title)
    return _save(fig, path)


def node_histories(result, path, title="Temperature histories along the paper's node lines"):
    """Paper Fig. 8: temperatures over time along the axial line (node (398, :)) and the
    radial line (node (:, 60), the face)."""
    th = result.thermal
    t = _a(result.history.time_s)
    ax_line, r_line = _a(th.history.axial_line_C), _a(th.history.radial_line_C)
    z, r = _a(th.z_m) * 1e3, _a(th.r_m) * 1e3
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for k in np.unique(np.linspace(0, len(z) - 1, 7).round().astype(int)):
        ax[0].plot(t, ax_line[:, k], label=f"z = {z[k]:.2f} mm")
    ax[0].set(xlabel="time [s]", ylabel="temperature [°C]", title=f"(a) axial line at r = {float(th.metrics.axial_line_r_m) * 1e3:.2f} mm (node 398 of 0…400)")
    for j in np.unique(np.linspace(0, len(r) - 1, 7).round().astype(int)):
        ax[1].plot(t, r_line[:, j], label=f"r = {r[j]:.1f} mm")
    ax[1].set(xlabel="time [s]", ylabel="temperature [°C]", title=f"(b) radial line at z = {float(th.metrics.radial_line_z_m) * 1e3:.2f} mm (the face)")
    for a in ax:
        a.legend(fontsize=7)
        a.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def gradients_uniformity(result, path, title="Temperature differences and uniformity coefficients"):
    """Paper Fig. 9: peak temperature with the radial and axial differences, and the radial
    and axial uniformity coefficients, over time."""
    th = result.thermal.history
    t = _a(result.history.time_s)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    for a, key, label in ((ax[0, 0], "max_radial_delta_C", "radial"), (ax[0, 1], "max_axial_delta_C", "axial")):
        a.plot(t, _a(th.peak_temperature_C), label="peak temperature")
        a.plot(t, _a(getattr(th, key)), label=f"max − min along the {label} line")
        a.set(xlabel="time [s]", ylabel="temperature [°C]", title=f"({'a' if label == 'radial' else 'b'}) temperature and {label} difference")
        a.legend(fontsize=8)
    ax[1, 0].plot(t, _a(th.uniformity_radial))
    ax[1, 0].set(xlabel="time [s]", ylabel="U_T [-]", title="(c) radial uniformity coefficient (face row)")
    ax[1, 1].plot(t, _a(th.uniformity_axial))
    ax[1, 1].set(xlabel="time [s]", ylabel="U_T [-]", title="(d) axial uniformity coefficient (node 398)")
    for a in ax.ravel():
        a.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def _strategy_panels(results: dict, panels, path, title):
    """A 2 × 2 figure with one curve per strategy in each panel. ``panels``: four
    ``(series(result) -> array, xlabel, ylabel, title)``."""
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    for a, (series, ylabel, panel_title) in zip(ax.ravel(), panels):
        for name, r in results.items():
            a.plot(_a(r.history.time_s), _a(series(r)), label=name, color=COLORS.get(name))
        a.set(xlabel="time [s]", ylabel=ylabel, title=panel_title)
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def strategies_dynamics(results: dict, path, title="Loading strategies at 6000 r/min"):
    """Paper Fig. 10: pressure, fan speed, friction work and jerk for each strategy."""
    panels = (
        (lambda r: _a(r.history.pressure_Pa) / 1e6, "pressure [MPa]", "(a) engagement pressure"),
        (lambda r: _a(r.history.speed_fan_rad_s) * RPM, "fan speed [r/min]", "(b) lift-fan speed"),
        (lambda r: _a(r.history.friction_work_J) / 1e3, "W_f [kJ]", "(c) sliding friction work"),
        (lambda r: r.history.jerk_rad_s3, "jerk [rad/s³]", "(d) jerk (1 ms speed sensor)"),
    )
    return _strategy_panels(results, panels, path, title)


def strategies_thermal(results: dict, path, title="Thermal response of the loading strategies"):
    """Paper Fig. 11: peak temperature, axial difference, radial and axial uniformity."""
    panels = (
        (lambda r: r.thermal.history.peak_temperature_C, "temperature [°C]", "(a) peak temperature"),
        (lambda r: r.thermal.history.max_axial_delta_C, "temperature difference [°C]", "(b) max axial temperature difference"),
        (lambda r: r.thermal.history.uniformity_radial, "U_T [-]", "(c) radial uniformity coefficient"),
        (lambda r: r.thermal.history.uniformity_axial, "U_T [-]", "(d) axial uniformity coefficient"),
    )
    return _strategy_panels(results, panels, path, title)


def sweep(result, path, title="Speed sweep"):
    """Metrics against the input speed (like the paper's Figures 12–13): friction work,
    peak jerk, peak temperature, axial difference, uniformity coefficients."""
    speed = np.asarray(result.samples["engine.speed_rpm"])
    m = result.metrics
    has_thermal = "peak_temperature_C" in m
    panels = [
        ("friction_work_J", 1e-3, "friction work W_f [kJ]"),
        ("peak_jerk_rad_s3", 1.0, "peak jerk [rad/s³]"),
        ("engagement_time_s", 1.0, "engagement time [s]"),
    ]
    if has_thermal:
        panels += [
            ("peak_temperature_C", 1.0, "peak temperature [°C]"),
            ("max_axial_delta_C", 1.0, "max axial difference [°C]"),
            ("uniformity_axial_max", 1.0, "U_T max [-]"),
        ]
    cols = 3
    rows = int(np.ceil(len(panels) / cols))
    fig, ax = plt.subplots(rows, cols, figsize=(13, 3.8 * rows), squeeze=False)
    for a, (key, scale, label) in zip(ax.ravel(), panels):
        a.plot(speed, np.asarray(m[key]) * scale, "o-", label=key)
        if key == "uniformity_axial_max":
            a.plot(speed, np.asarray(m["uniformity_radial_max"]), "s--", label="uniformity_radial_max")
            a.legend(fontsize=8)
        a.set(xlabel="input speed [r/min]", ylabel=label)
        a.grid(alpha=0.3)
    for a in ax.ravel()[len(panels) :]:
        a.axis("off")
    fig.suptitle(title)
    return _save(fig, path)


def elasticity_bars(table: dict, path, title="Elasticities ∂ln(metric)/∂ln(parameter)", top=12):
    """One horizontal bar chart per metric, the ``top`` largest |elasticities|."""
    metrics = list(table)
    fig, ax = plt.subplots(1, len(metrics), figsize=(4.6 * len(metrics), 5.2), squeeze=False)
    for a, name in zip(ax.ravel(), metrics):
        items = sorted(table[name].items(), key=lambda kv: -abs(kv[1]))[:top][::-1]
        a.barh([k for k, _ in items], [v for _, v in items], color=["tab:red" if v < 0 else "tab:blue" for _, v in items])
        a.set(title=name, xlabel="elasticity [-]")
        a.tick_params(axis="y", labelsize=7)
        a.grid(alpha=0.3, axis="x")
    fig.suptitle(title)
    return _save(fig, path)


def sobol_convergence(study: dict, path, title="Sobol' indices against sample count"):
    """First-order (solid) and total (dashed) indices of each metric against N."""
    names = list(study["metrics"])
    fig, ax = plt.subplots(1, len(names), figsize=(4.6 * len(names), 4.2), squeeze=False)
    for a, name in zip(ax.ravel(), names):
        conv = study["metrics"][name]["convergence"]
        ns = sorted(int(k) for k in conv)
        for j, p in enumerate(study["parameters"]):
            color = f"C{j}"
            a.plot(ns, [conv[k]["first"][j] for k in ns], "-o", color=color, label=p)
            a.plot(ns, [conv[k]["total"][j] for k in ns], "--", color=color)
        a.set(xscale="log", xlabel="base samples N", ylabel="index [-]", title=name)
        a.grid(alpha=0.3)
    ax.ravel()[0].legend(fontsize=6)
    fig.suptitle(title + " (solid: first order, dashed: total)")
    return _save(fig, path)
