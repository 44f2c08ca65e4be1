"""Data parallelism: 2 (forced host) CPU devices give the results of 1 device, env axis or member axis split."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent("""
    import json, sys, tempfile
    from pathlib import Path
    import jax, jax.numpy as jnp, numpy as np
    from hyperjax.checkpoint import Checkpointer
    from hyperjax.config import Config
    from hyperjax.runner import run
    from hyperjax.train import make_train

    assert jax.device_count() == 2, jax.devices()
    # VariBAD + hypernetwork: per-env state (env carry, the VAE's per-env trial slots) split over the devices
    cfg = Config(env="grid_world", encoder="varibad", architecture="hypernetwork", init="bias", base_size="XS",
                 frames=3 * 8 * 60, num_envs=8, num_steps=60, gru_size=16, num_minibatches=2, updates_per_chunk=1,
                 vae_buffer_trials=16, vae_batch_trials=4, lr=1e-3)

    def final(out, seeds):
        trainer = make_train(cfg)
        like = jax.vmap(trainer.init)(jax.random.split(jax.random.PRNGKey(0), seeds), jnp.full(seeds, cfg.lr))
        ck = Checkpointer(out / "checkpoints")
        state = ck.restore(like)
        ck.close()
        return state

    result = {}
    with tempfile.TemporaryDirectory() as d:
        for seeds in (1, 2):  # 1 seed: envs split over the devices; 2 seeds: seeds split
            states = {}
            for devices in (1, 2):
                s = run("tiny", cfg, seeds, Path(d) / f"s{seeds}_d{devices}", progress=False, devices=devices)
                assert s["devices"] == devices
                states[devices] = final(Path(d) / f"s{seeds}_d{devices}", seeds)
            diffs = jax.tree.map(lambda a, b: float(jnp.max(jnp.abs(a - b))), states[1].params, states[2].params)
            moved = jax.tree.map(lambda a: float(jnp.max(jnp.abs(a))), states[1].params)
            result[seeds] = {"max_diff": max(jax.tree.leaves(diffs)), "max_param": max(jax.tree.leaves(moved)),
                             "vae_diff": max(jax.tree.leaves(jax.tree.map(
                                 lambda a, b: float(jnp.max(jnp.abs(a - b))), states[1].encoder.vae.params,
                                 states[2].encoder.vae.params)))}
    print(json.dumps(result))
""")


@pytest.mark.slow
def test_two_devices_match_one_device():
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=2")
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    print(result)  # pytest -s shows the measured differences
    for seeds in ("1", "2"):
        r = result[seeds]
        assert r["max_param"] > 0.1
        # identical math; only the order of float reductions may differ across the split
        assert r["max_diff"] < 1e-4, (seeds, r)
        assert r["vae_diff"] < 1e-4, (seeds, r)


def test_too_many_devices_is_a_one_line_config_error():
    from hyperjax.config import ConfigError
    from hyperjax.parallel import pick_devices

    with pytest.raises(ConfigError, match=r"--devices=64: this machine has 1 cpu device\(s\)"):
        pick_devices(64)
