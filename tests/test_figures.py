"""What the figures show (issue 17, "figures that mislead"): inspected on the matplotlib
objects, built without saving (``path=None`` returns the Figure).

One tiny coupled run (sigmoid, 11 × 5 thermal grid, 1.5 s) stands in for every case of the
reproduce figures; the speed sweep is drawn from a synthetic result."""

import dataclasses
import re
import types

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.contour import ContourSet
from matplotlib.ticker import ScalarFormatter

import clutchjax as cj
from clutchjax.report import plots
from clutchjax.report import reproduce
from clutchjax.studies.paper import REPORTED

CASES = ("sigmoid", "linear", "exponential", "quartic")


@pytest.fixture(scope="module")
def sig():
    config = cj.SimConfig(n_radial=11, n_axial=5, t_end_s=1.5, snapshot_times_s=(0.1, 0.4, 0.6, 1.0))  # locks up at 1.1 s
    return cj.simulate(cj.default_params(), "sigmoid", config)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _axes_titled(fig, start):
    (a,) = [a for a in fig.axes if a.get_title().startswith(start)]
    return a


def _labels(a):
    return [ln.get_label() for ln in plots._data_lines(a)]


def _paper_values(fig, start=""):
    return sorted(abs(y) for title, _, y in plots.paper_markers(fig) if title.startswith(start))


# Fig. 7: one colour scale --------------------------------------------------------------


def test_field_snapshots_share_one_colour_scale_and_one_colour_bar(sig):
    fig = plots.field_snapshots(sig, None)
    sets = [c for a in fig.axes for c in a.collections if isinstance(c, ContourSet) and c.filled]
    fields = np.asarray(sig.thermal.field_C)
    assert len(sets) == len(fields) == 4
    for cs in sets:
        # one scale: round levels that just cover the range of all snapshots
        assert cs.norm.vmin <= fields.min() < cs.norm.vmin + (cs.levels[1] - cs.levels[0])
        assert cs.norm.vmax - (cs.levels[1] - cs.levels[0]) < fields.max() <= cs.norm.vmax
        np.testing.assert_array_equal(cs.levels, sets[0].levels)
    colour_bars = [a for a in fig.axes if "one scale for all snapshots" in a.get_ylabel()]
    assert len(colour_bars) == 1
    # its ticks at round values (they had been 41.52, 53.05, ...)
    ticks = np.asarray(colour_bars[0].get_yticks())
    step = ticks[1] - ticks[0]
    assert np.allclose(ticks / step, np.round(ticks / step)) and np.isclose(step / 10 ** np.floor(np.log10(step)), [1, 2, 2.5, 5]).any(), ticks
    # every snapshot, the first (a sliver of the shared scale) too, shows isotherms of its own range
    for a, f in zip([a for a in fig.axes if a.get_title().startswith("(")], fields):
        (lines,) = [c for c in a.collections if isinstance(c, ContourSet) and not c.filled]
        assert len(lines.levels) >= 3 and f.min() < min(lines.levels) and max(lines.levels) < f.max()
    assert len(fig.axes) == 2 * 3 + 1  # four snapshots on a 2 x 3 grid (two blank), one colour bar


def test_field_snapshots_save_without_warnings(sig, tmp_path):
    path = plots.field_snapshots(sig, tmp_path / "fig07.png")  # warnings are errors in this suite
    assert path.read_bytes()[:4] == b"\x89PNG"


# Fig. 6(a), Fig. 8(a): curves that coincide ------------------------------------------------


def test_coinciding_speeds_get_distinct_styles_and_a_legend_note(sig):
    a = _axes_titled(plots.dynamics(sig, None), "(a)")
    lines = plots._data_lines(a)
    assert len({(ln.get_linestyle(), ln.get_marker()) for ln in lines}) == len(lines) == 4
    assert len({str(ln.get_markevery()) for ln in lines}) == 4  # markers at staggered positions
    labels = _labels(a)
    assert labels[0] == "engine"
    assert labels[1].startswith("driving discs (coincides with engine: max |Δ|") and labels[1].endswith("r/min)")
    assert labels[2] == "driven discs"
    assert labels[3].startswith("lift fan (coincides with driven discs")
    legend = [t.get_text() for t in a.get_legend().get_texts()]
    assert labels[1] in legend and labels[3] in legend


def test_symmetric_axial_lines_are_noted_in_fig8(sig):
    a = _axes_titled(plots.node_histories(sig, None), "(a)")
    labels = _labels(a)
    noted = [s for s in labels if "coincides with" in s]
    assert len(labels) == 5 and len(noted) == 2  # five z levels on 5 nodes, symmetric about the mid-plane
    assert "coincides with z = 0.00 mm" in noted[-1]
    assert len({(ln.get_linestyle(), ln.get_marker()) for ln in plots._data_lines(a)}) == 5


def test_coincidence_is_detected_numerically():
    fig, a = plt.subplots()
    t = np.linspace(0, 1, 200)
    a.plot(t, 100 * t, label="a")
    a.plot(t, 100 * t + 0.5, label="b")  # within 1 % of the 100-unit range
    a.plot(t, 100 * t + 5.0, label="c")  # 5 %: visibly apart
    a.plot(t[::2], 100 * t[::2] + 5.2, label="d")  # another time grid, on c
    found = plots.coincidences(a)
    assert set(found) == {"b", "d"}
    assert found["b"][0] == "a" and found["b"][1] == pytest.approx(0.5)
    assert found["d"][0] == "c"


# Scientific axes, start-up transient --------------------------------------------------------


def _order_of_magnitude(a):
    """The power of ten of the axis' "×10ⁿ" offset (None without one), and its text."""
    a.figure.canvas.draw()
    f = a.yaxis.get_major_formatter()
    assert isinstance(f, ScalarFormatter) and f.get_useMathText()
    offset = a.yaxis.get_offset_text().get_text()
    m = re.search(r"10\^\{(-?\d+)\}", offset)
    return (int(m.group(1)) if m else None), offset


def test_jerk_and_torque_axes_use_scientific_notation(sig):
    fig = plots.dynamics(sig, None)
    order, offset = _order_of_magnitude(_axes_titled(fig, "(d)"))
    assert order == 5 and "10^{5}" in offset
    order, offset = _order_of_magnitude(_axes_titled(fig, "(b)"))
    assert order == 3 and "10^{3}" in offset
    order, _ = _order_of_magnitude(_axes_titled(plots.strategies_dynamics({c: sig for c in CASES}, None), "(d)"))
    assert order == 5


def test_jerk_start_up_transient_is_shaded_explained_and_out_of_the_range(sig):
    t = np.asarray(sig.history.time_s)
    jerk = np.asarray(sig.history.jerk_rad_s3).copy()
    jerk[(t > 0.002) & (t < 0.006)] = 4 * np.abs(jerk).max()  # a start-up spike far above the lock-up peak
    loud = dataclasses.replace(sig, history=dataclasses.replace(sig.history, jerk_rad_s3=jerk))
    a = _axes_titled(plots.dynamics(loud, None), "(d)")
    after = np.abs(jerk[t >= plots.STARTUP_S]).max()
    lo, hi = a.get_ylim()
    assert hi == pytest.approx(1.12 * after) and lo == pytest.approx(-hi)
    note = " ".join(x.get_text() for x in a.texts)
    assert "start-up" in note and "clipped" in note and "y-range from the data after it" in note
    spans = [p for p in a.patches if p.get_x() == 0.0 and p.get_width() == pytest.approx(plots.STARTUP_S)]
    assert len(spans) == 1
    a = _axes_titled(plots.dynamics(sig, None), "(d)")  # the real run: named, not clipped
    note = " ".join(x.get_text() for x in a.texts)
    assert "start-up" in note and "clipped" not in note


# The paper's values on the reproduce figures -------------------------------------------------


@pytest.fixture(scope="module")
def reproduce_figures(sig):
    captured = []
    original = plots._save
    plots._save = lambda fig, path: captured.append(fig) or path
    try:
        reproduce.write_figures({c: sig for c in CASES}, "unused")
    finally:
        plots._save = original
    return dict(zip(("fig06", "fig07", "fig08", "fig09", "fig10", "fig11"), captured))


def _reported(pairs):
    return sorted(abs(REPORTED[case][key]) for case, key in pairs)


def test_paper_values_marked_on_fig6(reproduce_figures):
    fig = reproduce_figures["fig06"]
    s = REPORTED["sigmoid"]
    assert _paper_values(fig, "(b)") == sorted([s["initial_clutch_torque_Nm"], s["peak_torque_Nm"], s["peak_torque_load_part_Nm"]])
    assert _paper_values(fig, "(c)") == [pytest.approx(s["friction_work_J"] / 1e3)]
    ((_, x, y),) = [m for m in plots.paper_markers(fig) if m[0].startswith("(d)")]
    assert (x, abs(y)) == (s["peak_jerk_time_s"], s["peak_jerk_rad_s3"])  # at the paper's time
    vlines = [ln for ln in _axes_titled(fig, "(a)").get_lines() if ln.get_gid() == plots.PAPER_GID]
    assert [ln.get_xdata()[0] for ln in vlines] == [s["engagement_time_s"]]
    legend = [t.get_text() for a in fig.axes if a.get_legend() for t in a.get_legend().get_texts()]
    assert "paper" in legend and "paper (value only; at our time)" in legend


def test_paper_values_marked_on_the_thermal_figures(reproduce_figures):
    assert plots.paper_markers(reproduce_figures["fig07"]) == []  # the paper reports no field values
    ((_, x, y),) = plots.paper_markers(reproduce_figures["fig08"])
    assert (x, y) == (REPORTED["sigmoid"]["peak_temperature_time_s"], REPORTED["sigmoid"]["peak_temperature_C"])
    fig9 = reproduce_figures["fig09"]
    peak = ("peak_temperature_C", "temperature_max_at_2s_C_approx", "temperature_max_at_3s_C_approx")
    assert _paper_values(fig9, "(a)") == _reported([("sigmoid", k) for k in peak + ("max_radial_delta_C",)])
    assert _paper_values(fig9, "(b)") == _reported([("sigmoid", k) for k in peak + ("max_axial_delta_C",)])
    assert _paper_values(fig9, "(c)") == [REPORTED["sigmoid"]["uniformity_radial_max"]]
    assert _paper_values(fig9, "(d)") == [REPORTED["sigmoid"]["uniformity_axial_max"]]
    fig11 = reproduce_figures["fig11"]
    for panel, key in (("(a)", "peak_temperature_C"), ("(b)", "max_axial_delta_C"), ("(c)", "uniformity_radial_max"), ("(d)", "uniformity_axial_max")):
        assert _paper_values(fig11, panel) == _reported([(c, key) for c in CASES if key in REPORTED[c]]), panel


def test_paper_values_per_strategy_marked_on_fig10(reproduce_figures):
    fig = reproduce_figures["fig10"]
    wf = [("linear", "friction_work_J"), ("sigmoid", "friction_work_J"), ("exponential", "friction_work_J"), ("quartic", "friction_work_J_approx")]
    assert _paper_values(fig, "(c)") == pytest.approx([v / 1e3 for v in _reported(wf)])
    jerk = [("linear", "peak_jerk_rad_s3"), ("sigmoid", "peak_jerk_rad_s3"), ("exponential", "peak_jerk_rad_s3_approx"), ("quartic", "peak_jerk_rad_s3")]
    assert _paper_values(fig, "(d)") == _reported(jerk)
    a = _axes_titled(fig, "(d)")
    assert a.get_ylim()[1] >= REPORTED["quartic"]["peak_jerk_rad_s3"]  # the markers are inside the axes
    colours = {ln.get_markeredgecolor() for ln in a.get_lines() if ln.get_gid() == plots.PAPER_GID and ln.get_markerfacecolor() == "white"}
    assert len(colours) == 3  # value-only markers keep their strategy's colour


def test_no_paper_markers_without_reported_values(sig):
    for fig in (plots.dynamics(sig, None), plots.gradients_uniformity(sig, None), plots.strategies_thermal({c: sig for c in CASES}, None)):
        assert plots.paper_markers(fig) == []


# The speed sweep -------------------------------------------------------------------------------


def _sweep_result():
    speed = np.arange(1500.0, 6001.0, 500.0)
    x = speed / 6000
    metrics = {
        "friction_work_J": 141e3 * x**2,
        "peak_jerk_rad_s3": 2.4e5 * (1 + 0.05 * np.sin(6 * x)),  # ±5 %
        "engagement_time_s": 1.0 + 0.05 * x,
        "peak_temperature_C": 30 + 100 * x**2,
        "max_axial_delta_C": 80 * x**2,
        "uniformity_axial_max": 0.5 * x,
        "uniformity_radial_max": 0.11 + 0.005 * x,
    }
    return types.SimpleNamespace(samples={"engine.speed_rpm": speed}, metrics=metrics)


def test_sweep_panels_are_named_with_units_and_do_not_exaggerate():
    res = _sweep_result()
    fig = plots.sweep(res, None)
    axes = [a for a in fig.axes if a.get_visible() and a.axison]
    ylabels = [a.get_ylabel() for a in axes]
    assert ylabels == [
        "friction work W_f [kJ]",
        "peak jerk (1 ms speed sensor) [rad/s³]",
        "engagement (lock-up) time [s]",
        "peak temperature [°C]",
        "max axial temperature difference [°C]",
        "U_T [-]",
    ]
    texts = ylabels + [a.get_title() for a in axes] + [t.get_text() for a in axes if a.get_legend() for t in a.get_legend().get_texts()]
    assert not any(key in s for key in res.metrics for s in texts), texts  # no raw field names
    for a in axes:
        assert a.get_ylim()[0] == 0.0 and "y-axis from 0" in a.get_title()
    jerk = axes[1]
    y = np.asarray(res.metrics["peak_jerk_rad_s3"])
    assert f"spread {100 * (y.max() - y.min()) / y.mean():.1f} % of the mean" in jerk.get_title()
    assert (y.max() - y.min()) / (jerk.get_ylim()[1] - jerk.get_ylim()[0]) < 0.15  # ±5 % stays small on the axis
    assert _order_of_magnitude(jerk)[0] == 5


def test_sweep_label_uses_the_metric_unit():
    assert plots.sweep_label("friction_work_J") == "friction work W_f [kJ]"
    assert plots.sweep_label("peak_torque_Nm") == "peak torque Nm [N·m]"
    assert plots.sweep_label("uniformity_radial_max") == "radial uniformity U_Tr, max [-]"


def test_honest_ylim_for_data_of_both_signs():
    fig, a = plt.subplots()
    spread, rule = plots._honest_ylim(a, [np.array([-1.0, 1.0, 1.02])])
    assert "±10 %" in rule
    lo, hi = a.get_ylim()
    assert hi - lo >= 2 * 0.1 * np.mean([1.0, 1.0, 1.02])


def test_optimisation_progress_shows_the_steps_after_a_spike():
    """A loss spike of 23,000 at step 3 had flattened the rest (-0.5 to 0.2) on a linear axis:
    on the symmetric log axis the last steps' spread spans a visible part of the height."""
    from clutchjax.report import optimization_plots

    steps = 200
    history = np.zeros((steps, 2, 1))
    history[:, 0, 0] = np.linspace(0.2, -0.5, steps)
    history[:, 1, 0] = np.linspace(0.1, -0.3, steps)
    history[2, 0, 0] = 23000.0
    fig = optimization_plots.progress(history, ["sigmoid", "linear"], None)
    ax = fig.axes[0]
    assert ax.get_yscale() == "symlog"
    to_axes = lambda y: ax.transAxes.inverted().transform(ax.transData.transform((0, y)))[1]  # noqa: E731
    assert to_axes(0.2) - to_axes(-0.5) > 0.15  # the end of the run takes a sixth of the height, not 3e-5 of it


def test_sweep_posterior_bands_are_drawn_relative_to_the_fit():
    """Bands of ±1.4–1.9 % were invisible on axes from 0: each banded metric gets a panel of
    its band relative to the fitted set, where the band fills a visible part of the height."""
    res = _sweep_result()
    w = res.metrics["friction_work_J"]
    bands = {"friction_work_J": {"p5": 0.985 * w, "p95": 1.018 * w, "std_linear": 0.01 * w}}
    fig = plots.sweep(res, None, bands=bands)
    (rel,) = [a for a in fig.axes if a.axison and a.get_ylabel() == "relative to the fitted set [%]"]
    assert rel.get_title().startswith("friction work W_f: its 90 % band")
    lo, hi = rel.get_ylim()
    assert lo < -1.5 and hi > 1.8 and (hi - lo) < 6  # the ±1.5-1.8 % band spans most of the axis
    main = [a for a in fig.axes if a.axison and a.get_ylabel() == "friction work W_f [kJ]"][0]
    assert main.get_ylim()[0] == 0.0  # the metric's own panel still starts at 0


def _sobol_study(d=8):
    params = [f"p{i}" for i in range(d)]
    total = np.linspace(0.9, 0.02, d)
    total[1] = 3.56  # an estimate far beyond [0, 1] (a small N and a large interaction)
    first = 0.8 * total
    ci = lambda v: [[x - 0.1, x + 0.1] for x in v]  # noqa: E731
    conv = {str(n): {"total": list(total * (1 + 1 / n)), "first": list(first), "total_ci": ci(total), "first_ci": ci(first)} for n in (16, 32, 64)}
    metric = {"total": list(total), "first": list(first), "total_ci": ci(total), "first_ci": ci(first), "convergence": conv}
    return {"metrics": {"friction_work_J": metric}, "parameters": params, "n": 64, "runs": 64 * (d + 2), "confidence": 0.95}


def test_sobol_estimates_beyond_the_axis_are_marked_with_their_value():
    from clutchjax.report import sensitivity_plots

    fig = sensitivity_plots.sobol_bars(_sobol_study(), None)
    ax = fig.axes[0]
    marks = [t.get_text() for t in ax.texts]
    assert any("3.56" in m for m in marks), marks  # the total of p1, at the edge with its value
    assert ax.get_xlim() == (-0.5, 1.5)
    conv = sensitivity_plots.sobol_convergence(_sobol_study(), None)
    (panel,) = conv.axes
    assert len(panel.get_legend().get_texts()) == sensitivity_plots.TOP_CONVERGENCE  # 5 of 8 parameters, not a blur
    assert [t.get_text() for t in panel.get_legend().get_texts()][:2] == ["p1", "p0"]  # the largest totals first
    assert [t.get_text() for t in panel.texts] == [f"{3.56 * (1 + 1 / 64):.2f} ▲"]  # its last estimate, at the top edge
    assert "the 5 largest total indices of 8" in conv._suptitle.get_text()


@pytest.mark.unreadable_figures
def test_the_figure_check_finds_hidden_curves_and_unmarked_points():
    """tests/figure_checks.py, which every saved figure of the suite passes, on figures made
    to fail it: a curve drawn on another in the same style, and a point beyond the axes."""
    from figure_checks import problems

    t = np.linspace(0, 1, 50)
    fig, ax = plt.subplots()
    ax.plot(t, t**2, "-", color="C0", label="a")
    ax.plot(t, t**2 + 1e-4, "-", color="C1", label="b")
    assert problems(fig) == ["'': 'b' lies on 'a' in the same style, with no note"]
    ax.get_lines()[1].set_label("b (coincides with a: max |Δ| 1e-4)")
    assert problems(fig) == []
    ax.get_lines()[1].set_label("b")
    ax.get_lines()[1].set_linestyle("--")  # distinct styles: both show
    assert problems(fig) == []
    fig, ax = plt.subplots()
    ax.plot(t, np.where(t > 0.9, 5.0, t), label="c")
    ax.set_ylim(0, 1)
    assert problems(fig) and "points of 'c' lie beyond the y-axis" in problems(fig)[0]
    ax.annotate("5.0 ▲", (0.95, 1.0))
    assert problems(fig) == []
    fig, ax = plt.subplots()
    ax.plot(t, t, label="far")
    ax.plot(t, t + 0.5, label="apart")
    assert problems(fig) == []


def test_fig10_jerk_panel_shows_the_lockups_apart_without_markers(sig):
    """Fig. 10(d) had four jerk curves over 0–3 s with markers strewn along zero: a tangle.
    It now spans the lock-ups (±0.3 s), each marked by a dotted line, with plain curves, and
    says that the start-up transient is out of view."""
    fig = plots.strategies_dynamics({c: sig for c in CASES}, None)
    a = _axes_titled(fig, "(d)")
    t_lock = float(sig.metrics.engagement_time_s)
    assert a.get_xlim() == pytest.approx((t_lock - plots.LOCKUP_WINDOW_S, t_lock + plots.LOCKUP_WINDOW_S))
    assert all(ln.get_marker() in ("None", None, "") for ln in plots._data_lines(a))
    assert any(abs(ln.get_xdata()[0] - t_lock) < 1e-12 and ln.get_linestyle() == ":" for ln in a.get_lines() if len(ln.get_xdata()) == 2)
    assert any("start-up transient" in t.get_text() and "out of view" in t.get_text() for t in a.texts)
