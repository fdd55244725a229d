"""Every validation rule of the parameter set, and parameter files round-tripping.

Every documented range at its bounds (the bound, just inside, just outside, with the message
naming the field, the value and the range) and the cross-field rules at their own boundaries
are in tests/test_ranges.py."""

import dataclasses
import json

import numpy as np
import pytest

import clutchjax as cj
from clutchjax.model.params import SUBSYSTEMS


def _replace(params, sub, **kw):
    return dataclasses.replace(params, **{sub: dataclasses.replace(getattr(params, sub), **kw)})


def _numeric_fields(tables=False):
    for name, cls in SUBSYSTEMS.items():
        for f in dataclasses.fields(cls):
            if not f.metadata.get("static") and bool(f.metadata.get("table")) == tables:
                yield name, f


def _static_fields():
    return [(n, f) for n, cls in SUBSYSTEMS.items() for f in dataclasses.fields(cls) if f.metadata.get("static")]


def test_default_set_is_valid_and_documented(params):
    assert cj.validate(params) is params
    for name, f in list(_numeric_fields()) + list(_numeric_fields(tables=True)):
        meta = f.metadata
        assert meta["unit"] and meta["doc"] and meta["source"], f"{name}.{f.name} lacks unit/doc/source"
        assert meta["why"].strip(), f"{name}.{f.name}: say why the valid range is what it is"
        assert meta["lo"] < meta["hi"], f"{name}.{f.name}"
        assert meta["source"].split(" ")[0] in ("paper", "engineering", "calibration", "published"), f"{name}.{f.name}: {meta['source']}"
    ranges = cj.parameter_ranges()
    assert set(ranges) == {f"{n}.{f.name}" for n, cls in SUBSYSTEMS.items() for f in dataclasses.fields(cls)}
    assert all(r["why"] for r in ranges.values())
    table = cj.parameter_table()
    n_rows = len(list(_numeric_fields())) + len(list(_numeric_fields(tables=True))) + len(_static_fields())
    assert table.count("\n") == n_rows + 1  # + header and rule, less the last newline


@pytest.mark.parametrize(
    "sub,field,value",
    [
        ("engine", "inertia_kg_m2", 0.0),
        ("clutch", "inertia_driving_kg_m2", -1.0),
        ("clutch", "inertia_driven_kg_m2", 0.0),
        ("fan", "inertia_kg_m2", 0.0),
        ("shafts", "input_stiffness_Nm_rad", 0.0),
        ("shafts", "output_stiffness_Nm_rad", -5.0),
        ("shafts", "input_damping_Nms_rad", -0.1),
        ("engine", "damping_Nms_rad", -1e-3),
        ("clutch", "n_pairs", 0.5),
        ("clutch", "radius_inner_m", 0.0),
    ],
)
def test_named_physical_rules(params, sub, field, value):
    with pytest.raises(cj.ParameterError, match=f"{sub}.{field} = {value:g}"):
        cj.validate(_replace(params, sub, **{field: value}))


@pytest.mark.parametrize("field,value", [("disc_speed", "fan"), ("coupling", "both")])
def test_thermal_choices(params, field, value):
    with pytest.raises(cj.ParameterError, match=f"thermal.{field} = '{value}' is not valid"):
        cj.validate(_replace(params, "thermal", **{field: value}))


def test_engine_model_must_be_known(params):
    with pytest.raises(cj.ParameterError, match="engine.model = 'turbo'.*governed, ideal"):
        cj.validate(_replace(params, "engine", model="turbo"))


def test_batched_leaves_are_checked_elementwise(params):
    cj.validate(_replace(params, "engine", speed_rpm=np.array([1000.0, 6000.0])))
    with pytest.raises(cj.ParameterError, match="engine.speed_rpm = -1"):
        cj.validate(_replace(params, "engine", speed_rpm=np.array([1000.0, -1.0])))


def test_not_a_params_object():
    with pytest.raises(cj.ParameterError, match="clutchjax.Params"):
        cj.validate({"engine": {}})


@pytest.mark.parametrize("ext", ["toml", "json"])
def test_file_round_trip(tmp_path, params, ext):
    p = _replace(params, "clutch", mu_static=0.3123456789, radius_outer_m=0.11)
    p = _replace(p, "engine", model="ideal")
    p = _replace(p, "thermal", coupling="two-way", fade_factors=(1.0, 0.95, 0.8, 0.5))
    path = cj.save_params(p, tmp_path / f"p.{ext}")
    q = cj.load_params(path)
    assert cj.params_to_dict(q) == cj.params_to_dict(p)


def test_partial_file_keeps_defaults(tmp_path, params):
    path = tmp_path / "p.toml"
    path.write_text("[clutch]\nn_pairs = 4\n")
    q = cj.load_params(path)
    assert float(q.clutch.n_pairs) == 4.0
    assert float(q.fan.inertia_kg_m2) == float(params.fan.inertia_kg_m2)


@pytest.mark.parametrize(
    "text,match",
    [
        ("[clutch]\nbogus = 1\n", "unknown key clutch.bogus"),
        ("[gearbox]\nratio = 2\n", r"unknown table \[gearbox\]"),
        ('[clutch]\nn_pairs = "two"\n', "clutch.n_pairs = 'two' must be a number"),
        ("[clutch]\nn_pairs = true\n", "must be a number"),
        ("[clutch]\nn_pairs = nan\n", "clutch.n_pairs = nan is not finite"),
        ("[clutch]\nradius_inner_m = 0.2\n", "must be greater"),
        ("[engine]\nmodel = 3\n", "must be a string"),
        ("clutch = 3\n", r"\[clutch\] must be a table"),
        ("[clutch\n", "malformed"),
        ("[thermal]\nfade_factors = 1.0\n", "must be a list of numbers"),
        ('[thermal]\nfade_factors = [1.0, "x", 1, 1]\n', "must be a list of numbers"),
    ],
)
def test_bad_files(tmp_path, text, match):
    path = tmp_path / "p.toml"
    path.write_text(text)
    with pytest.raises(cj.ParameterError, match=match):
        cj.load_params(path)


def test_bad_json_and_paths(tmp_path):
    path = tmp_path / "p.json"
    path.write_text("{not json")
    with pytest.raises(cj.ParameterError, match="malformed"):
        cj.load_params(path)
    path.write_text(json.dumps([1, 2]))
    with pytest.raises(cj.ParameterError, match="expected a table"):
        cj.load_params(path)
    with pytest.raises(cj.ParameterError, match="does not exist"):
        cj.load_params(tmp_path / "missing.toml")
    (tmp_path / "p.yaml").write_text("a: 1")
    with pytest.raises(cj.ParameterError, match="unknown extension"):
        cj.load_params(tmp_path / "p.yaml")


def test_atomic_save_leaves_no_temporary(tmp_path, params):
    cj.save_params(params, tmp_path / "p.toml")
    assert [p.name for p in tmp_path.iterdir()] == ["p.toml"]


def test_snapshot_times_must_be_a_tuple():
    with pytest.raises(cj.ParameterError, match="config.snapshot_times_s = \\[0.1\\] must be a tuple"):
        cj.SimConfig(snapshot_times_s=[0.1])


def test_default_set_is_the_shipped_paper_case(params):
    from importlib import resources

    path = resources.files("clutchjax").joinpath("data/paper_case.toml")
    assert cj.params_to_dict(cj.load_params(path)) == cj.params_to_dict(params)


def test_files_with_huge_numbers_or_binary_content(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('{"clutch": {"n_pairs": ' + "9" * 400 + "}}")
    with pytest.raises(cj.ParameterError, match="too large to be a float"):
        cj.load_params(path)
    path = tmp_path / "p.toml"
    path.write_bytes(b"[clutch]\nn_pairs = 2\n\xff\xfe\n")
    with pytest.raises(cj.ParameterError, match="not UTF-8"):
        cj.load_params(path)


def test_readme_shows_the_parameter_table_as_the_code_states_it():
    import pathlib

    readme = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    assert cj.parameter_table() in readme, "regenerate the README's parameter table from clutchjax.parameter_table()"


@pytest.mark.parametrize("old, new", sorted(cj.model.params.RENAMED_KEYS.items()))
def test_a_renamed_parameter_key_is_refused_with_its_new_name(tmp_path, old, new):
    table, key = old.split(".")
    path = tmp_path / "p.toml"
    path.write_text(f"[{table}]\n{key} = 1.0\n")
    with pytest.raises(cj.ParameterError, match=rf"{table}\.{key} is now called {new} \(same quantity and unit\)"):
        cj.load_params(path)
    new_table, new_key = new.split(".")
    assert new_table == table and hasattr(getattr(cj.default_params(), table), new_key)


def test_a_profile_with_the_old_method_name_is_refused():
    class Old:
        def raw(self, t, p_max, xp=None):
            return 0.0 * t

    with pytest.raises(cj.ParameterError, match="defines raw.*now called unclipped_Pa"):
        cj.simulate(cj.default_params(), Old(), cj.SimConfig(thermal=False, t_end_s=0.01))


def test_an_integer_beyond_the_float_range_is_refused_naming_the_field():
    # 10**400 does not convert to a float: it was an OverflowError, not a ParameterError
    # (one checker for every reader: check_number names the integer, shortened, not its float)
    with pytest.raises(cj.ParameterError, match=r"Sigmoid.rate_per_s = 1000000000\d+\.\.\. is too large to be a float; valid range \(0, 100000\]"):
        cj.Sigmoid(rate_per_s=10**400)
    with pytest.raises(cj.ParameterError, match=r"config.dt_s = -1000000000\d+\.\.\. is too large to be a float"):
        cj.SimConfig(dt_s=-(10**400))


# ---- set_param / get_param: one nested parameter by its path ---------------------------------


def test_set_param_replaces_one_field_and_shares_the_rest(params):
    p = cj.model.params.set_param(params, "clutch.mu_static", 0.3)
    assert p.clutch.mu_static == 0.3 and params.clutch.mu_static != 0.3  # a copy: the original is unchanged
    assert p.clutch.mu_coulomb == params.clutch.mu_coulomb and p.engine is params.engine and p.thermal is params.thermal
    assert cj.model.params.get_param(p, "clutch.mu_static") == 0.3
    assert cj.model.params.set_param(params, "engine.model", "ideal").engine.model == "ideal"  # a static choice too
    # the value is not checked (it may be traced): validate checks a concrete one
    bad = cj.model.params.set_param(params, "clutch.mu_static", -0.1)
    with pytest.raises(cj.ParameterError, match=r"clutch.mu_static = -0.1 is outside"):
        cj.validate(bad)


@pytest.mark.parametrize(
    "path, match",
    [
        ("clutch.colour", r"names no field of clutch; its fields: .*mu_static"),
        ("gearbox.ratio", r"names no subsystem 'gearbox'; subsystems: engine, shafts, clutch, fan, thermal"),
        ("mu_static", r"must be 'subsystem.field'"),
        ("clutch.mu_static.x", r"must be 'subsystem.field'"),
        (3, r"must be 'subsystem.field'"),
    ],
)
def test_set_param_refuses_a_path_naming_no_parameter(params, path, match):
    with pytest.raises(cj.ParameterError, match=match):
        cj.model.params.set_param(params, path, 0.3)
    with pytest.raises(cj.ParameterError, match=match):
        cj.model.params.get_param(params, path)


def test_set_param_needs_a_params_object():
    with pytest.raises(cj.ParameterError, match="params must be a clutchjax.Params, got dict"):
        cj.model.params.set_param({"clutch": {}}, "clutch.mu_static", 0.3)


def test_set_param_under_grad_jit_and_vmap(params):
    import jax

    pressure = 5e5
    capacity = lambda p: cj.model.friction.capacity_Nm(p.clutch, pressure)  # noqa: E731  T_cmax = u_s·P·(2π/3)·N·(r2³ − r1³)
    via_path = jax.grad(lambda mu: capacity(cj.model.params.set_param(params, "clutch.mu_static", mu)))(0.3)
    direct = jax.grad(capacity)(params).clutch.mu_static
    c = params.clutch
    closed = pressure * 2 * np.pi / 3 * c.n_pairs * (c.radius_outer_m**3 - c.radius_inner_m**3)
    assert float(via_path) == pytest.approx(float(direct), rel=1e-14)
    assert float(via_path) == pytest.approx(closed, rel=1e-12)
    mus = np.array([0.2, 0.3, 0.4])
    batch = jax.jit(jax.vmap(lambda mu: capacity(cj.model.params.set_param(params, "clutch.mu_static", mu))))(mus)
    np.testing.assert_allclose(np.asarray(batch), closed * mus, rtol=1e-12)


@pytest.mark.slow
def test_set_param_gradient_of_a_run_equals_the_params_gradient(params):
    import jax

    sim = cj.Simulation(params, cj.SimConfig(thermal=False, t_end_s=1.5, save_dt_s=1e-2, snapshot_times_s=()))
    work = lambda p: sim("sigmoid", p).metrics.friction_work_J  # noqa: E731
    mu = float(params.clutch.mu_static)
    via_path = jax.grad(lambda v: work(cj.model.params.set_param(params, "clutch.mu_static", v)))(mu)
    direct = jax.grad(work)(params).clutch.mu_static
    assert float(via_path) == pytest.approx(float(direct), rel=1e-10)


def test_batch_set_leaf_builds_on_set_param(params):
    from clutchjax.io.batch import get_leaf, set_leaf

    p, q = set_leaf(params, cj.Sigmoid(), "clutch.mu_static", 0.3)
    assert p == cj.model.params.set_param(params, "clutch.mu_static", 0.3) and q == cj.Sigmoid()
    p, q = set_leaf(params, cj.Sigmoid(), "profile.rate_per_s", 12.0)
    assert p is params and q == cj.Sigmoid(rate_per_s=12.0) and get_leaf(p, q, "profile.rate_per_s") == 12.0
    with pytest.raises(cj.ParameterError, match=r"names no parameter or profile field.*its fields: .*mu_static"):
        set_leaf(params, None, "clutch.colour", 1.0)
    with pytest.raises(cj.ParameterError, match=r"names no parameter or profile field \(the profile's fields: rate_per_s, midpoint_s\)"):
        get_leaf(params, cj.Sigmoid(), "profile.colour")
