"""What a parameter or profile file may hold: never a traceback, never silently ambiguous
content (a key twice, a number that is not one), a bound on nesting and size; and the mode
of the files the atomic writers leave (the umask, as for any other new file).

(The type and range errors of the values themselves: tests/test_bad_inputs.py, test_params.py
and test_profiles.py.)
"""

import json
import os
import stat

import pytest

import clutchjax as cj
from clutchjax import cli
from clutchjax.io import files

DEEP = 100_000  # far past the parsers' recursion limit


def fill(template, *values):
    """``template`` with each ``@`` replaced by the next of ``values``."""
    parts = template.split("@")
    assert len(parts) == len(values) + 1
    return "".join(part + value for part, value in zip(parts, values)) + parts[-1]


def write(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return path


def load_error(loader, path):
    """The message of the ParameterError ``loader(path)`` raises: one line naming the file."""
    with pytest.raises(cj.ParameterError) as info:
        loader(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message, message
    return message


def cli_error(capsys, *argv):
    """The CLI's answer to a bad file: exit status 2 and one line on stderr."""
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, (rc, err)
    return err


# ---- 1. nesting ---------------------------------------------------------------------------


def nested_json(depth, key="engine"):
    return fill('{"@": ', key) + "[" * depth + "]" * depth + "}"


PARAM_DEEP = {
    "json-list": (".json", nested_json(DEEP)),
    "json-object": (".json", '{"a": ' * DEEP + "1" + "}" * DEEP),
    "toml-array": (".toml", "x = " + "[" * DEEP + "]" * DEEP + "\n"),
    "toml-inline-table": (".toml", "x = " + "{a = " * DEEP + "1" + "}" * DEEP + "\n"),
    "toml-array-in-a-table": (".toml", "[engine]\nspeed_rpm = " + "[" * 40 + "1" + "]" * 40 + "\n"),
}


@pytest.mark.parametrize("case", list(PARAM_DEEP))
def test_deeply_nested_parameter_file(tmp_path, case):
    suffix, text = PARAM_DEEP[case]
    message = load_error(cj.load_params, write(tmp_path, "p" + suffix, text))
    assert f"is nested more than {files.MAX_NESTING} levels deep; a parameter file needs 2" in message


@pytest.mark.parametrize(
    "text",
    [
        "[engine]\nspeed_rpm" + ".a" * 5000 + " = 1\n",  # dotted keys: no brackets, no parser recursion
        "[engine" + ".a" * 5000 + "]\nspeed_rpm = 1\n",  # a table header
        "[engine]\nspeed_rpm = " + "[" * 20 + "{" + "a." * 20 + "b = [1]}" + "]" * 20 + "\n",  # 22 brackets, 43 levels
    ],
    ids=["dotted-key", "table-header", "mixed"],
)
def test_toml_nested_through_dotted_keys(tmp_path, text):
    """Nesting the bracket scan cannot see (the tree walk after parsing finds it and names the key)."""
    message = load_error(cj.load_params, write(tmp_path, "p.toml", text))
    assert f"is nested more than {files.MAX_NESTING} levels deep (at engine." in message


def test_deep_nesting_limit_is_exact(tmp_path):
    """32 levels pass the nesting check (and fail later, as a wrong type); 33 do not."""
    ok = load_error(cj.load_params, write(tmp_path, "p.json", nested_json(files.MAX_NESTING - 1)))
    assert "[engine] must be a table of fields" in ok
    deep = load_error(cj.load_params, write(tmp_path, "p.json", nested_json(files.MAX_NESTING)))
    assert "is nested more than 32 levels deep" in deep


def test_brackets_inside_strings_and_comments_do_not_count(tmp_path):
    many = "[{" * 50
    toml = f'# {many}\n[engine]\nmodel = "{many}\\"{many}"  # {many}\n[fan]\n' + f"inertia_kg_m2 = 0.6 # '''{many}\n"
    assert "engine.model = " in load_error(cj.load_params, write(tmp_path, "p.toml", toml))
    assert "engine.model = " in load_error(cj.load_params, write(tmp_path, "p.toml", f"[engine]\nmodel = '''{many}\n{many}'''\n"))
    assert "engine.model = " in load_error(cj.load_params, write(tmp_path, "p.json", json.dumps({"engine": {"model": many + '"\\'}})))


def test_parser_recursion_is_caught_as_a_fallback(tmp_path, monkeypatch):
    """With the scan before parsing switched off, the parsers' RecursionError gives the same error."""
    monkeypatch.setattr(files, "_bracket_depth", lambda text, fmt: 0)
    for suffix, text in [(".json", nested_json(DEEP)), (".toml", "x = " + "[" * DEEP + "]" * DEEP + "\n")]:
        assert "levels deep" in load_error(cj.load_params, write(tmp_path, "p" + suffix, text))
    assert "levels deep" in load_error(cj.load_profile, write(tmp_path, "q.json", nested_json(DEEP, "samples")))


@pytest.mark.parametrize(
    "text",
    [
        '{"family": "linear", "rate_Pa_s": ' + "[" * DEEP + "]" * DEEP + "}",
        '{"family": "linear", "rate_Pa_s": 1, "note": ' + '{"a": ' * DEEP + "1" + "}" * DEEP + "}",
        '{"family": "linear", "rate_Pa_s": 1, "samples": ' + "[" * 33 + "]" * 33 + "}",
    ],
    ids=["list", "object-in-an-ignored-key", "just-past-the-limit"],
)
def test_deeply_nested_profile_file(tmp_path, text):
    message = load_error(cj.load_profile, write(tmp_path, "p.json", text))
    assert "is nested more than 32 levels deep; a profile file needs 3" in message


def test_deeply_nested_files_through_the_cli(capsys, tmp_path):
    assert "levels deep" in cli_error(capsys, "simulate", "--params", write(tmp_path, "p.toml", PARAM_DEEP["toml-array"][1]))
    assert "levels deep" in cli_error(capsys, "simulate", "--profile", write(tmp_path, "q.json", nested_json(DEEP, "family")))


# ---- 2. numbers too large -----------------------------------------------------------------

HUGE = "9" * 5000  # past Python's 4300-digit limit of int(str)
BIG = "9" * 400  # an int, but not a float


@pytest.mark.parametrize(
    "name,text,match",
    [
        ("p.json", fill('{"engine": {"speed_rpm": @}}', HUGE), "engine.speed_rpm is too large: an integer of 5000 digits (the limit is 4300 digits)"),
        ("p.json", fill('{"engine": {"speed_rpm": -@}}', HUGE), "engine.speed_rpm is too large: an integer of 5000 digits"),
        ("p.json", fill('{"thermal": {"fade_factors": [1, 1, @, 1]}}', HUGE), "thermal.fade_factors[2] is too large: an integer of 5000 digits"),
        ("p.json", HUGE, "the top level is too large"),
        ("p.toml", fill("[engine]\nspeed_rpm = @\n", HUGE), "engine.speed_rpm is too large: an integer of 5000 digits"),
        ("p.toml", fill("[engine]\nspeed_rpm = -@\n", "1_234" * 1500), "engine.speed_rpm is too large: an integer of 6000 digits"),
        ("p.toml", fill("[thermal]\nfade_factors = [\n  1,\n  @,\n]\n", HUGE), "thermal.fade_factors[1] is too large"),
        ("p.toml", fill('[engine]\nmodel = "@"\nspeed_rpm = @\n', HUGE, HUGE), "engine.speed_rpm is too large"),  # the digits in a string do not count
        ("p.json", fill('{"engine": {"speed_rpm": @}}', BIG), "engine.speed_rpm is too large to be a float"),
        ("p.toml", fill("[engine]\nspeed_rpm = @\n", BIG), "engine.speed_rpm is too large to be a float"),
        ("p.toml", fill("[engine]\nspeed_rpm = 0x@\n", "f" * 5000), "engine.speed_rpm is too large to be a float"),
        ("p.toml", fill("[thermal]\nfade_factors = [1, @, 1, 1]\n", BIG), "thermal.fade_factors holds a number too large to be a float"),
    ],
)
def test_integer_too_large_in_a_parameter_file(tmp_path, name, text, match):
    assert match in load_error(cj.load_params, write(tmp_path, name, text))


@pytest.mark.parametrize(
    "text,match",
    [
        (fill('{"family": "linear", "rate_Pa_s": @}', HUGE), "rate_Pa_s is too large: an integer of 5000 digits"),
        (fill('{"family": "bernstein", "coefficients": [0, @], "t_span_s": 1}', HUGE), "coefficients[1] is too large: an integer of 5000 digits"),
        (fill('{"family": "linear", "rate_Pa_s": 1, "note": @}', HUGE), "note is too large"),  # also in a key the reader ignores
        (fill('{"family": "linear", "rate_Pa_s": @}', BIG), "'rate_Pa_s' is too large to be a float"),
        (fill('{"family": "bernstein", "coefficients": [0, 1, -@], "t_span_s": 1}', BIG), "'coefficients'[2] is too large to be a float"),
    ],
)
def test_integer_too_large_in_a_profile_file(tmp_path, text, match):
    assert match in load_error(cj.load_profile, write(tmp_path, "p.json", text))


@pytest.mark.parametrize(
    "loader,name,text,match",
    [
        (cj.load_params, "p.json", '{"engine": {"speed_rpm": 1e999}}', "engine.speed_rpm = inf is not finite"),
        (cj.load_params, "p.json", '{"engine": {"speed_rpm": -1e999}}', "engine.speed_rpm = -inf is not finite"),
        (cj.load_params, "p.json", fill('{"engine": {"speed_rpm": 1@.5}}', HUGE), "engine.speed_rpm = inf is not finite"),  # a float: no digit limit
        (cj.load_params, "p.toml", "[engine]\nspeed_rpm = 1e999\n", "engine.speed_rpm = inf is not finite"),
        (cj.load_params, "p.json", '{"thermal": {"fade_factors": [1, 1e999, 1, 1]}}', "thermal.fade_factors"),
        (cj.load_profile, "q.json", '{"family": "linear", "rate_Pa_s": 1e999}', "'rate_Pa_s' must be finite"),
        (cj.load_profile, "q.json", '{"family": "bernstein", "coefficients": [0, -1e999], "t_span_s": 1}', "'coefficients' must be finite"),
    ],
)
def test_float_overflow_is_a_not_finite_error(tmp_path, loader, name, text, match):
    assert match in load_error(loader, write(tmp_path, name, text))


def test_a_value_error_from_the_validation_names_the_file(tmp_path):
    """The range checks (clutchjax.model.params.validate) do not know the file: the reader adds it."""
    path = write(tmp_path, "p.json", '{"engine": {"speed_rpm": 1e999}}')
    assert load_error(cj.load_params, path).startswith(f"{path}: engine.speed_rpm = inf")


def test_integer_too_large_through_the_cli(capsys, tmp_path):
    assert "is too large" in cli_error(capsys, "simulate", "--params", write(tmp_path, "p.toml", f"[clutch]\nn_pairs = {HUGE}\n"))
    assert "is too large" in cli_error(capsys, "simulate", "--profile", write(tmp_path, "q.json", fill('{"family": "linear", "rate_Pa_s": @}', BIG)))


# ---- 3. a key twice -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "text,match",
    [
        ('{"engine": {"speed_rpm": 1000, "speed_rpm": 2000}}', "duplicate key engine.speed_rpm; each key may appear only once"),
        ('{"engine": {"speed_rpm": 1000}, "engine": {"speed_rpm": 2000}}', "duplicate key engine;"),
        ('{"thermal": {"fade_factors": [1, {"a": 1, "a": 2}]}}', "duplicate key thermal.fade_factors[1].a;"),
        ('{"engine": {"speed_rpm": 1000, "speed_rpm": 1000}}', "duplicate key engine.speed_rpm"),  # even with the same value
    ],
)
def test_duplicate_key_in_a_json_parameter_file(tmp_path, text, match):
    assert match in load_error(cj.load_params, write(tmp_path, "p.json", text))


def test_duplicate_key_in_a_toml_parameter_file(tmp_path):
    """TOML forbids them itself: a malformed file."""
    message = load_error(cj.load_params, write(tmp_path, "p.toml", "[engine]\nspeed_rpm = 1000\nspeed_rpm = 2000\n"))
    assert "is malformed" in message


@pytest.mark.parametrize(
    "text,match",
    [
        ('{"family": "linear", "rate_Pa_s": 1e5, "rate_Pa_s": 2e6}', "duplicate key rate_Pa_s;"),
        ('{"family": "linear", "family": "quartic", "rate_Pa_s": 1e5}', "duplicate key family;"),
        ('{"family": "linear", "rate_Pa_s": 1e5, "samples": {"time_s": [0], "time_s": [1]}}', "duplicate key samples.time_s;"),
    ],
)
def test_duplicate_key_in_a_profile_file(tmp_path, text, match):
    assert match in load_error(cj.load_profile, write(tmp_path, "p.json", text))


def test_duplicate_key_through_the_cli(capsys, tmp_path):
    path = write(tmp_path, "p.json", '{"clutch": {"mu_static": 0.3, "mu_static": 0.4}}')
    assert "duplicate key clutch.mu_static" in cli_error(capsys, "simulate", "--params", path)


# ---- 4. size ------------------------------------------------------------------------------


def sparse(tmp_path, name, size):
    path = tmp_path / name
    with open(path, "wb") as fh:
        fh.truncate(size)
    return path


@pytest.mark.parametrize("loader,name,kind", [(cj.load_params, "p.toml", "parameter file"), (cj.load_profile, "q.json", "profile file")])
def test_file_too_large(tmp_path, loader, name, kind):
    path = sparse(tmp_path, name, files.MAX_FILE_BYTES + 1)
    message = load_error(loader, path)
    assert message == f"{kind} {str(path)!r} is 16777217 bytes (16.0 MiB); the limit is 16 MiB (a {kind} is a few KB)"


def test_file_at_the_size_limit_is_read(tmp_path):
    path = write(tmp_path, "p.json", b'{"clutch": {"n_pairs": 4}}'.ljust(files.MAX_FILE_BYTES))
    assert float(cj.load_params(path).clutch.n_pairs) == 4.0


def test_file_that_grows_past_the_limit_after_the_size_check(tmp_path, monkeypatch):
    """The read itself stops at the limit (a file that grows, or one whose size stat cannot tell)."""
    path = write(tmp_path, "p.json", b"{}".ljust(files.MAX_FILE_BYTES + 10))
    real_stat = type(path).stat
    small = os.stat_result((stat.S_IFREG | 0o644, 0, 0, 1, 0, 0, 2, 0, 0, 0))  # what a stat before it grew said
    monkeypatch.setattr(type(path), "stat", lambda self, **kw: small if self == path else real_stat(self, **kw))
    assert "is more than 16777216 bytes; the limit is 16 MiB" in load_error(cj.load_params, path)


def test_file_too_large_through_the_cli(capsys, tmp_path):
    err = cli_error(capsys, "simulate", "--params", sparse(tmp_path, "p.json", 20 * 2**20))
    assert "is 20971520 bytes (20.0 MiB); the limit is 16 MiB" in err


def test_unreadable_file(tmp_path, monkeypatch):
    path = write(tmp_path, "p.toml", "[clutch]\nn_pairs = 4\n")
    real_open = type(path).open

    def refuse(self, *a, **kw):
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *a, **kw)

    monkeypatch.setattr(type(path), "open", refuse)
    assert load_error(cj.load_params, path) == f"parameter file {str(path)!r} cannot be read: Permission denied"


# ---- 5. the mode of written files ---------------------------------------------------------


@pytest.fixture(params=[0o022, 0o002, 0o077], ids=["umask022", "umask002", "umask077"])
def umask(request):
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def test_written_files_have_the_mode_of_any_new_file(tmp_path, umask):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    expected = 0o666 & ~umask
    plain = tmp_path / "plain.txt"
    with open(plain, "w") as fh:  # what open() gives a new file under this umask
        fh.write("x")
    assert mode(plain) == expected
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    written = [
        cj.atomic_write_text(tmp_path / "a.txt", "text"),
        cj.atomic_save_npz(tmp_path / "a.npz", x=np.arange(3)),
        cj.atomic_save_figure(fig, tmp_path / "a.png"),
        cj.save_params(cj.default_params(), tmp_path / "p.toml"),
        cj.save_profile(cj.Linear(), tmp_path / "q.json"),
    ]
    for path in written:
        assert mode(path) == expected, (path.name, oct(mode(path)), oct(expected))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "a.png", "a.txt", "p.toml", "plain.txt", "q.json"]  # no temporaries left
    assert (tmp_path / "a.txt").read_text() == "text"
    assert np.load(tmp_path / "a.npz")["x"].tolist() == [0, 1, 2]
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_overwriting_gives_the_new_mode_and_stays_atomic(tmp_path, umask):
    path = tmp_path / "a.txt"
    path.write_text("old")
    path.chmod(0o600)  # e.g. written by an older version
    cj.atomic_write_text(path, "new")
    assert path.read_text() == "new" and mode(path) == 0o666 & ~umask


def test_temporary_name_and_cleanup(tmp_path, monkeypatch):
    """The temporary is ``.<name>.<8 characters>.clutchjax-tmp`` beside the target, and goes
    when the write fails (the target is then untouched)."""
    seen = []
    real_replace = os.replace

    def replace(src, dst):
        seen.append(os.path.basename(src))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    cj.atomic_write_text(tmp_path / "a.txt", "one")
    (name,) = seen
    assert name.startswith(".a.txt.") and name.endswith(files.TMP_SUFFIX) and len(name) == len(".a.txt.") + 8 + len(files.TMP_SUFFIX)

    def broken(fh):
        fh.write(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        files.atomic_write(tmp_path / "a.txt", broken)
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"] and (tmp_path / "a.txt").read_text() == "one"


def test_temporary_name_collision_is_retried(tmp_path, monkeypatch):
    names = iter("aaaaaaaa" + "aaaaaaaa" + "bbbbbbbb")
    monkeypatch.setattr(files.secrets, "choice", lambda chars: next(names))
    (tmp_path / f".a.txt.aaaaaaaa{files.TMP_SUFFIX}").write_text("someone else's")
    cj.atomic_write_text(tmp_path / "a.txt", "mine")
    assert (tmp_path / "a.txt").read_text() == "mine"
    assert (tmp_path / f".a.txt.aaaaaaaa{files.TMP_SUFFIX}").read_text() == "someone else's"


# ---- 6. encoding, empty files, the top level ----------------------------------------------


@pytest.mark.parametrize(
    "loader,name,content,match",
    [
        (cj.load_params, "p.json", b'{"engine": {"model": "\xe9"}}', "is not UTF-8 text: 'utf-8' codec can't decode byte 0xe9"),
        (cj.load_profile, "q.json", b"\xff\xfe{}", "is not UTF-8 text"),
        (cj.load_params, "p.toml", b"", "is empty"),
        (cj.load_params, "p.toml", b" \n\t\n", "is empty"),
        (cj.load_params, "p.json", b"", "is empty"),
        (cj.load_profile, "q.json", b"\n", "is empty"),
        (cj.load_params, "p.json", b"3", "expected a table of subsystems (engine, shafts, clutch, fan, thermal), got int"),
        (cj.load_params, "p.json", b"-2.5", "got float"),
        (cj.load_params, "p.json", b'"engine"', "got str"),
        (cj.load_params, "p.json", b"null", "got NoneType"),
        (cj.load_params, "p.json", b"true", "got bool"),
        (cj.load_params, "p.json", b'{"engine": [1000]}', "[engine] must be a table of fields, got list"),
        (cj.load_params, "p.json", b'{"engine": null}', "[engine] must be a table of fields, got NoneType"),
        (cj.load_params, "p.toml", b"engine = 1979-05-27\n", "[engine] must be a table of fields, got date"),
        (cj.load_params, "p.toml", b'engine = "governed"\n', "[engine] must be a table of fields, got str"),
        (cj.load_params, "p.toml", b"engine = [1, 2]\n", "[engine] must be a table of fields, got list"),
        (cj.load_params, "p.toml", b"[engine]\nspeed_rpm = 1979-05-27\n", "engine.speed_rpm = datetime.date(1979, 5, 27) must be a number"),
        (cj.load_params, "p.toml", b"[engine]\nspeed_rpm = 1979-02-30\n", "is malformed: Invalid date or datetime"),
        (cj.load_params, "p.json", b'{"engine": {}} {"fan": {}}', "is malformed: Extra data"),
        (cj.load_profile, "q.json", b"3", "a profile file must hold a JSON object, got int"),
        (cj.load_profile, "q.json", b"null", "a profile file must hold a JSON object, got NoneType"),
        (cj.load_profile, "q.json", b'"linear"', "a profile file must hold a JSON object, got str"),
        (cj.load_profile, "q.json", b'{"family": ["linear"]}', "'family' = ['linear'] must be one of"),
        (cj.load_profile, "q.json", b'{"family": {"linear": 1}}', "'family' = {'linear': 1} must be one of"),
        (cj.load_profile, "q.json", b'{"family": null}', "'family' = None must be one of"),
        (cj.load_profile, "q.json", b'{"rate_Pa_s": 1e5}', "'family' = None must be one of"),
    ],
)
def test_encoding_empty_and_top_level(tmp_path, loader, name, content, match):
    assert match in load_error(loader, write(tmp_path, name, content))


def test_a_toml_file_with_only_comments_keeps_the_defaults(tmp_path):
    """Not empty: someone wrote it on purpose."""
    assert cj.params_to_dict(cj.load_params(write(tmp_path, "p.toml", "# all defaults\n"))) == cj.params_to_dict(cj.default_params())


@pytest.mark.parametrize(
    "name,text",
    [
        ("p.json", '{"eng\\nine": {}}'),
        ("p.toml", '"eng\\nine" = 1\n'),
        ("p.toml", '[engine]\n"speed\\r\\nrpm" = 1\n'),
    ],
)
def test_messages_stay_on_one_line(tmp_path, name, text):
    message = load_error(cj.load_params, write(tmp_path, name, text))
    assert "\\n" in message and "\r" not in message


def test_a_huge_value_gives_a_short_message(tmp_path):
    path = write(tmp_path, "p.toml", "[engine]\nspeed_rpm = [" + ", ".join(["1"] * 100_000) + "]\n")
    message = load_error(cj.load_params, path)
    assert len(message) <= 1000 and message.endswith("must be a number") and " ... " in message


def test_valid_files_still_read(tmp_path, params):
    """The checks leave a valid file alone: round trips in both formats, a profile file with
    its samples (3 levels), an integer of as many digits as allowed."""
    import numpy as np

    for ext in ("toml", "json"):
        path = cj.save_params(params, tmp_path / f"p.{ext}")
        assert cj.params_to_dict(cj.load_params(path)) == cj.params_to_dict(params)
    path = cj.save_profile(cj.Bernstein(np.array([0.0, 0.5, 1.0]), 1.2), tmp_path / "q.json", 1.0e6, note="[{ brackets in a note }]")
    assert json.loads(path.read_text())["samples"]
    assert type(cj.load_profile(path)) is cj.Bernstein
    path = write(tmp_path, "big.json", fill('{"family": "linear", "rate_Pa_s": 1@, "note": @}', "0" * 10, "9" * files.MAX_INT_DIGITS))
    assert float(cj.load_profile(path).rate_Pa_s) == 1e10  # an integer of 4300 digits is at the limit, not past it
