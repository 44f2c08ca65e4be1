"""Pinned numbers: fixed-seed runs must produce bit-identical parameters across refactors.

Each case trains a few updates from a fixed seed on the CPU and compares the multiset of per-leaf
SHA-256 digests of every learned parameter (policy, and the VAE's for VariBAD) with `pins.json`. The
multiset does not depend on leaf names or tree order, so moving parameters between modules keeps a pin;
any change of a value breaks it. A change that is meant to change the numbers (a fix of the science) re-pins
with `python tests/test_pinned_numbers.py --write` and says why in its commit message.

Pins are exact only for the library versions they were written with (XLA's CPU code generation may change
between releases): with other versions of jax/jaxlib the test is skipped, saying so.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import jax
import jaxlib
import numpy as np
import pytest

from hyperjax import experiments
from hyperjax.config import apply_overrides
from hyperjax.train import make_train

PINS = Path(__file__).with_name("pins.json")
CASES = {
    "grid_bias": ("grid_bias", ["frames=2880", "num_envs=16", "num_steps=60", "updates_per_chunk=3",
                                "vae_buffer_trials=16", "vae_batch_trials=4"]),
    "grid_rl2_hfi": ("grid_rl2_hfi", ["frames=1920", "num_envs=16", "num_steps=60", "updates_per_chunk=2"]),
    "cheetah_dir_standard": ("cheetah_dir_standard", ["frames=800", "num_envs=16", "num_steps=25",
                                                      "updates_per_chunk=2", "base_size=XS", "gru_size=32",
                                                      "vae_buffer_trials=16"]),
}


def versions() -> dict:
    return {"jax": jax.__version__, "jaxlib": jaxlib.__version__}


def learned_parameters(state) -> list:
    leaves = jax.tree.leaves(state.params)
    if getattr(state, "vae", None) is not None:  # the trainer before the task-encoder interface
        leaves += jax.tree.leaves(state.vae.params)
    if getattr(state, "encoder", None) is not None:
        leaves += jax.tree.leaves(state.encoder.vae.params)
    return leaves


def digest(name: str) -> list[str]:
    experiment, overrides = CASES[name]
    config = apply_overrides(experiments.get(experiment), [*overrides, "eval_every=0"])  # evaluation trains nothing
    state, _ = jax.jit(make_train(config).train)(jax.random.PRNGKey(0))
    return sorted(hashlib.sha256(np.asarray(x).tobytes()).hexdigest()[:16] for x in learned_parameters(state))


SLOW = {"cheetah_dir_standard", "grid_rl2_hfi"}  # the reference cheetah compiles for minutes on 2 cores


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in sorted(CASES)])
def test_fixed_seed_parameters_are_bit_identical_to_the_pin(name):
    pins = json.loads(PINS.read_text())
    if pins["versions"] != versions():
        pytest.skip(f"pins were written with {pins['versions']}, this is {versions()}")
    assert digest(name) == pins["cases"][name]


if __name__ == "__main__" and sys.argv[1:] == ["--write"]:
    PINS.write_text(json.dumps({"versions": versions(), "cases": {n: digest(n) for n in sorted(CASES)}}, indent=1)
                    + "\n")
    print(f"wrote {PINS}")
