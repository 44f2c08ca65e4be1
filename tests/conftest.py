import os

import pytest

# Tests run on CPU, single-threaded XLA per test process keeps timings predictable on 2 cores.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# Many tests compile the same small programs (each run builds its own trainer): XLA's persistent compilation
# cache, fresh per session and shared with the CLI subprocesses through the environment, compiles each once.
# A cached executable is the same code, so no number changes.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    import atexit
    import shutil
    import tempfile

    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="hyperjax-tests-xla-")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"


@pytest.fixture(scope="module")
def fast_compile():
    """Compile without XLA's optimisation passes: for tests that are compile-bound on a 2-core CPU
    (use with `pytestmark = pytest.mark.usefixtures("fast_compile")`)."""
    import jax

    old = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", True)
    yield
    jax.config.update("jax_disable_most_optimizations", old)
