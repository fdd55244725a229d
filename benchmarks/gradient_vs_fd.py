"""Reverse-mode gradient against central finite differences, for K = 8, 16, 32 profile
parameters (issue 5).

    python benchmarks/gradient_vs_fd.py

The objective is the optimiser's own (clutchjax.studies.profile_optimization.make_loss: the dominance
loss against the sigmoid strategy, on its reduced grid 21 × 61 over 2 s, coupled driveline +
thermal), as a function of K Bernstein coefficients fitted to the sigmoid. For each K: the time of one
compiled value-and-gradient call, the time of a central-difference gradient (2K compiled
forward calls, one after the other, and the same 2K as one vmapped batch), their ratios,
and the largest relative difference between the two gradients (h = 1e-6 on coefficients
in [0, 1]). Each time is the best of three calls after compilation.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from _common import machine, write_result  # noqa: E402

import clutchjax as cj  # noqa: E402
from clutchjax.studies import profile_optimization as P  # noqa: E402


def best_of(fn, repeats=3):
    jax.block_until_ready(fn())
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times), out


def measure(params, k):
    settings = P.Settings(knots=k)
    problem = P.build_problem(params, settings)
    i = P.STRATEGY_NAMES.index("sigmoid")
    args = [jnp.asarray(problem[key][i]) for key in ("t_span_s", "reference", "deadline_s", "weights")]
    loss = P.make_loss(params, settings)
    theta = jnp.clip(jnp.asarray(problem["theta0"][i]), 0.05, 0.95)  # inside the box: no clipped coefficient
    f = jax.jit(lambda th: loss(th, *args)[0])
    vg = jax.jit(jax.value_and_grad(lambda th: loss(th, *args)[0]))
    h = 1e-6
    eye = h * jnp.eye(k)
    batched = jax.jit(jax.vmap(f))

    def fd_loop():
        return jnp.stack([(f(theta + eye[j]) - f(theta - eye[j])) / (2 * h) for j in range(k)])

    def fd_batched():
        v = batched(jnp.concatenate([theta + eye, theta - eye]))
        return (v[:k] - v[k:]) / (2 * h)

    t_fwd, _ = best_of(lambda: f(theta))
    t_ad, (_, g_ad) = best_of(lambda: vg(theta))
    t_fd, g_fd = best_of(fd_loop, 2)
    t_fdb, g_fdb = best_of(fd_batched, 2)
    scale = float(jnp.max(jnp.abs(g_ad)))
    row = {
        "K": k,
        "forward_s": t_fwd,
        "ad_gradient_s": t_ad,
        "fd_gradient_loop_s": t_fd,
        "fd_gradient_vmapped_s": t_fdb,
        "fd_loop_over_ad": t_fd / t_ad,
        "fd_vmapped_over_ad": t_fdb / t_ad,
        "ad_over_forward": t_ad / t_fwd,
        "max_abs_diff_over_max_grad": float(jnp.max(jnp.abs(g_ad - g_fd))) / scale,
        "median_rel_diff": float(np.median(np.abs(np.asarray(g_ad - g_fd)) / np.maximum(np.abs(np.asarray(g_ad)), 1e-30))),
    }
    print(
        f"K {k:2d}: forward {t_fwd:.3f} s, AD {t_ad:.3f} s ({t_ad / t_fwd:.1f}x forward), FD {t_fd:.3f} s loop / {t_fdb:.3f} s vmapped "
        f"({t_fd / t_ad:.1f}x / {t_fdb / t_ad:.1f}x AD); |AD − FD| ≤ {row['max_abs_diff_over_max_grad']:.2e} of max|grad|",
        flush=True,
    )
    return row


def main():
    params = cj.default_params()
    rows = [measure(params, k) for k in (8, 16, 32)]
    write_result(
        "gradient_vs_fd",
        {
            "benchmark": "gradient_vs_fd",
            "machine": machine(),
            "objective": "clutchjax.studies.profile_optimization dominance loss vs sigmoid, 21 x 61 grid, 2 s, Bernstein K coefficients, x64",
            "rows": rows,
            "baseline_same_run": "the finite-difference gradient of each row is the baseline for its AD gradient",
        },
    )


if __name__ == "__main__":
    main()
