"""Tests run in float64 (the library itself never flips global flags)."""

import jax
import pytest

jax.config.update("jax_enable_x64", True)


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
    from clutchjax.profile_optimization import clear_compiled

    clear_compiled()
    jax.clear_caches()
