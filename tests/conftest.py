"""Tests run in float64 (the library itself never flips global flags)."""

import jax
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(scope="session")
def params():
    import clutchjax as cj

    return cj.default_params()
