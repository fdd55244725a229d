"""Benchmark: a 3 s driveline-only simulation at the default step, steps per second, beside
a plain-Python/NumPy loop of the same step in the same run.

    python benchmarks/driveline_speed.py      # writes benchmarks/results/driveline_speed.json

The baseline is the same semi-implicit scheme with the same stick-constraint friction, on
Python floats (the fastest way to run a scalar loop without a compiler); its friction work
is compared with the JAX result to show it is the same computation.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402


def python_loop(params, n_steps, dt, eps):
    """The driveline step of clutchjax.model.driveline on Python floats (governed engine,
    sigmoid pressure), accumulating the friction work only."""
    e, s, c, f = params.engine, params.shafts, params.clutch, params.fan
    fl = float
    kec, cec, kcv, ccv = fl(s.input_stiffness_Nm_rad), fl(s.input_damping_Nms_rad), fl(s.output_stiffness_Nm_rad), fl(s.output_damping_Nms_rad)
    ie, i1, i2, iv = fl(e.inertia_kg_m2), fl(c.inertia_driving_kg_m2), fl(c.inertia_driven_kg_m2), fl(f.inertia_kg_m2)
    ce, c1, c2, cv = fl(e.damping_Nms_rad), fl(c.damping_driving_Nms_rad), fl(c.damping_driven_Nms_rad), fl(f.damping_Nms_rad)
    kp, ki = fl(e.governor_kp_Nms_rad), fl(e.governor_ki_Nm_rad)
    w_set = cj.rpm_to_rad_s(fl(e.speed_rpm))
    t_rated = fl(e.power_limit_W)
    w_rated = cj.rpm_to_rad_s(fl(e.rated_speed_rpm))
    factor = (2 * math.pi / 3) * fl(c.n_pairs) * (fl(c.radius_outer_m) ** 3 - fl(c.radius_inner_m) ** 3)
    us, uc, g1, g2 = fl(c.mu_static), fl(c.mu_coulomb), fl(c.stribeck_speed_rad_s), fl(c.stribeck_exponent)
    w0 = cj.rpm_to_rad_s(fl(f.reference_speed_rpm))
    a, b, cc, cut = fl(f.load_scale_Nm), fl(f.load_rate), fl(f.load_offset_Nm), fl(f.cut_in_ratio)
    p_max = fl(c.pressure_max_Pa)
    inv_sum = 1 / i1 + 1 / i2
    phi_ec, phi_cv, we, w1, w2, wv = c1 * w_set / kec, 0.0, w_set, w_set, 0.0, 0.0
    xi = (ce + c1) * w_set
    wf = 0.0
    for n in range(n_steps):
        t = n * dt
        p = min(max(p_max / (1 + math.exp(-10.0 * (t + 0.5 * dt - 0.5))), 0.0), p_max)
        t_ec = kec * phi_ec + cec * (we - w1)
        t_cv = kcv * phi_cv + ccv * (w2 - wv)
        x = abs(wv) / w0
        t_v = max(a * math.exp(x / b) - cc, 0.0) if x >= cut else 0.0
        t_lim = t_rated / max(we, w_rated)
        t_e = min(max(kp * (w_set - we) + xi, 0.0), t_lim)
        xi = min(max(xi + dt * ki * (w_set - we), 0.0), t_lim)
        a_e = (t_e - t_ec - ce * we) / ie
        a_1 = (t_ec - c1 * w1) / i1
        a_2 = (-t_cv - c2 * w2) / i2
        a_v = (t_cv - cv * wv - t_v) / iv
        slip = w1 - w2
        t_stick = (slip + dt * (a_1 - a_2)) / (dt * inv_sum)
        mu = uc + (us - uc) * math.exp(-((abs(slip) / g1) ** g2))
        cap = mu * p * factor
        wdt = eps * cap + 1e-6
        t_f = 0.5 * (math.sqrt((t_stick + cap) ** 2 + wdt**2) - math.sqrt((t_stick - cap) ** 2 + wdt**2))
        we_n = we + dt * a_e
        w1_n = w1 + dt * (a_1 - t_f / i1)
        w2_n = w2 + dt * (a_2 + t_f / i2)
        wv_n = wv + dt * a_v
        wf += dt * t_f * 0.5 * ((w1 + w1_n) - (w2 + w2_n))
        phi_ec += dt * (we_n - w1_n)
        phi_cv += dt * (w2_n - wv_n)
        we, w1, w2, wv = we_n, w1_n, w2_n, wv_n
    return wf


def main():
    params = cj.default_params()
    config = cj.SimConfig(thermal=False)  # 3 s at 1e-4 s, the driveline alone
    profile = cj.Sigmoid()
    t0 = time.perf_counter()
    compiled = cj.Simulation(params, config).compile(profile)
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        result = jax.block_until_ready(compiled(profile))
        runs.append(time.perf_counter() - t0)
    jax_s = min(runs)
    n = config.n_steps
    t0 = time.perf_counter()
    wf_py = python_loop(params, n, config.dt_s, config.lockup_smoothing)
    py_s = time.perf_counter() - t0
    wf_jax = float(result.metrics.friction_work_J)
    out = {
        "case": "sigmoid, 6000 r/min, governed engine, 3 s at dt = 1e-4 s, driveline only, float64",
        "n_steps": n,
        "compile_time_s": compile_s,
        "jax_run_time_s": jax_s,
        "jax_steps_per_s": n / jax_s,
        "python_loop_time_s": py_s,
        "python_loop_steps_per_s": n / py_s,
        "speedup_jax_over_python_loop": py_s / jax_s,
        "friction_work_J_jax": wf_jax,
        "friction_work_J_python_loop": wf_py,
        "same_result_rel_diff": abs(wf_jax - wf_py) / wf_jax,
    }
    path = write_result("driveline_speed", out)
    print(f"jax: {n / jax_s:,.0f} steps/s ({jax_s * 1e3:.1f} ms for {n} steps; compile {compile_s:.2f} s)")
    print(f"python loop: {n / py_s:,.0f} steps/s ({py_s:.2f} s); jax is {py_s / jax_s:.1f}x faster")
    print(f"friction work: jax {wf_jax:.3f} J, loop {wf_py:.3f} J (rel diff {out['same_result_rel_diff']:.1e})")
    print(f"wrote {path}")
    return 0 if out["same_result_rel_diff"] < 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
