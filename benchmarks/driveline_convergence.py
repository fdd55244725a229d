"""Measurement: convergence of the smoothed lock-up to the hard-switching reference, the
time-step dependence of the paper's raw jerk against our sensor jerk, and the gradient
checks. Writes benchmarks/results/driveline_convergence.json (the figures quoted in the
README and the closing notes).

    python benchmarks/driveline_convergence.py     # about 1 minute on 2 cores
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402

KEYS = ("engagement_time_s", "friction_work_J", "peak_torque_Nm", "peak_jerk_rad_s3")


def main():
    p = cj.default_params()
    p = dataclasses.replace(p, clutch=dataclasses.replace(p.clutch, lock_tolerance_rad_s=1e-4))
    # driveline metrics only: the field does not feed back (one-way coupling), so it is off
    ref = cj.simulate_hard_switch(p, "sigmoid", cj.SimConfig(thermal=False, dt_s=2.5e-5, t_end_s=1.3))
    table = []
    for dt in (1e-4, 5e-5, 2.5e-5):
        for eps in (1e-2, 3e-3, 1e-3, 1e-4):
            m = cj.simulate(p, "sigmoid", cj.SimConfig(thermal=False, dt_s=dt, t_end_s=1.3, lockup_smoothing=eps)).metrics
            row = {"dt_s": dt, "smoothing": eps}
            for k in KEYS:
                row[k] = float(getattr(m, k))
                row[f"{k}_rel_err"] = abs(row[k] - ref[k]) / abs(ref[k])
            table.append(row)
            print(f"dt {dt:.1e} eps {eps:.0e}: " + ", ".join(f"{k} {row[k + '_rel_err']:.1e}" for k in KEYS))
    jerk = []
    for dt in (2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5):
        m = cj.simulate(p, "sigmoid", cj.SimConfig(thermal=False, dt_s=dt, t_end_s=1.3)).metrics
        jerk.append({"dt_s": dt, "peak_raw_jerk_rad_s3": float(m.peak_raw_jerk_rad_s3), "peak_sensor_jerk_rad_s3": float(m.peak_jerk_rad_s3)})
        print(f"dt {dt:.2e}: raw d2w/dt2 peak {jerk[-1]['peak_raw_jerk_rad_s3']:.4g}, sensor jerk (tau 1 ms) {jerk[-1]['peak_sensor_jerk_rad_s3']:.6g}")
    cfg = cj.SimConfig(thermal=False, t_end_s=1.3)
    grads = []
    for name, make, x0, h in (
        ("Sigmoid.rate_per_s", lambda r: cj.Sigmoid(rate_per_s=r), 10.0, 1e-4),
        ("Linear.rate_Pa_s", lambda r: cj.Linear(rate_Pa_s=r), 793625.45, 0.05),
    ):
        for key in ("friction_work_J", "engagement_time_s", "peak_torque_Nm"):
            f = lambda x, make=make, key=key: getattr(cj.rollout(cj.default_params(), make(x), cfg).metrics, key)
            g = float(jax.grad(f)(x0))
            fd = float((f(x0 + h) - f(x0 - h)) / (2 * h))
            grads.append({"parameter": name, "metric": key, "ad": g, "central_fd": fd, "fd_step": h, "rel_err": abs(g - fd) / abs(fd)})
            print(f"d {key} / d {name}: AD {g:.8g}, FD {fd:.8g}, rel err {grads[-1]['rel_err']:.1e}")
    path = write_result(
        "driveline_convergence",
        {
            "hard_reference": {k: ref[k] for k in KEYS}
            | {"dt_s": 2.5e-5, "method": "clutchjax.sim.reference: RK4 + bisection lock-up, its own friction, fan and governor, lock tolerance 1e-4 rad/s"},
            "smoothed_vs_hard": table,
            "jerk_vs_dt": jerk,
            "gradient_checks": grads,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
