"""The outputs of a Monte Carlo comparison of control designs (clutchjax.report.control_outputs):
statistics, spread ratio, the JSON and Markdown files and the two figures."""

import json
import math

import numpy as np
import pytest

from clutchjax.report.control_outputs import (
    MC_FORMAT,
    MC_METRICS,
    distributions_figure,
    histories_figure,
    mc_statistics,
    monte_carlo_markdown,
    monte_carlo_table,
    spread_ratio,
    write_monte_carlo,
)

DEADLINE = 0.5
LIMIT = 200.0


def _design(seed: int, n: int = 40, shift: float = 0.0) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "engagement_time_s": 0.4 + shift + 0.05 * rng.standard_normal(n),
        "friction_work_J": 3e4 + 2e3 * rng.standard_normal(n),
        "peak_jerk_rad_s3": 5e3 + 5e2 * rng.standard_normal(n),
        "peak_temperature_C": 180.0 + 15.0 * rng.standard_normal(n),
    }


@pytest.fixture
def designs():
    return {"open_loop_nominal": _design(0), "open_loop_robust": _design(1, shift=0.02), "closed_loop_robust": _design(2, shift=-0.03)}


def test_statistics_match_numpy(designs):
    s = designs["open_loop_nominal"]
    stats = mc_statistics(s, DEADLINE, LIMIT)
    assert stats["samples"] == 40
    for key in MC_METRICS:
        v = s[key]
        assert stats[key]["mean"] == pytest.approx(np.mean(v), rel=1e-12)
        assert stats[key]["std"] == pytest.approx(np.std(v, ddof=1), rel=1e-12)
        assert stats[key]["p5"] == pytest.approx(np.percentile(v, 5), rel=1e-12)
        assert stats[key]["p95"] == pytest.approx(np.percentile(v, 95), rel=1e-12)
        assert stats[key]["nonfinite"] == 0


def test_miss_fractions_exact_and_nonfinite_lockup_is_a_miss():
    lockup = np.array([0.1, 0.2, 0.3, 0.4, 0.45, 0.49, 0.5, 0.6, 0.7, 0.8])  # 3 of 10 after 0.5 s (0.5 itself is on time)
    temperature = np.array([100.0, 150, 210, 199, 250, 120, 130, 140, 160, 170])  # 2 of 10 above 200 °C
    stats = mc_statistics({"engagement_time_s": lockup, "peak_temperature_C": temperature}, DEADLINE, LIMIT)
    assert stats["deadline_miss_fraction"] == 0.3
    assert stats["temperature_miss_fraction"] == 0.2
    assert "friction_work_J" not in stats

    lockup_bad = lockup.copy()
    lockup_bad[0] = np.nan  # never locked: a miss, although NaN > deadline is False
    lockup_bad[1] = np.inf
    temperature_bad = temperature.copy()
    temperature_bad[0] = np.nan  # no temperature field: not a miss
    stats = mc_statistics({"engagement_time_s": lockup_bad, "peak_temperature_C": temperature_bad}, DEADLINE, LIMIT)
    assert stats["deadline_miss_fraction"] == 0.5
    assert stats["temperature_miss_fraction"] == 0.2
    assert stats["engagement_time_s"]["nonfinite"] == 2
    assert stats["peak_temperature_C"]["nonfinite"] == 1
    finite = lockup_bad[2:]
    assert stats["engagement_time_s"]["mean"] == pytest.approx(np.mean(finite))
    assert stats["engagement_time_s"]["std"] == pytest.approx(np.std(finite, ddof=1))
    assert stats["engagement_time_s"]["p95"] == pytest.approx(np.percentile(finite, 95))
    assert stats["samples"] == 10


def test_statistics_reject_bad_shapes():
    with pytest.raises(ValueError, match="different numbers"):
        mc_statistics({"engagement_time_s": np.ones(3), "friction_work_J": np.ones(4)}, DEADLINE, LIMIT)
    with pytest.raises(ValueError, match="shape"):
        mc_statistics({"engagement_time_s": np.ones((2, 3))}, DEADLINE, LIMIT)


def test_spread_ratio_on_a_constructed_table():
    table = {
        "a": {"engagement_time_s": {"mean": 0.4, "std": 0.1, "p5": 0.3, "p95": 0.7}},
        "b": {"engagement_time_s": {"mean": 0.4, "std": 0.05, "p5": 0.35, "p95": 0.45}},
    }
    assert spread_ratio(table, "b", "a") == pytest.approx(0.25)
    assert spread_ratio(table, "a", "b") == pytest.approx(4.0)
    assert spread_ratio(table, "a", "a") == pytest.approx(1.0)
    with pytest.raises(KeyError, match="no design"):
        spread_ratio(table, "c", "a")


def test_table_keeps_order_and_markdown(designs):
    table = monte_carlo_table(designs, DEADLINE, LIMIT)
    assert list(table) == list(designs)
    md = monte_carlo_markdown(table, DEADLINE, LIMIT, reference="open_loop_nominal")
    for name in designs:
        assert f"`{name}`" in md
    for label, unit in MC_METRICS.values():
        assert f"{label} [{unit}]" in md
    assert "vs reference `open_loop_nominal`" in md
    ratio = spread_ratio(table, "closed_loop_robust", "open_loop_nominal")
    assert f"×{ratio:.3g}" in md
    assert "vs reference" not in monte_carlo_markdown(table, DEADLINE, LIMIT)


def test_write_monte_carlo_json_markdown_and_atomic_rewrite(tmp_path, designs):
    designs["closed_loop_robust"]["engagement_time_s"][0] = np.nan  # never locked: null in the JSON
    table = monte_carlo_table(designs, DEADLINE, LIMIT)
    identity = {"code": "test", "seed": 3}
    paths = write_monte_carlo(tmp_path, table, designs, DEADLINE, LIMIT, reference="open_loop_nominal", identity=identity)
    assert [p.name for p in paths] == ["monte_carlo.json", "monte_carlo.md"]
    data = json.loads((tmp_path / "monte_carlo.json").read_text(encoding="utf-8"))
    assert data["format"] == MC_FORMAT
    assert data["identity"] == identity
    assert data["deadline_s"] == DEADLINE and data["temperature_limit_C"] == LIMIT
    assert list(data["table"]) == list(designs)
    assert data["table"]["open_loop_robust"]["friction_work_J"]["mean"] == pytest.approx(table["open_loop_robust"]["friction_work_J"]["mean"])
    assert data["table"]["closed_loop_robust"]["engagement_time_s"]["nonfinite"] == 1
    assert data["samples"]["closed_loop_robust"]["engagement_time_s"][0] is None
    assert data["samples"]["open_loop_nominal"]["peak_jerk_rad_s3"] == pytest.approx(designs["open_loop_nominal"]["peak_jerk_rad_s3"].tolist())
    md = (tmp_path / "monte_carlo.md").read_text(encoding="utf-8")
    for name in designs:
        assert name in md

    smaller = {"only_design": _design(7, n=5)}
    write_monte_carlo(tmp_path, monte_carlo_table(smaller, DEADLINE, LIMIT), smaller, DEADLINE, LIMIT)
    data = json.loads((tmp_path / "monte_carlo.json").read_text(encoding="utf-8"))
    assert list(data["table"]) == ["only_design"] and data["identity"] == {}
    assert "open_loop_nominal" not in (tmp_path / "monte_carlo.md").read_text(encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["monte_carlo.json", "monte_carlo.md"]  # no temporaries left


def test_single_sample_statistics_are_json_safe(tmp_path):
    one = {"d": {k: np.array([1.0]) for k in MC_METRICS}}
    table = monte_carlo_table(one, DEADLINE, LIMIT)
    assert math.isnan(table["d"]["engagement_time_s"]["std"])
    write_monte_carlo(tmp_path, table, one, DEADLINE, LIMIT)
    assert json.loads((tmp_path / "monte_carlo.json").read_text())["table"]["d"]["engagement_time_s"]["std"] is None


def _png(path):
    assert path.is_file() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_distributions_figure(tmp_path, designs):
    _png(distributions_figure(designs, tmp_path / "plain.png"))
    designs["open_loop_nominal"]["engagement_time_s"][:3] = np.inf
    _png(distributions_figure(designs, tmp_path / "limits.png", deadline_s=DEADLINE, temperature_limit_C=LIMIT))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["limits.png", "plain.png"]


def test_histories_figure(tmp_path):
    t = np.linspace(0.0, 0.6, 61)
    histories = {}
    for i, name in enumerate(("open_loop_nominal", "closed_loop_robust")):
        k = 3
        tau = 0.3 + 0.05 * np.arange(k)[:, None] + 0.02 * i
        histories[name] = {
            "time_s": t,
            "pressure_Pa": 1e6 * np.minimum(t / tau, 1.0),
            "slip_rad_s": 300.0 * np.clip(1.0 - (t / tau) ** 2, 0.0, None),
        }
    _png(histories_figure(histories, tmp_path / "plain.png"))
    _png(histories_figure(histories, tmp_path / "reference.png", reference_slip=(t, 300.0 * np.clip(1.0 - (t / 0.35) ** 2, 0.0, None))))


def _legend(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_designs_that_coincide_are_noted_and_drawn_in_distinct_styles(designs):
    """The robust open-loop profile can be the nominal one to within a hair: its histogram
    and its curves then hid the nominal's, with no word of it."""
    designs["open_loop_robust"] = {k: v + (0.001 if k == "engagement_time_s" else 0.0) for k, v in designs["open_loop_nominal"].items()}
    fig = distributions_figure(designs, None, deadline_s=DEADLINE)
    lock, temp = fig.axes
    assert any(t.startswith("open_loop_robust (coincides with open_loop_nominal: quantiles within 0.001 s)") for t in _legend(lock)), _legend(lock)
    assert any(t.startswith("open_loop_robust (coincides with open_loop_nominal") for t in _legend(temp)), _legend(temp)
    assert not any("closed_loop_robust (coincides" in t for t in _legend(lock))
    styles = {p.get_label(): p.get_linestyle() for p in lock.get_lines() if not p.get_label().startswith("_") and "deadline" not in p.get_label()}
    assert len(set(styles.values())) == 3, styles
    t = np.linspace(0.0, 0.6, 61)
    ramp = {"time_s": t, "pressure_Pa": 1e6 * np.minimum(t / np.array([[0.3], [0.35]]), 1.0), "slip_rad_s": 300.0 * np.clip(1 - (t / np.array([[0.3], [0.35]])) ** 2, 0, None)}
    other = {"time_s": t, "pressure_Pa": 0.8 * ramp["pressure_Pa"], "slip_rad_s": ramp["slip_rad_s"] + 50.0}
    fig = histories_figure({"open_loop_nominal": ramp, "open_loop_robust": dict(ramp), "closed_loop_robust": other}, None)
    for ax, unit in zip(fig.axes, ("MPa", "rad/s")):
        labels = _legend(ax)
        assert f"open_loop_robust (2 samples) (coincides with open_loop_nominal: max |Δ| 0 {unit})" in labels, labels
        assert "closed_loop_robust (2 samples)" in labels
        assert len({ln.get_linestyle() for ln in ax.get_lines() if ln.get_label() != "_nolegend_"}) >= 3
