"""Policy entropy at initialisation, before any update: `python results/grid_long/init_entropy.py grid_kaiming`.

For 5 seeds (keys split from key 0, vmapped), initialise the trainer, run one rollout (64 envs x 60 steps) and
average the categorical policy's entropy over its states. Run one experiment per process.
"""

import sys

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax import experiments
from hyperjax.ppo import distributions as dist
from hyperjax.train import make_train

name = sys.argv[1]
trainer = make_train(experiments.get(name))


def entropy_at_init(key):
    state = trainer.init(key)
    _, traj, *_ = trainer._rollout(state)
    logits, _ = trainer._policy_out(state.params, state, traj)
    # the mean |logit| is not printed: the variant without it returned exactly ln 5 in some processes
    # (init_entropy.md, "A note on the method"); with it, 5 of 5 processes agreed
    return (dist.entropy(logits, None, True).mean(), jax.nn.softmax(logits).max(-1).mean(),
            jnp.abs(logits).mean())


H, P, _ = jax.jit(jax.vmap(entropy_at_init))(jax.random.split(jax.random.key(0), 5))
print(f"{name:18s} entropy {H.mean():.3f} ± {H.std(ddof=1) / np.sqrt(5):.3f}  mean max-prob {P.mean():.3f}  "
      f"per seed {np.round(np.asarray(H), 3).tolist()}", flush=True)
