import os

import pytest

# Tests run on CPU.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# Most tests are compile-bound on a 2-core CPU: XLA's optimisation passes are off for the suite and, through the
# environment, for the CLI subprocesses it starts. An unoptimised program computes the same function (its float32
# rounding may differ); modules that need the optimised programs use the `optimised_compile` fixture below.
os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")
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
def optimised_compile():
    """XLA's optimisation passes on, in process and for the subprocesses a test starts (use with
    `pytestmark = pytest.mark.usefixtures("optimised_compile")`): for tests of bit-exact pins and of one program
    against another at float32 tolerances after training steps, and for runtime-bound tests."""
    import jax

    old, old_env = jax.config.read("jax_disable_most_optimizations"), os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"]
    jax.config.update("jax_disable_most_optimizations", False)
    os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = "0"
    yield
    jax.config.update("jax_disable_most_optimizations", old)
    os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = old_env
