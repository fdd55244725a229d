"""The coast of a duty cycle: cost of a 10-minute cool-down on the paper's 401 x 61 grid, and
its agreement with the explicit solver, both measured in this run.

1. Agreement: the field at the end of a 1.5 s sigmoid engagement is cooled for 1 s (rim
   convection at a fixed disc speed of 300 rad/s) by the coast's scheme
   (``clutchjax.model.thermal.cool``, exact conduction with the rim sink, at several coast steps)
   and by the explicit solver of the engagements (``clutchjax.model.thermal.step``) at its stable
   step and half of it; the explicit pair is Richardson-extrapolated so that its own
   first-order time error drops out. Reported: the largest node difference [K].
2. Cost: one 600 s coast (``clutchjax.studies.cycle.run_coast``: the open clutch's driveline by Heun at
   10 ms, the field at 0.1 s, 120 saved points) from that state, median of 3 calls after
   compilation; the baseline, measured in the same run, is the explicit solver over the
   same field: its cost for 1 s of cooling times 600.

Run: ``python benchmarks/cycle_coast.py`` (about 2 minutes); writes
``benchmarks/results/cycle_coast.json``.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)

from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402
from clutchjax.model import thermal  # noqa: E402
from clutchjax.studies.cycle import CycleConfig, run_coast, coast_plan, coast_cooling, with_fade  # noqa: E402

NR, NZ = 401, 61
SPEED = 300.0  # rad/s, the disc's speed for the convection of the agreement check


def main():
    params = cj.Params()
    sim = cj.SimConfig(t_end_s=1.5, snapshot_times_s=())
    engaged = cj.simulate(params, "sigmoid", sim)
    field0 = engaged.final_state.field_C
    grid = thermal.make_grid(params.clutch, params.thermal, NR, NZ)
    c, th = params.clutch, params.thermal
    h_in = thermal.convection_coefficient(th, SPEED, c.radius_inner_m)
    h_out = thermal.convection_coefficient(th, SPEED, c.radius_outer_m)
    stable = thermal.stable_step_s(params, NR, NZ)

    def explicit(fraction, seconds=1.0):
        n = int(math.ceil(seconds / (stable * fraction)))
        run = jax.jit(
            lambda f: jax.lax.fori_loop(0, n, lambda i, f: thermal.step(grid, f, seconds / n, 0.0, h_in, h_out, c.radius_inner_m, c.radius_outer_m, 30.0)[0], f)
        )
        run(field0).block_until_ready()
        t0 = time.perf_counter()
        out = run(field0).block_until_ready()
        return out, time.perf_counter() - t0, n

    coarse, t_coarse, n_coarse = explicit(1.0)
    fine, _, _ = explicit(0.5)
    reference = 2 * fine - coarse
    cooling = coast_cooling(params, NR, NZ)
    agreement = {}
    for dt in (1.0, 0.5, 0.2, 0.1, 0.05):
        factors = thermal.cooling_factors(cooling, dt)
        steps = int(round(1.0 / dt))
        run = jax.jit(
            lambda m, steps=steps, dt=dt, factors=factors: jax.lax.fori_loop(0, steps, lambda i, m: thermal.cool(cooling, m, dt, h_in, h_out, factors)[0], m)
        )
        cooled = thermal.from_modes(cooling, run(thermal.to_modes(cooling, field0, th.ambient_temperature_C)), th.ambient_temperature_C)
        agreement[f"{dt:g}"] = {
            "vs_explicit_richardson_K": float(jnp.max(jnp.abs(cooled - reference))),
            "vs_explicit_stable_step_K": float(jnp.max(jnp.abs(cooled - coarse))),
        }
        print(f"coast step {dt:g} s: max |T - T_explicit| = {agreement[f'{dt:g}']['vs_explicit_richardson_K']:.2e} K")

    # the 10-minute coast, from the engaged state with the clutch released
    config = CycleConfig()
    faded = with_fade(params, True)
    start = dataclasses.replace(engaged.final_state, wear_depth_m=jnp.zeros((NR,)))
    plan = coast_plan(600.0, config)
    t0 = time.perf_counter()
    jax.block_until_ready(run_coast(faded, start, cooling, 600.0, plan, config))
    first = time.perf_counter() - t0
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        end, tallies, rows = jax.block_until_ready(run_coast(faded, start, cooling, 600.0, plan, config))
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    jax.block_until_ready(coast_cooling(params, NR, NZ))
    operator = time.perf_counter() - t0
    median = statistics.median(times)
    explicit_600 = t_coarse * 600.0
    print(f"600 s coast: {median:.3f} s (median of 3; first call with compilation {first:.2f} s; the operator {operator:.3f} s once per cycle)")
    print(f"explicit solver for the same 600 s: {explicit_600:.1f} s ({n_coarse} steps per simulated second), {explicit_600 / median:.0f}x")
    path = write_result(
        "cycle_coast",
        {
            "grid": [NR, NZ],
            "agreement_1s_coast": agreement,
            "explicit_steps_per_second": n_coarse,
            "coast_600s_run_s": times,
            "coast_600s_median_s": median,
            "coast_600s_first_call_s": first,
            "cooling_operator_s": operator,
            "explicit_600s_estimate_s": explicit_600,
            "speedup": explicit_600 / median,
            "coast_plan": dataclasses.asdict(plan),
            "end_max_temperature_C": float(jnp.max(end.field_C)),
            "start_max_temperature_C": float(jnp.max(start.field_C)),
            "end_fan_speed_rad_s": float(end.driveline.speed_fan_rad_s),
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
