"""The running-metric helpers that every peak and smooth peak is built from."""

import jax.numpy as jnp
import numpy as np
import pytest

from clutchjax.model.metrics import Peak, SmoothMax, running_peak, smooth_max_update, smooth_max_value


def test_running_peak_keeps_the_first_time_a_maximum_is_reached():
    peak = Peak(jnp.asarray(0.0), jnp.asarray(0.0))
    for t, v in enumerate([1.0, 3.0, 2.0, 3.0, -5.0]):
        peak = running_peak(peak, jnp.asarray(v), jnp.asarray(float(t)))
    assert float(peak.value) == 3.0 and float(peak.time_s) == 1.0


@pytest.mark.parametrize("beta", [0.01, 1.0, 50.0])
def test_streaming_log_sum_exp_equals_the_batch_formula(beta):
    rng = np.random.default_rng(3)
    chunks = [rng.normal(100.0, 30.0, size=n) for n in (5, 1, 17, 3)]
    acc = SmoothMax(jnp.asarray(0.0), jnp.asarray(0.0))
    for c in chunks:
        acc = smooth_max_update(acc, jnp.asarray(c), beta)
    acc = smooth_max_update(acc, jnp.asarray(42.0), beta)  # a scalar too
    x = np.concatenate(chunks + [np.array([42.0])])
    exact = x.max() + np.log(np.sum(np.exp(beta * (x - x.max())))) / beta
    assert float(smooth_max_value(acc, beta)) == pytest.approx(exact, rel=1e-13)
    # Bounds: the true maximum <= smooth maximum <= maximum + log(count)/beta.
    assert x.max() <= float(smooth_max_value(acc, beta)) <= x.max() + np.log(x.size) / beta + 1e-12


def test_the_smooth_jerk_peak_of_a_run_is_the_log_sum_exp_of_its_jerk_history():
    """peak_jerk_smooth_rad_s3 recomputed in NumPy from a history saved at every step:
    (1/β)·ln Σ exp(β·|j_k|) over the steps, and between the true peak and the peak +
    ln(steps)/β. Round-off: the streaming form rescales by the running maximum, a few ulps of
    the peak (1e-12 relative leaves room for the 6000 terms' sum)."""
    import clutchjax as cj

    cfg = cj.SimConfig(thermal=False, dt_s=2e-4, t_end_s=1.2, save_dt_s=2e-4)
    res = cj.simulate(cj.default_params(), "sigmoid", cfg)
    jerk = np.abs(np.asarray(res.history.jerk_rad_s3))[1:]  # row 0 is t = 0, before the first step
    assert jerk.size == cfg.n_steps
    beta = cfg.jerk_sharpness_s3_rad
    peak = jerk.max()
    want = peak + np.log(np.sum(np.exp(beta * (jerk - peak)))) / beta
    smooth = float(res.metrics.peak_jerk_smooth_rad_s3)
    assert smooth == pytest.approx(want, rel=1e-12)
    assert float(res.metrics.peak_jerk_rad_s3) == peak
    assert peak <= smooth <= peak + np.log(jerk.size) / beta


def test_the_continuous_peak_torque_does_not_jump_as_lockup_crosses_a_step():
    """μ_C swept finely enough that the lock-up crosses about a dozen time steps: the sampled
    peak |T_f| (on the last sliding step) jumps by a step's torque rise at each crossing, while
    peak_torque_continuous_Nm moves smoothly, and stays within that one step's rise of the
    sampled peak. The step's rise is measured here from a history saved every step, and the
    continuous form's own slope from a straight-line fit over the sweep: its scatter about
    that line must be a small fraction of the sampled peak's."""
    import jax

    import clutchjax as cj
    from clutchjax.studies.targets import free_parameters, with_free

    p = cj.default_params()
    cfg = cj.SimConfig(thermal=False, t_end_s=1.2)
    free = free_parameters(["clutch.mu_coulomb"], p)

    def peaks(mu):
        m = cj.simulate(with_free(p, free, jnp.reshape(mu, (1,))), "sigmoid", cfg).metrics
        return m.peak_torque_Nm, m.peak_torque_continuous_Nm, m.engagement_time_s

    mus = np.linspace(0.26, 0.2604, 41)
    sampled, continuous, t_lock = (np.asarray(x) for x in jax.jit(jax.vmap(peaks))(jnp.asarray(mus)))
    assert (t_lock.max() - t_lock.min()) / cfg.dt_s > 8  # the lock-up crosses several steps
    every = cj.simulate(with_free(p, free, jnp.asarray([mus[0]])), "sigmoid", cj.SimConfig(thermal=False, t_end_s=1.2, save_dt_s=cfg.dt_s))
    torque = np.abs(np.asarray(every.history.friction_torque_Nm))
    k = int(np.argmax(torque))
    rise = torque[k] - torque[k - 1]  # the sliding torque's rise over the last sliding step
    assert rise > 0.3
    assert np.all(continuous >= sampled) and np.all(continuous - sampled <= 1.5 * rise)
    line = np.polyval(np.polyfit(mus, continuous, 2), mus)
    sampled_line = np.polyval(np.polyfit(mus, sampled, 2), mus)
    scatter, sampled_scatter = np.abs(continuous - line).max(), np.abs(sampled - sampled_line).max()
    assert sampled_scatter > 0.2 * rise  # the sampled peak does jump (the check can fail)
    assert scatter < 0.02 * sampled_scatter, (scatter, sampled_scatter)
