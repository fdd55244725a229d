"""`clutchjax reproduce`: the paper's orderings on the default set, the written outputs,
and the output-folder rules."""

import csv
import json
import math

import numpy as np
import pytest

import clutchjax as cj
from clutchjax import cli
from clutchjax.report.reproduce import reproduce

P = cj.default_params()


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "run"
    summary = reproduce(out, progress=lambda m: None)
    with open(out / "table2.csv") as fh:
        rows = list(csv.DictReader(fh))
    table = {(r["metric"], r["strategy"]): float(r["ours"]) for r in rows}
    return out, summary, table


def _by_strategy(table, metric):
    return {s: table[(metric, s)] for s in ("linear", "sigmoid", "exponential", "quartic")}


def test_outputs_are_written(reproduced):
    out, summary, _ = reproduced
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        [
            "table2.md",
            "table2.csv",
            "targets.md",
            "targets.csv",
            "fig06_dynamics.png",
            "fig07_temperature_field.png",
            "fig08_node_histories.png",
            "fig09_differences_uniformity.png",
            "fig10_strategies_dynamics.png",
            "fig11_strategies_thermal.png",
        ]
    )
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    with open(out / "targets.csv") as fh:
        targets = list(csv.DictReader(fh))
    assert len(targets) == len(cj.paper.TARGETS) == 38  # every number of docs/MODEL.md §8
    assert summary["n"] == 38
    # the summary's figures are the table's: recomputed here from the CSV rows, with the
    # relative difference taken from the paper and ours columns, not from the file's own
    errs = [abs(float(r["ours"]) - float(r["paper"])) / abs(float(r["paper"])) * 100 for r in targets]
    fitted = [e for e, r in zip(errs, targets) if r["fitted"] == "True"]
    assert summary["median_abs_pct"] == pytest.approx(float(np.median(errs)), rel=1e-12)
    assert summary["worst_abs_pct"] == pytest.approx(max(errs), rel=1e-12)
    assert summary["median_abs_pct_fitted"] == pytest.approx(float(np.median(fitted)), rel=1e-12)


def test_friction_work_ordering(reproduced):
    w = _by_strategy(reproduced[2], "friction work W_f")
    assert max(w, key=w.get) == "linear"  # paper: linear highest (163.67 kJ)


@pytest.mark.xfail(strict=True, reason="ours: the three strategies that reach P_max before lock-up give W_f within 0.1 % (docs/REPRODUCTION.md)")
def test_friction_work_lowest_for_exponential(reproduced):
    w = _by_strategy(reproduced[2], "friction work W_f")
    assert min(w, key=w.get) == "exponential", w  # paper: 155.94 kJ, lowest


def test_peak_temperature_ordering(reproduced):
    t = _by_strategy(reproduced[2], "peak temperature")
    when = _by_strategy(reproduced[2], "peak temperature time")
    assert max(t, key=t.get) == "exponential" and min(t, key=t.get) == "linear"
    assert min(when, key=when.get) == "exponential"  # and earliest


JERK_REASON = "ours: the jerk is set by the acceleration drop at lock-up, alike for all four strategies (spread 2.5 %; docs/REPRODUCTION.md)"


@pytest.mark.xfail(strict=True, reason=JERK_REASON)
def test_peak_jerk_highest_for_quartic(reproduced):
    j = _by_strategy(reproduced[2], "peak jerk")
    assert max(j, key=j.get) == "quartic", j


@pytest.mark.xfail(strict=True, reason=JERK_REASON)
def test_peak_jerk_lowest_for_linear(reproduced):
    j = _by_strategy(reproduced[2], "peak jerk")
    assert min(j, key=j.get) == "linear", j


def test_peak_jerk_alike_across_strategies(reproduced):
    """What our model does show: the four peaks within a few per cent of each other."""
    j = _by_strategy(reproduced[2], "peak jerk")
    assert (max(j.values()) - min(j.values())) / max(j.values()) < 0.05, j


def test_all_cases_lock_with_the_fan_at_input_speed(reproduced):
    for case, m in reproduced[1]["cases"].items():
        assert m["locked"], case
        # momentum: the driven side and the fan reach ω_in no sooner than the largest torque
        # the clutch can carry (μ_s at P_max, Eq. 3) alone could bring them there:
        # t_lock ≥ (I_c2 + I_v)·ω_in / (μ_s·P_max·(2π/3)·N·(r2³ − r1³))
        c = P.clutch
        w_in = 6000 * math.pi / 30
        t_max = c.mu_static * c.pressure_max_Pa * (2 * math.pi / 3) * c.n_pairs * (c.radius_outer_m**3 - c.radius_inner_m**3)
        assert m["engagement_time_s"] >= (c.inertia_driven_kg_m2 + P.fan.inertia_kg_m2) * w_in / t_max, case
        assert m["engagement_time_s"] < cj.SimConfig().t_end_s, case
        assert m["final_fan_speed_rad_s"] == pytest.approx(6000 * 3.141592653589793 / 30, rel=1e-4), case


def test_out_folder_rules(tmp_path, capsys):
    existing = tmp_path / "exists"
    existing.mkdir()
    assert cli.main(["reproduce", "--out", str(existing)]) == 2
    err = capsys.readouterr().err
    assert "already exists; use --force" in err and err.count("\n") == 1
    afile = tmp_path / "file"
    afile.write_text("x")
    assert cli.main(["reproduce", "--out", str(afile), "--force"]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert cli.main(["reproduce", "--out", str(tmp_path / "no" / "such" / "dir")]) == 2
    assert "parent folder" in capsys.readouterr().err
    assert list(existing.iterdir()) == []  # nothing written on error


def test_linear_at_sweep_speeds(capsys):
    """The withheld speed sweep (paper §4.2) is not reproduced, but any speed in 1000–8000 runs.
    At 8000 r/min the fan needs more than the engine's 600 kW: the governed engine is
    power-limited and the clutch locks at the speed where the fan absorbs 600 kW."""
    out = {}
    for speed in ("1000", "8000"):
        assert cli.main(["simulate", "--strategy", "linear", "--speed-rpm", speed, "--json", "--no-thermal"]) == 0
        out[speed] = json.loads(capsys.readouterr().out)
    assert out["1000"]["locked"] is True
    assert out["1000"]["final_fan_speed_rad_s"] == pytest.approx(1000 * 3.141592653589793 / 30, rel=1e-4)
    d = out["8000"]
    assert d["locked"] is True and d["final_engine_speed_rad_s"] < 0.9 * 8000 * 3.141592653589793 / 30
    params = cj.default_params()
    w = d["final_fan_speed_rad_s"]
    fan_power = (float(cj.fan_load_Nm(params.fan, w)) + float(params.fan.damping_Nms_rad) * w) * w
    assert fan_power == pytest.approx(float(params.engine.power_limit_W), rel=0.02)
