"""Memory and time of the gradient of the coupled driveline + thermal model, with and
without checkpointing (issue 5).

    python benchmarks/gradient_memory.py [--quick]

Each case runs in its own process, so its peak resident memory (``ru_maxrss``) is its own.
The objective is W_f/W_ref + T_peak,smooth/T_ref + J_smooth/J_ref, differentiated with
respect to the 16 coefficients of a :class:`clutchjax.Bernstein` profile fitted to the
sigmoid ("profile"), or to those and the disc's conductivity ("profile+conductivity"); and
W_f alone with the field on ("profile:friction-work-only", timed against the coupled forward
pass too: with one-way coupling the field's reverse pass is skipped).
Reported: forward time, gradient time (value and gradient, compiled; the best of 2–3
calls), their ratio, and the peak RSS of the process.

With respect to profile parameters the grid is a constant and the heat equation is linear
in the field, so reverse mode keeps no field per thermal step: the default case is run
with and without checkpointing. With respect to a thermal parameter it keeps one field per
thermal step (15 000 × 196 kB and more) without checkpointing, so that is measured on
shortened runs (0.15 and 0.3 s) and extrapolated to 3 s from the slope, and the 3 s case
is run with checkpointing (``rollout(..., remat=True)``).
Target (issue 5): peak RSS ≤ 4 GiB for the default case, gradient/forward ≤ 5.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import subprocess
import sys
import time

from _common import machine, write_result


def child(t_end, remat, n_radial, n_axial, wrt):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import clutchjax as cj

    params = cj.default_params()
    config = cj.SimConfig(t_end_s=t_end, n_radial=n_radial, n_axial=n_axial)
    plan = cj.thermal_plan(params, config)
    start = cj.Bernstein.from_profile("sigmoid", float(params.clutch.pressure_max_Pa), 16, 1.6)

    def objective(x):
        theta, lam = x[:-1], x[-1]
        p = params
        if wrt == "profile+conductivity":
            p = dataclasses.replace(params, thermal=dataclasses.replace(params.thermal, conductivity_W_m_K=lam))
        res = cj.rollout(p, cj.Bernstein(theta, start.t_span_s), config, plan, remat)
        if wrt == "profile:friction-work-only":
            return res.metrics.friction_work_J / 1.4e5
        return res.metrics.friction_work_J / 1.4e5 + res.thermal.metrics.peak_temperature_smooth_C / 130.0 + res.metrics.peak_jerk_smooth_rad_s3 / 2.4e5

    theta = jnp.concatenate([jnp.asarray(start.coefficients), jnp.asarray([float(params.thermal.conductivity_W_m_K)])])
    fwd = jax.jit(objective)
    vg = jax.jit(jax.value_and_grad(objective))

    def best_of(fn, repeats):
        fn()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return min(times), out

    repeats = 3 if t_end <= 0.5 else 2
    t_fwd, value = best_of(lambda: jax.block_until_ready(fwd(theta + 1e-3)), repeats)
    rss_fwd = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    t_grad, (v2, g) = best_of(lambda: jax.block_until_ready(vg(theta + 1e-3)), repeats)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    ok = bool(jnp.all(jnp.isfinite(g))) and abs(float(v2) - float(value)) <= 1e-9 * abs(float(value))
    extra = {}
    if wrt == "profile:friction-work-only":
        # what the same run costs with the field computed: the forward pass the user runs anyway
        coupled = jax.jit(lambda x: cj.rollout(params, cj.Bernstein(x[:-1], start.t_span_s), config, plan, remat).thermal.metrics.peak_temperature_C)
        extra["coupled_forward_s"], _ = best_of(lambda: jax.block_until_ready(coupled(theta + 1e-3)), repeats)
        extra["gradient_over_coupled_forward"] = t_grad / extra["coupled_forward_s"]
    print(
        json.dumps(
            {
                "t_end_s": t_end,
                "remat": remat,
                "wrt": wrt,
                "grid": [n_radial, n_axial],
                "forward_s": t_fwd,
                "gradient_s": t_grad,
                "gradient_over_forward": t_grad / t_fwd,
                "peak_rss_GiB": rss,
                "peak_rss_forward_only_GiB": rss_fwd,
                "gradient_norm": float(jnp.linalg.norm(g)),
                "finite_and_consistent": ok,
                **extra,
            }
        )
    )


def run_case(*args):
    # A separate process per case, so that ru_maxrss is that case's peak.
    out = subprocess.run([sys.executable, __file__, "--child", *map(str, args)], capture_output=True, text=True, check=True)
    row = json.loads(out.stdout.strip().splitlines()[-1])
    print(
        f"t_end {row['t_end_s']:.2f} s, grid {row['grid']}, remat {row['remat']}: forward {row['forward_s']:.2f} s, gradient {row['gradient_s']:.2f} s "
        f"(ratio {row['gradient_over_forward']:.2f}), d/d {row['wrt']}, peak RSS {row['peak_rss_GiB']:.2f} GiB",
        flush=True,
    )
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="shortened runs only (no 3 s default case)")
    ap.add_argument("--profile-only", action="store_true", help="the 3 s profile gradients only (writes gradient_memory_profile.json)")
    ap.add_argument("--child", nargs=5)
    a = ap.parse_args()
    if a.child:
        t_end, remat, nr, nz, wrt = a.child
        return child(float(t_end), remat == "True", int(nr), int(nz), wrt)
    both = "profile+conductivity"
    rows = []
    if a.profile_only:
        rows = [run_case(3.0, False, 401, 61, "profile"), run_case(3.0, False, 401, 61, "profile:friction-work-only")]
        targets = {"peak_rss_GiB": 4.0, "gradient_over_forward": 5.0}
        write_result("gradient_memory_profile", {"objective": "as gradient_memory.json", "cases": rows, "targets": targets})
        return
    if not a.quick:
        rows += [run_case(3.0, False, 401, 61, "profile"), run_case(3.0, True, 401, 61, "profile")]
        # a driveline objective with the field on: the field's reverse pass is skipped (one-way coupling)
        rows.append(run_case(3.0, False, 401, 61, "profile:friction-work-only"))
    short = [run_case(0.15, False, 401, 61, both), run_case(0.3, False, 401, 61, both), run_case(0.3, True, 401, 61, both)]
    rows += short
    slope = (short[1]["peak_rss_GiB"] - short[0]["peak_rss_GiB"]) / 0.15
    extrapolated = short[1]["peak_rss_GiB"] + slope * (3.0 - 0.3)
    print(f"gradient with respect to a thermal parameter, without checkpointing, extrapolated to 3 s: {extrapolated:.1f} GiB")
    if not a.quick:
        rows.append(run_case(3.0, True, 401, 61, both))
    result = {
        "benchmark": "gradient_memory",
        "machine": machine(),
        "objective": "W_f/1.4e5 + T_smooth/130 + J_smooth/2.4e5; 16 Bernstein coefficients (sigmoid start), optionally also the conductivity; x64",
        "cases": rows,
        "no_checkpoint_rss_slope_GiB_per_s": slope,
        "no_checkpoint_3s_extrapolated_GiB": extrapolated,
        "targets": {"peak_rss_GiB": 4.0, "gradient_over_forward": 5.0},
        "note": (
            "With respect to profile parameters only, the grid is a constant and the heat equation is linear in the field, "
            "so reverse mode keeps no field per step and runs within the memory target without checkpointing; with respect "
            "to a thermal parameter it keeps one field per thermal step, and checkpointing is what keeps it within 4 GiB."
        ),
    }
    if not a.quick:
        result["default_case"] = {
            "profile_gradient_without_checkpointing": rows[0],
            "profile_gradient_with_checkpointing": rows[1],
            "friction_work_gradient_with_the_field_on": rows[2],
            "thermal_parameter_gradient_with_checkpointing": rows[-1],
        }
    write_result("gradient_memory", result)


if __name__ == "__main__":
    main()
