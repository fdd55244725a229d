"""Tests run in float64 (the library itself never flips global flags), with a persistent
compilation cache of their own for the session."""

import os
import shutil
import tempfile

import jax
import pytest

jax.config.update("jax_enable_x64", True)

TEST_CACHE_DIR_ENV = "CLUTCHJAX_TEST_CACHE_DIR"


def pytest_xdist_auto_num_workers(config):
    """``-n auto`` (pyproject's addopts): one worker per core this process may run on, at
    most 4. XLA compiles mostly on one thread, so two workers on two cores take the suite from
    817 s to 609 s (measured on this machine, 2026-12-24); more than 4 would mostly add memory
    (a worker holds 1-3 GB while it compiles)."""
    return max(1, min(len(os.sched_getaffinity(0)), 4))


@pytest.fixture(autouse=True, scope="session")
def _session_compilation_cache():
    """One persistent compilation cache for the whole session, in a fresh temporary folder
    removed at the end: a program that several test modules compile (each starts with empty
    in-memory caches, below) is compiled once and then loaded. ``CLUTCHJAX_CACHE_DIR`` points
    there too, so the command line run in-process, its subprocesses and the notebooks' kernels
    use it instead of the user's cache folder. ``CLUTCHJAX_NO_CACHE=1 pytest`` runs without
    any persistent cache.

    ``CLUTCHJAX_TEST_CACHE_DIR=DIR pytest`` uses ``DIR`` instead (created, and kept): .ci/run
    points its default suite, its slow suite and its command-line stages at one fresh folder,
    so that a program one of them compiled the others load (results are bit-identical, since
    an entry is keyed on the program it was compiled from)."""
    from clutchjax.io.compile_cache import CACHE_DIR_ENV, enable_compilation_cache

    shared = os.environ.get(TEST_CACHE_DIR_ENV)
    if shared:
        os.makedirs(shared, exist_ok=True)
        folder = shared
    else:
        folder = tempfile.mkdtemp(prefix="clutchjax-test-jax-cache-")
    before = os.environ.get(CACHE_DIR_ENV)
    os.environ[CACHE_DIR_ENV] = folder
    enable_compilation_cache(folder)
    yield
    if before is None:
        os.environ.pop(CACHE_DIR_ENV, None)
    else:
        os.environ[CACHE_DIR_ENV] = before
    if not shared:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="session")
def params():
    import clutchjax as cj

    return cj.default_params()


@pytest.fixture(autouse=True, scope="module")
def _fresh_compilation_caches():
    """Each test module starts with empty compilation caches, so the suite's one process
    does not accumulate hundreds of compiled scans (the suite crashed in XLA's compiler
    once they piled up)."""
    yield
    from clutchjax.studies.profile_optimization import clear_compiled

    clear_compiled()
    jax.clear_caches()


@pytest.fixture(autouse=True)
def _figures_are_readable(monkeypatch, request):
    """Every figure a test saves passes tests/figure_checks.py (curves that coincide are said
    to, no point beyond the axes unmarked); so does every pyplot figure a figure test leaves
    open. Tests that draw deliberately bad figures mark themselves ``unreadable_figures``."""
    if request.node.get_closest_marker("unreadable_figures"):
        yield
        return
    from matplotlib.figure import Figure

    from figure_checks import assert_readable

    save = Figure.savefig

    def checked(self, *args, **kw):
        assert_readable(self)
        return save(self, *args, **kw)

    monkeypatch.setattr(Figure, "savefig", checked)
    yield
    if request.module.__name__.endswith(("test_figures", "test_control_outputs")):
        import matplotlib.pyplot as plt

        for n in plt.get_fignums():
            assert_readable(plt.figure(n))
