import os

# Tests run on CPU, single-threaded XLA per test process keeps timings predictable on 2 cores.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
