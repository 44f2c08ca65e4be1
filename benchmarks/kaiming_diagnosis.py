"""One PPO update of naive Kaiming (5 seeds): finite or not, by layout and by matmul precision.

Naive Kaiming went non-finite in its first update on Cheetah-Dir and Ant-Dir on the GPU at 2048 envs per seed,
and stays finite on the CPU. The generated base weights are about fan-in times too large, so the actor's means
are large; a hypothesis to test is the GPU's reduced-precision (TF32) float32 matmuls, which move those means
between the rollout and the loss enough to overflow the PPO ratio. This prints, per experiment and precision
("default" vs "highest"), the largest |action|, the smallest log-prob, the first approx-KLs and whether every
seed's parameters stayed finite.

    python3 benchmarks/kaiming_diagnosis.py cheetah_dir_kaiming cheetah_dir_kaiming+large_batch
"""
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax import experiments
from hyperjax.config import apply_overrides
from hyperjax.train import make_train

for name in sys.argv[1:]:
    for precision in ("default", "highest"):
        cfg = apply_overrides(experiments.get(name), ["updates_per_chunk=1"])
        tr = make_train(cfg)
        t0 = time.time()
        with jax.default_matmul_precision(precision):
            init = jax.jit(jax.vmap(tr.init))(jax.random.split(jax.random.PRNGKey(0), 5))
            state, roll = jax.jit(jax.vmap(tr.rollout))(init)
            s2, parts = jax.jit(jax.vmap(tr.ppo_update))(state, roll)
        t = roll.traj
        finite = [bool(all(jnp.all(jnp.isfinite(x[i])) for x in jax.tree.leaves(s2.params))) for i in range(5)]
        print(f"{name} {precision}: envs {cfg.num_envs} |mean action| max {float(jnp.abs(t.action).max()):.3g} "
              f"logp min {float(t.log_prob.min()):.3g}; approx_kl per epoch-minibatch (seed 0) "
              f"{np.asarray(parts['approx_kl'][0]).ravel()[:6]}; params finite per seed {finite}; "
              f"{time.time() - t0:.0f} s",
              flush=True)
