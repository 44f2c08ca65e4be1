"""Pinned numbers: fixed-seed runs must produce bit-identical parameters across refactors.

Each case trains a few updates from a fixed seed on the CPU and compares the multiset of per-leaf
SHA-256 digests of every learned parameter (policy, and the VAE's for VariBAD) with `pins.json`. The
multiset does not depend on leaf names or tree order, so moving parameters between modules keeps a pin;
any change of a value breaks it. A change that is meant to change the numbers (a fix of the science) re-pins
with `python tests/test_pinned_numbers.py --write` and says why in its commit message.

Pins are exact only for the library versions and the CPU they were written with: XLA's CPU code generation
changes between releases and follows the host's instruction set. `pins.json` holds one set of pins per
(jax/jaxlib versions, CPU); an entry's `cpu` lists what it was written on (`machine()`: the vendor and the
vector-ISA flags), and it applies where every field it lists matches. Without an entry for this machine the test
is skipped, saying so; `--write` adds this machine's entry (or replaces it) and keeps the others. Write pins for a
new machine only from a commit whose numbers are pinned on another, so that a pin never absorbs a change.
"""

from __future__ import annotations

import hashlib
import json
import platform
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
pytestmark = pytest.mark.usefixtures("optimised_compile")  # the pins are of XLA's optimised programs
CASES = {
    "grid_bias": ("grid_bias", ["frames=2880", "num_envs=16", "num_steps=60", "updates_per_chunk=3",
                                "vae_buffer_trials=16", "vae_batch_trials=4"]),
    "grid_rl2_hfi": ("grid_rl2_hfi", ["frames=1920", "num_envs=16", "num_steps=60", "updates_per_chunk=2"]),
    "cheetah_dir_standard": ("cheetah_dir_standard", ["frames=800", "num_envs=16", "num_steps=25",
                                                      "updates_per_chunk=2", "base_size=XS", "gru_size=32",
                                                      "vae_buffer_trials=16"]),
}


ISA_FLAGS = ("avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni", "avx512_bf16", "amx_tile")


def versions() -> dict:
    return {"jax": jax.__version__, "jaxlib": jaxlib.__version__}


def machine() -> dict:
    """The CPU's vendor and which of `ISA_FLAGS` it has (Linux's /proc/cpuinfo; elsewhere `platform`)."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"vendor": platform.processor() or platform.machine()}
    fields = dict(line.split(":", 1) for line in info.splitlines() if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    flags = set(fields.get("flags", "").split())
    return {"vendor": fields.get("vendor_id", platform.machine()), "isa": [f for f in ISA_FLAGS if f in flags]}


def pins_here(entries: list) -> dict | None:
    """The entry of `entries` written with these versions on a CPU like this one, if any."""
    here = machine()
    for entry in entries:
        if entry["versions"] == versions() and all(here.get(k) == v for k, v in entry["cpu"].items()):
            return entry
    return None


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
    entry = pins_here(json.loads(PINS.read_text())["pins"])
    if entry is None:
        pytest.skip(f"no pins for {versions()} on {machine()} (python tests/test_pinned_numbers.py --write)")
    assert digest(name) == entry["cases"][name]


def test_pins_apply_by_versions_and_every_cpu_field_they_list():
    here = {"versions": versions(), "cpu": machine(), "cases": {}}
    other_cpu = {**here, "cpu": {"vendor": "a vendor that is not this one"}}
    vendor_only = {**here, "cpu": {"vendor": machine()["vendor"]}}
    old_jax = {**here, "versions": {"jax": "0.0.1", "jaxlib": "0.0.1"}}
    assert pins_here([other_cpu, old_jax, here]) is here
    assert pins_here([vendor_only]) is vendor_only
    assert pins_here([other_cpu, old_jax]) is None


if __name__ == "__main__" and sys.argv[1:] == ["--write"]:
    entries = json.loads(PINS.read_text())["pins"] if PINS.exists() else []
    mine = {"versions": versions(), "cpu": machine(), "cases": {n: digest(n) for n in sorted(CASES)}}
    entries = [e for e in entries if not (e["versions"] == mine["versions"] and e["cpu"] == mine["cpu"])] + [mine]
    PINS.write_text(json.dumps({"pins": entries}, indent=1) + "\n")
    print(f"wrote {PINS}: {len(entries)} machine(s)")
