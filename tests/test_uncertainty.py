"""The uncertainty file format and the sampling of parameter sets from it (no simulation)."""

import copy
import dataclasses
import json
import tomllib

import jax
import numpy as np
import pytest
from scipy import stats
from scipy.special import ndtri

from clutchjax.model.params import ParameterError, default_params, get_param, set_param, validate
from clutchjax.studies.uncertainty import (
    DEFAULT_FILE,
    UNCERTAINTY_FORMAT,
    Spread,
    Uncertainty,
    check_disjoint,
    default_uncertainty,
    load_uncertainty,
    member,
    sample_params,
    uncertainty_from_dict,
)


@pytest.fixture(scope="module")
def nominal():
    return default_params()


@pytest.fixture(scope="module")
def default():
    return default_uncertainty()


def _raw():
    """The built-in file's contents as a dict, to mutate."""
    with open(DEFAULT_FILE, "rb") as fh:
        return tomllib.load(fh)


def _entry(data, path):
    return next(e for e in data["parameter"] if e["path"] == path)


def test_default_loads(default):
    assert len(default.parameters) == 5
    assert default.fade is True
    assert default.paths == ("clutch.mu_static", "clutch.mu_coulomb", "fan.load_scale_Nm", "fan.inertia_kg_m2", "thermal.initial_temperature_C")
    assert default.correlations == (("friction", 1.0),)
    assert default.source == "built-in default"
    assert all(s.distribution == "uniform" for s in default.parameters)
    temp = default.parameters[4]
    assert (temp.kind, temp.low, temp.high) == ("range", 20.0, 80.0)
    lines = default.describe()
    assert len(lines) == 5
    assert lines[0] == "clutch.mu_static: uniform ±15 % of 0.308 (group friction, rho 1)"
    assert lines[4] == "thermal.initial_temperature_C: uniform on [20, 80] °C"


def test_to_dict_round_trip(default):
    d = default.to_dict()
    assert d["format"] == UNCERTAINTY_FORMAT
    text = json.dumps(d, allow_nan=False)
    assert uncertainty_from_dict(json.loads(text)) == default


def test_default_samples_lie_in_their_bounds(default, nominal):
    n = 2000
    batched, draws = sample_params(default, nominal, n, seed=7)
    assert draws.shape == (n, 5) and draws.dtype == np.float64
    for j, s in enumerate(default.parameters):
        x = draws[:, j]
        if s.kind == "range":
            lo, hi = s.low, s.high
        else:
            nom = get_param(nominal, s.path)
            lo, hi = nom - s.spread * abs(nom), nom + s.spread * abs(nom)
        assert np.all((x >= lo) & (x <= hi)), s.path
        width = hi - lo
        se = width / np.sqrt(12.0) / np.sqrt(n)
        assert abs(x.mean() - (lo + hi) / 2) < 3 * se, s.path
        assert x.min() - lo < 0.02 * width and hi - x.max() < 0.02 * width, s.path
        np.testing.assert_array_equal(np.asarray(get_param(batched, s.path)), x)


def test_rho_one_moves_together(default, nominal):
    _, draws = sample_params(default, nominal, 500, seed=3)
    dev_s = draws[:, 0] / nominal.clutch.mu_static - 1
    dev_c = draws[:, 1] / nominal.clutch.mu_coulomb - 1
    np.testing.assert_allclose(dev_s, dev_c, rtol=0, atol=1e-12)
    assert dev_s.std() > 0.05  # they do move
    # the ratio (the Stribeck drop) stays nominal
    np.testing.assert_allclose(draws[:, 1] / draws[:, 0], nominal.clutch.mu_coulomb / nominal.clutch.mu_static, rtol=1e-12)


def _correlated(rho, group_paths, other="fan.inertia_kg_m2"):
    params = tuple(Spread(p, "uniform", "relative", 0.1, group="g") for p in group_paths) + (Spread(other, "uniform", "relative", 0.05),)
    return Uncertainty(params, (("g", rho),), fade=False, source="test")


def _normal_scores(u, params, draws):
    """The standard normals behind uniform draws: ndtri of each draw's place in its interval."""
    out = np.empty_like(draws)
    for j, s in enumerate(u.parameters):
        nom = get_param(params, s.path)
        lo, hi = nom - s.spread * abs(nom), nom + s.spread * abs(nom)
        out[:, j] = ndtri((draws[:, j] - lo) / (hi - lo))
    return out


def test_copula_correlation(nominal):
    u = _correlated(0.5, ("clutch.mu_static", "fan.load_scale_Nm"))
    _, draws = sample_params(u, nominal, 4000, seed=11)
    z = _normal_scores(u, nominal, draws)
    c = np.corrcoef(z.T)
    assert abs(c[0, 1] - 0.5) < 0.05
    assert abs(c[0, 2]) < 0.05 and abs(c[1, 2]) < 0.05  # the ungrouped one is independent
    # the rank correlation of the uniforms themselves: (6/π) asin(rho/2) for a Gaussian copula
    assert abs(stats.spearmanr(draws[:, 0], draws[:, 1]).statistic - 6 / np.pi * np.arcsin(0.25)) < 0.05


def test_copula_negative_three_members(nominal):
    u = _correlated(-0.3, ("clutch.mu_static", "clutch.mu_coulomb", "fan.load_scale_Nm"), other="engine.inertia_kg_m2")
    _, draws = sample_params(u, nominal, 4000, seed=5)
    c = np.corrcoef(_normal_scores(u, nominal, draws).T)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        assert abs(c[i, j] + 0.3) < 0.05
    # rho = -1 with two members: mirror images
    u = _correlated(-1.0, ("clutch.mu_static", "fan.load_scale_Nm"))
    _, draws = sample_params(u, nominal, 200, seed=5)
    z = _normal_scores(u, nominal, draws)
    np.testing.assert_allclose(z[:, 0], -z[:, 1], atol=1e-6)


def test_truncated_normal_stays_in_range(nominal):
    # fan inertia 0.61 kg·m², valid [0.05, 10]: a σ of 2 kg·m² would go below 0.05 a third of the time
    # initial temperature 30 °C, valid (0, 500]: an open end
    u = Uncertainty(
        (
            Spread("fan.inertia_kg_m2", "normal", "absolute", 2.0),
            Spread("thermal.initial_temperature_C", "normal", "absolute", 100.0),
            Spread("thermal.ambient_temperature_C", "uniform", "relative", 1.0),  # [0, 60] cut to (0, 60]
        ),
        fade=False,
        source="test",
    )
    n = 4000
    batched, draws = sample_params(u, nominal, n, seed=2)
    validate(batched)
    x, t, a = draws.T
    assert np.all((x >= 0.05) & (x <= 10.0)) and x.min() < 0.06
    assert np.all((t > 0) & (t <= 500.0)) and t.min() < 1.0
    assert np.all((a > 0) & (a <= 60.0))
    # the shape is the truncated normal's
    lo, hi = (0.05 - 0.61) / 2.0, (10.0 - 0.61) / 2.0
    ref = stats.truncnorm(lo, hi, loc=0.61, scale=2.0)
    assert abs(x.mean() - ref.mean()) < 3 * ref.std() / np.sqrt(n)
    assert stats.kstest(x, ref.cdf).pvalue > 1e-3


def test_streams(default, nominal):
    _, a = sample_params(default, nominal, 300, seed=1)
    _, b = sample_params(default, nominal, 300, seed=1, stream="train")
    _, test = sample_params(default, nominal, 300, seed=1, stream="test")
    _, other = sample_params(default, nominal, 300, seed=2)
    np.testing.assert_array_equal(a, b)
    assert not np.any(np.all(a == test, axis=1))
    assert not np.array_equal(a, other)
    check_disjoint(a, test)
    with pytest.raises(ParameterError, match="sample 2 of the second set equals sample 5 of the first"):
        check_disjoint(a, np.concatenate([test[:2], a[5:6], test[2:]]))
    with pytest.raises(ParameterError, match="same number of columns"):
        check_disjoint(a, test[:, :3])


def test_member(default, nominal):
    batched, draws = sample_params(default, nominal, 50, seed=4)
    for i in (0, 17, 49):
        p = member(batched, i)
        validate(p)
        assert all(np.ndim(leaf) == 0 for leaf in jax.tree_util.tree_leaves(p))
        for j, path in enumerate(default.paths):
            assert get_param(p, path) == draws[i, j]
        assert p.thermal.coupling == "two-way"
        assert p.engine == nominal.engine and p.clutch.radius_outer_m == nominal.clutch.radius_outer_m
    with pytest.raises(IndexError):
        member(batched, 50)
    uneven = set_param(batched, "engine.speed_rpm", np.full(3, 6000.0))
    with pytest.raises(ParameterError, match="not one batch"):
        member(uneven, 0)


def test_fade_and_validate(default, nominal):
    batched, _ = sample_params(default, nominal, 20, seed=0)
    assert validate(batched) is batched
    assert nominal.thermal.coupling == "one-way" and batched.thermal.coupling == "two-way"
    still, _ = sample_params(dataclasses.replace(default, fade=False), nominal, 20, seed=0)
    assert still.thermal.coupling == "one-way"
    assert still.fan.load_rate == nominal.fan.load_rate  # untouched leaves stay plain scalars


def test_sample_errors(default, nominal):
    for kwargs, text in (
        (dict(n=0, seed=0), "n = 0"),
        (dict(n=True, seed=0), "n = True"),
        (dict(n=10, seed=-1), "seed = -1"),
        (dict(n=10, seed=0, stream="val"), "stream = 'val'"),
    ):
        with pytest.raises(ParameterError, match=text):
            sample_params(default, nominal, **kwargs)
    batched, _ = sample_params(default, nominal, 5, seed=0)
    with pytest.raises(ParameterError, match="must be one number"):
        sample_params(default, batched, 5, seed=0)
    zero = set_param(nominal, "fan.damping_Nms_rad", 0.0)
    with pytest.raises(ParameterError, match="fan.damping_Nms_rad: a relative spread of the nominal 0 is zero"):
        sample_params(Uncertainty((Spread("fan.damping_Nms_rad", "uniform", "relative", 0.1),)), zero, 5, seed=0)
    # a cross-field rule of validate: r1 must stay below r2 = 0.1 m
    wide = Uncertainty((Spread("clutch.radius_inner_m", "uniform", "range", 0.0, 0.05, 0.2),), fade=False)
    with pytest.raises(ParameterError, match="radius_outer_m .* must be greater than clutch.radius_inner_m"):
        sample_params(wide, nominal, 200, seed=0)


def _set(*keys, value):
    """A mutation setting data[k0][k1]... = value (an int key indexes a list; a str key with a
    path selects the [[parameter]] of that path)."""

    def mutate(data):
        target = data
        for k in keys[:-1]:
            target = _entry(target, k) if isinstance(k, str) and "." in k else target[k]
        target[keys[-1]] = value

    return mutate


def _delete(*keys):
    def mutate(data):
        target = data
        for k in keys[:-1]:
            target = _entry(target, k) if isinstance(k, str) and "." in k else target[k]
        del target[keys[-1]]

    return mutate


def _append(key, value):
    return lambda data: data.setdefault(key, []).append(copy.deepcopy(value))


MU = "clutch.mu_static"
TEMP = "thermal.initial_temperature_C"
BAD = [
    (_set("colour", value="red"), "unknown key 'colour'"),
    (_set("format", value="clutchjax-uncertainty/2"), "format = 'clutchjax-uncertainty/2'"),
    (_set("fade", value="yes"), "fade = 'yes'"),
    (_set("fade", value=1), "fade = 1"),
    (_set("parameter", value=[]), "parameter = []"),
    (_set("parameter", value="clutch.mu_static"), "parameter = 'clutch.mu_static'"),
    (_set("parameter", 0, value="clutch.mu_static"), "parameter 1 = 'clutch.mu_static'"),
    (_set("parameter", 2, "path", value="fan.load_scale"), "path = 'fan.load_scale' is not a parameter; valid ones include engine."),
    (_set("parameter", 2, "path", value=3), "path = 3"),
    (_set("parameter", 2, "path", value="thermal.fade_factors"), "path = 'thermal.fade_factors' is a table"),
    (_set("parameter", 2, "path", value="thermal.coupling"), "path = 'thermal.coupling' is a choice"),
    (_set("parameter", 2, "path", value="clutch.n_pairs"), "path = 'clutch.n_pairs' is a count"),
    (_set("parameter", 2, "path", value="fan.inertia_kg_m2"), "fan.inertia_kg_m2: path = 'fan.inertia_kg_m2' is given twice"),
    (_set(MU, "distribution", value="lognormal"), "clutch.mu_static: distribution = 'lognormal' must be one of uniform, normal"),
    (_set(MU, "sigma", value=0.1), "clutch.mu_static: unknown key 'sigma'"),
    (_set(MU, "range", value=[0.2, 0.4]), "clutch.mu_static: give exactly one of spread"),
    (_delete(MU, "spread"), "clutch.mu_static: give exactly one of spread"),
    (_set(MU, "spread", value=0.0), "clutch.mu_static: spread = 0 is outside the valid range (0, 1]"),
    (_set(MU, "spread", value=1.5), "clutch.mu_static: spread = 1.5 is outside the valid range (0, 1]"),
    (_set(MU, "spread", value=True), "clutch.mu_static: spread = True must be a number, not a bool"),
    (_set(MU, "spread", value="15 %"), "clutch.mu_static: spread = '15 %' must be a number"),
    (_set(MU, "spread", value=float("inf")), "clutch.mu_static: spread = inf must be a finite number"),
    (_set(MU, "kind", value="percent"), "clutch.mu_static: kind = 'percent' must be relative or absolute"),
    (_set(MU, "kind", value="range"), "clutch.mu_static: kind = 'range' must be relative or absolute"),
    (lambda d: _entry(d, MU).update(kind="absolute", spread=-0.01), "clutch.mu_static: spread = -0.01 is outside the valid range (0, inf)"),
    (lambda d: _entry(d, MU).update(kind="absolute", spread=float("nan")), "clutch.mu_static: spread = nan must be a finite number"),
    (_set(MU, "group", value=3), "clutch.mu_static: group = 3 must be text"),
    (_set(TEMP, "distribution", value="normal"), "thermal.initial_temperature_C: distribution = 'normal' with range"),
    (_set(TEMP, "range", value=[80.0, 20.0]), "thermal.initial_temperature_C: range = [80, 20] must be increasing"),
    (_set(TEMP, "range", value=[0.0, 80.0]), "thermal.initial_temperature_C: range low = 0 is outside the valid range (0, 500] °C"),
    (_set(TEMP, "range", value=[20.0, 600.0]), "thermal.initial_temperature_C: range high = 600 is outside the valid range (0, 500] °C"),
    (_set(TEMP, "range", value=[20.0]), "thermal.initial_temperature_C: range = [20.0] must be [low, high]"),
    (_set(TEMP, "range", value=[20.0, True]), "thermal.initial_temperature_C: range[1] = True must be a number, not a bool"),
    (_set(TEMP, "kind", value="absolute"), "thermal.initial_temperature_C: kind = 'absolute' goes with spread"),
    (_set("correlation", 0, "rho", value=1.5), "correlation friction: rho = 1.5 is outside the valid range [-1, 1]"),
    (_set("correlation", 0, "rho", value=-2), "correlation friction: rho = -2 is outside the valid range [-1, 1]"),
    (_set("correlation", 0, "rho", value=False), "correlation friction: rho = False must be a number, not a bool"),
    (_delete("correlation", 0, "rho"), "correlation friction: no rho"),
    (_set("correlation", 0, "weight", value=1), "correlation friction: unknown key 'weight'"),
    (_set("correlation", 0, "group", value="fan"), "correlation fan: group = 'fan' is used by 0 parameter(s)"),
    (_set("correlation", 0, "group", value=7), "correlation 1: group = 7"),
    (_set("correlation", value={"group": "friction"}), "correlation = {'group': 'friction'} must be a list"),
    (_append("correlation", {"group": "friction", "rho": 0.5}), "correlation friction: group = 'friction' has two [[correlation]] entries"),
    (_delete("correlation"), "parameter clutch.mu_static: group = 'friction' has no [[correlation]] entry"),
    (_set(MU, "group", value="lonely"), "correlation friction: group = 'friction' is used by 1 parameter(s)"),
    (
        lambda d: (_entry(d, "fan.load_scale_Nm").update(group="friction"), d["correlation"][0].update(rho=-0.7)),
        "correlation friction: rho = -0.7 is outside the valid range [-0.5, 1] for a group of 3 parameters",
    ),
]


@pytest.mark.parametrize("mutate, text", BAD, ids=[t for _, t in BAD])
def test_rejects(mutate, text):
    data = _raw()
    mutate(data)
    with pytest.raises(ParameterError) as e:
        uncertainty_from_dict(data, source="my.toml")
    message = str(e.value)
    assert "\n" not in message
    assert message.startswith("my.toml: ")
    assert text in message


def test_accepts_variants(nominal):
    data = _raw()
    _entry(data, "fan.inertia_kg_m2").update(distribution="normal", kind="absolute", spread=0.02)
    del data["format"], data["fade"]
    u = uncertainty_from_dict(data, source="x")
    assert u.fade is True and u.source == "x"
    assert u.parameters[3] == Spread("fan.inertia_kg_m2", "normal", "absolute", 0.02)
    assert u.describe(nominal)[3] == "fan.inertia_kg_m2: normal σ 0.02 kg·m² around 0.61 kg·m², truncated to the valid range"


def test_load_files(tmp_path):
    good = tmp_path / "u.json"
    good.write_text(json.dumps(_raw()))
    u = load_uncertainty(good)
    assert u.source == f"uncertainty file {str(good)!r}"
    assert u.parameters == default_uncertainty().parameters
    toml = tmp_path / "u.toml"
    toml.write_text(DEFAULT_FILE.read_text())
    assert load_uncertainty(toml).parameters == u.parameters

    broken = tmp_path / "broken.toml"
    broken.write_text('format = "clutchjax-uncertainty/1"\n[[parameter]\npath = "clutch.mu_static"\n')
    with pytest.raises(ParameterError, match="broken.toml.*malformed"):
        load_uncertainty(broken)
    missing = tmp_path / "missing.toml"
    with pytest.raises(ParameterError, match="missing.toml.*does not exist"):
        load_uncertainty(missing)
    wrong = tmp_path / "u.yaml"
    wrong.write_text("x: 1\n")
    with pytest.raises(ParameterError, match="u.yaml.*unknown extension"):
        load_uncertainty(wrong)
    bad = tmp_path / "bad.toml"
    bad.write_text(DEFAULT_FILE.read_text().replace("spread = 0.10", "spread = 10.0"))
    with pytest.raises(ParameterError) as e:
        load_uncertainty(bad)
    assert str(bad) in str(e.value) and "fan.load_scale_Nm: spread = 10" in str(e.value) and "(0, 1]" in str(e.value)
