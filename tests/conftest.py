import os

import pytest

# Tests run on CPU, single-threaded XLA per test process keeps timings predictable on 2 cores.
os.environ.setdefault("JAX_PLATFORMS", "cpu")


@pytest.fixture(scope="module")
def fast_compile():
    """Compile without XLA's optimisation passes: for tests that are compile-bound on a 2-core CPU
    (use with `pytestmark = pytest.mark.usefixtures("fast_compile")`)."""
    import jax

    old = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", True)
    yield
    jax.config.update("jax_disable_most_optimizations", old)
