"""The persistent compilation cache (clutchjax.io.compile_cache, ``--no-cache``): where it lives,
that the command line fills it and gives the same numbers from it, and the ways it stays off.
No timing asserts: benchmarks/compile_cache.py measures what it saves."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest

from clutchjax import cli
from clutchjax.io import compile_cache
from clutchjax.io.compile_cache import CompilationCacheWarning, cache_dir, cache_disabled, cache_info, enable_compilation_cache

SIMULATE = ["simulate", "--no-thermal", "--t-end", "0.3", "--json"]
TIMING = ("compile_time_s", "run_time_s")
_OPTIONS = (
    "jax_compilation_cache_dir",
    "jax_persistent_cache_min_compile_time_secs",
    "jax_persistent_cache_min_entry_size_bytes",
    "jax_enable_compilation_cache",
)


def _env(**changes):
    env = {k: v for k, v in os.environ.items() if k not in (compile_cache.CACHE_DIR_ENV, compile_cache.NO_CACHE_ENV)}
    env.update(changes)
    return env


def _start(argv, env):
    return subprocess.Popen([sys.executable, "-m", "clutchjax.cli", *argv], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc):
    out, err = proc.communicate(timeout=300)
    err = "".join(line for line in err.splitlines(keepends=True) if not line.startswith("clutchjax simulate: compil"))  # the progress lines
    return proc.returncode, out, err


def _metrics(out):
    """The metrics JSON without the timing fields, as text (floats as repr: exact)."""
    d = json.loads(out)
    for key in TIMING:
        assert key in d  # still reported
        d.pop(key)
    return json.dumps(d)


def _entries(folder: Path):
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


@pytest.fixture
def jax_cache_settings():
    """Put back JAX's cache settings (and its cache handle) as they were: the in-process
    tests below switch the cache on."""
    from jax.experimental.compilation_cache import compilation_cache as jcc

    before = {k: getattr(jax.config, k) for k in _OPTIONS}
    yield
    for k, v in before.items():
        jax.config.update(k, v)
    jcc.reset_cache()


# --- (a) the command line fills the cache and gives the same numbers from it ----------


def test_second_run_from_the_cache_gives_identical_metrics(tmp_path):
    folder = tmp_path / "cache"
    env = _env(CLUTCHJAX_CACHE_DIR=str(folder))
    rc, first, err = _finish(_start(SIMULATE, env))
    assert rc == 0, err
    stored = _entries(folder)
    assert any(name.startswith("jit_rollout_unchecked-") and name.endswith("-cache") for name in stored), stored
    rc, second, err = _finish(_start(SIMULATE, env))
    assert rc == 0, err
    assert "warning" not in err, err
    assert _metrics(second) == _metrics(first)
    assert _entries(folder) == stored  # everything came from the cache: nothing new compiled


# --- (b), (c): off, or unusable -------------------------------------------------------


@pytest.mark.slow  # three CLI runs (12 s): the default suite has no room; the switch itself is tested in-process below
def test_no_cache_option_environment_and_unusable_folder(tmp_path):
    """``--no-cache`` and ``CLUTCHJAX_NO_CACHE=1`` leave
    the folder empty; a folder that cannot be created gives one warning and the run succeeds
    (the three runs in parallel)."""
    folder = tmp_path / "cache"
    folder.mkdir()
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder\n")
    runs = {
        "--no-cache": _start([*SIMULATE, "--no-cache"], _env(CLUTCHJAX_CACHE_DIR=str(folder))),
        "CLUTCHJAX_NO_CACHE=1": _start(SIMULATE, _env(CLUTCHJAX_CACHE_DIR=str(folder), CLUTCHJAX_NO_CACHE="1")),
        "unusable": _start(SIMULATE, _env(CLUTCHJAX_CACHE_DIR=str(blocker / "cache"))),
    }
    results = {name: _finish(proc) for name, proc in runs.items()}
    for name, (rc, out, err) in results.items():
        assert rc == 0, (name, err)
        assert json.loads(out)["finite"], name
    assert _entries(folder) == []
    for name in ("--no-cache", "CLUTCHJAX_NO_CACHE=1"):
        assert results[name][2] == "", (name, results[name][2])
    err = results["unusable"][2]
    assert err.count("\n") == 1 and err.startswith("clutchjax: warning: the compilation cache folder") and "running without the cache" in err, err
    assert "Traceback" not in err
    assert blocker.read_text() == "not a folder\n"
    metrics = {_metrics(out) for _, out, _ in results.values()}
    assert len(metrics) == 1


def test_unusable_folder_in_process(tmp_path, jax_cache_settings):
    before = jax.config.jax_compilation_cache_dir
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.warns(CompilationCacheWarning, match="cannot be used"):
        assert enable_compilation_cache(blocker / "cache") is None
    assert jax.config.jax_compilation_cache_dir == before


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder(tmp_path, jax_cache_settings):
    folder = tmp_path / "cache"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.warns(CompilationCacheWarning, match="cannot be used"):
            assert enable_compilation_cache(folder) is None
    finally:
        folder.chmod(0o700)


@pytest.mark.parametrize("value,off", [("1", True), ("yes", True), ("true", True), ("0", False), ("", False), (" ", False), (None, False)])
def test_no_cache_environment_values(monkeypatch, tmp_path, value, off):
    env = {} if value is None else {"CLUTCHJAX_NO_CACHE": value}
    assert cache_disabled(env) is off
    if off:
        monkeypatch.setenv("CLUTCHJAX_NO_CACHE", value)
        assert enable_compilation_cache(tmp_path / "cache") is None
        assert not (tmp_path / "cache").exists()  # nothing created either


# --- the function itself --------------------------------------------------------------


def test_enable_caches_even_tiny_programs(tmp_path, jax_cache_settings):
    folder = tmp_path / "cache"
    got = enable_compilation_cache(folder)
    assert got == folder.resolve() and folder.is_dir()
    assert jax.config.jax_compilation_cache_dir == str(got)
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 0
    assert jax.config.jax_persistent_cache_min_entry_size_bytes == -1
    assert enable_compilation_cache(folder) == got  # again: no change
    jax.block_until_ready(jax.jit(lambda x: x * 3.0 + 1.0)(jax.numpy.arange(3.0)))
    info = cache_info(folder)
    assert info["active"] and info["exists"] and info["entries"] >= 1 and info["size_bytes"] > 0
    assert info["path"] == str(folder)
    # moved elsewhere: the next compilation goes to the new folder
    other = tmp_path / "other"
    assert enable_compilation_cache(other) == other.resolve()
    jax.block_until_ready(jax.jit(lambda x: x * 5.0 - 2.0)(jax.numpy.arange(4.0)))
    assert cache_info(other)["entries"] >= 1 and not cache_info(folder)["active"]


def test_cache_info_counts_entries(tmp_path):
    folder = tmp_path / "c"
    assert cache_info(folder) == {"path": str(folder), "disabled": cache_disabled(), "active": False, "exists": False, "entries": 0, "size_bytes": 0}
    folder.mkdir()
    (folder / "jit_f-abc-cache").write_bytes(b"x" * 10)
    (folder / "jit_f-abc-atime").write_bytes(b"y" * 8)
    info = cache_info(folder)
    assert info["entries"] == 1 and info["size_bytes"] == 18 and info["exists"]


# --- (d) where the folder is ----------------------------------------------------------


def test_folder_resolution_order(monkeypatch, tmp_path):
    home = tmp_path / "home"
    assert cache_dir(environ={}, home=home) == home / ".cache" / "clutchjax" / "jax-cache"
    assert cache_dir(environ={"XDG_CACHE_HOME": "/xdg"}, home=home) == Path("/xdg/clutchjax/jax-cache")
    assert cache_dir(environ={"XDG_CACHE_HOME": "relative/x"}, home=home) == home / ".cache" / "clutchjax" / "jax-cache"  # XDG: absolute only
    assert cache_dir(environ={"XDG_CACHE_HOME": ""}, home=home) == home / ".cache" / "clutchjax" / "jax-cache"
    both = {"XDG_CACHE_HOME": "/xdg", "CLUTCHJAX_CACHE_DIR": "/mine"}
    assert cache_dir(environ=both, home=home) == Path("/mine")
    assert cache_dir(environ={**both, "CLUTCHJAX_CACHE_DIR": ""}, home=home) == Path("/xdg/clutchjax/jax-cache")
    assert cache_dir("/given", environ=both, home=home) == Path("/given")
    # the defaults: os.environ and the real home folder
    monkeypatch.delenv("CLUTCHJAX_CACHE_DIR", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(home))
    assert cache_dir() == home / ".cache" / "clutchjax" / "jax-cache"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "clutchjax" / "jax-cache"
    monkeypatch.setenv("CLUTCHJAX_CACHE_DIR", "~/c")
    assert cache_dir() == home / "c"


# --- the command line's option --------------------------------------------------------

_REQUIRED = {"sweep": ["--speed-rpm", "1000:2000:500"]}


@pytest.mark.parametrize("command", ["params", "simulate", "cycle", "reproduce", "calibrate", "optimize", "sweep", "doctor", "sensitivity"])
def test_every_command_accepts_no_cache(command):
    parser = cli.build_parser()
    extra = _REQUIRED.get(command, [])
    assert parser.parse_args([command, *extra]).no_cache is False
    assert parser.parse_args([command, *extra, "--no-cache"]).no_cache is True
    assert parser.parse_args(["--no-cache", command, *extra]).no_cache is True


def test_library_import_leaves_jax_settings_alone():
    """Importing clutchjax (all of it) switches nothing on: only callers do."""
    code = (
        "import jax, importlib, pkgutil, clutchjax\n"
        "for m in pkgutil.iter_modules(clutchjax.__path__): importlib.import_module('clutchjax.' + m.name)\n"
        "print(jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [str(os.environ.get("JAX_COMPILATION_CACHE_DIR")), "1.0"]


def test_interrupt_note_finds_the_command_after_no_cache():
    assert cli.interrupt_note(cli.command_name(["--no-cache", "sweep", "--speed-rpm", "1000:2000:500"])) == cli.interrupt_note("sweep")
    assert cli.command_name([]) == ""
