"""Measurement: the thermal solver's analytic checks and grid convergence, as numbers
(the tests in tests/test_thermal.py assert the same with tolerances). Writes
benchmarks/results/thermal_checks.json.

    python benchmarks/thermal_checks.py     # about 1 minute on 2 cores
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

import clutchjax as cj  # noqa: E402
from clutchjax.model import thermal as th  # noqa: E402


def march(grid, field, dt, n, face_heat, h, r1, r2, amb_in, amb_out=None):
    def body(f, _):
        return th.step(grid, f, dt, face_heat, h, h, r1, r2, amb_in, amb_out)[0], None

    return jax.lax.scan(body, field, None, length=n)[0]


def slab_error(params):
    """Face temperature rise of a slab heated on both faces vs Carslaw & Jaeger, at 0.6 s."""
    c, t = params.clutch, params.thermal
    nr, nz = 5, 61
    grid = th.make_grid(c, t, nr, nz)
    r1, r2 = float(c.radius_inner_m), float(c.radius_outer_m)
    r, half = np.asarray(grid.r_m), 0.5 * (r2 - r1) / (nr - 1)
    q = 2e5
    heat = q * np.pi * (np.minimum(r + half, r2) ** 2 - np.maximum(r - half, r1) ** 2)
    dt = 0.9 * th.stable_step_s(params, nr, nz, speed_rad_s=0.0)
    n = round(0.6 / dt)
    f = march(grid, jnp.full((nr, nz), 30.0), dt, n, jnp.asarray(heat), 0.0, r1, r2, 30.0)
    lam = float(t.conductivity_W_m_K)
    alpha = lam / float(t.density_kg_m3 * t.specific_heat_J_kg_K)
    L = float(t.thickness_m) / 2
    fo = alpha * n * dt / L**2
    exact = q * L / lam * (fo + 1 / 3 - 2 / math.pi**2 * sum(math.exp(-((k * math.pi) ** 2) * fo) / k**2 for k in range(1, 200)))
    return abs(float(f[2, 0]) - 30.0 - exact) / exact


def log_error(params):
    """Steady radial conduction between r = 10 and 50 mm vs T = A + B ln r (error / range)."""
    r1, r2, h = 0.01, 0.05, 400.0
    c = dataclasses.replace(params.clutch, radius_inner_m=r1, radius_outer_m=r2)
    t = dataclasses.replace(params.thermal, thickness_m=0.01)
    grid = th.make_grid(c, t, 81, 3)
    lam = float(t.conductivity_W_m_K)
    dt = 0.9 / float(th._max_rate(grid, h, h, r1, r2))
    f = march(grid, jnp.full((81, 3), 20.0), dt, int(3000.0 / dt), 0.0, h, r1, r2, 100.0, 0.0)
    a, b = np.linalg.solve(np.array([[h, h * np.log(r1) - lam / r1], [h, h * np.log(r2) + lam / r2]]), [h * 100.0, 0.0])
    exact = a + b * np.log(np.asarray(grid.r_m))
    return float(np.max(np.abs(np.asarray(f[:, 1]) - exact)) / np.ptp(exact))


def ring_error(params):
    """Thin ring (Bi ≈ 1e-3) cooling by convection vs the lumped exponential, after 30 s."""
    r1, r2, h = 0.099, 0.1, 50.0
    c = dataclasses.replace(params.clutch, radius_inner_m=r1, radius_outer_m=r2)
    t = dataclasses.replace(params.thermal, thickness_m=0.01)
    grid = th.make_grid(c, t, 5, 3)
    dt = 0.9 / float(th._max_rate(grid, h, h, r1, r2))
    n = int(30.0 / dt)
    f = march(grid, jnp.full((5, 3), 100.0), dt, n, 0.0, h, r1, r2, 30.0)
    tau = float(t.density_kg_m3 * t.specific_heat_J_kg_K) * (r2 - r1) / (2 * h)
    exact = 30.0 + 70.0 * math.exp(-n * dt / tau)
    return abs(float(jnp.mean(f)) - exact) / (exact - 30.0)


def grid_convergence(params):
    peaks = {}
    for nr, nz in ((201, 31), (401, 61), (801, 121)):
        cfg = cj.SimConfig(t_end_s=1.0, n_radial=nr, n_axial=nz, thermal_dt_s=5e-5, save_dt_s=1e-2, snapshot_times_s=())
        peaks[f"{nr}x{nz}"] = float(cj.simulate(params, "sigmoid", cfg).thermal.metrics.peak_temperature_C)
    p = list(peaks.values())
    order = math.log2(abs((p[0] - p[1]) / (p[1] - p[2])))
    return {"peak_temperature_C": peaks, "observed_order": order, "default_grid_error_K": abs(p[1] - p[2]) / (2**order - 1)}


def main():
    params = cj.default_params()
    out = {
        "slab_face_rel_error": slab_error(params),
        "log_profile_error_over_range": log_error(params),
        "lumped_ring_rel_error": ring_error(params),
        "grid_convergence": grid_convergence(params),
    }
    full = cj.simulate(params, "sigmoid", cj.SimConfig())
    tm = full.thermal.metrics
    out["paper_case_conservation_rel"] = abs(float(tm.thermal_energy_residual_J)) / float(tm.heat_in_J)
    out["paper_case_smooth_peak_bias_K"] = float(tm.peak_temperature_smooth_C - tm.peak_temperature_C)
    out["paper_case_energy_residual_rel"] = abs(float(full.metrics.energy_residual_J)) / float(full.metrics.engine_work_J)
    for k, v in out.items():
        print(k, v)
    print(f"wrote {write_result('thermal_checks', out)}")


if __name__ == "__main__":
    main()
