"""What the initial policy of each scheme does on a task: its actions' size and the return they earn.

For each experiment, 5 seeds of the untrained agent run one rollout of a whole trial; this prints, over
seeds, the mean squared action per step (sum over action dims), the control-cost share of the reward
(`--ctrl-cost` x that, as the MuJoCo direction tasks charge it on the raw action) and the trial return
of the rollout. The trial length, envs and steps are overridable.

    python3 benchmarks/initial_actions.py cheetah_dir_standard cheetah_dir_kaiming cheetah_dir_bias
    python3 benchmarks/initial_actions.py --set num_envs=16 num_steps=200 -- cheetah_dir_kaiming
"""
import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax import experiments
from hyperjax.config import apply_overrides
from hyperjax.train import make_train

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("experiments", nargs="+")
p.add_argument("--seeds", type=int, default=5)
p.add_argument("--ctrl-cost", type=float, default=0.05, help="control-cost weight of the task (Cheetah-Dir: 0.05)")
p.add_argument("--set", nargs="*", default=["num_envs=16", "num_steps=200"],
               help="overrides (default: 16 envs, one 200-step Cheetah-Dir trial)")
a = p.parse_args()

print(f"{'experiment':24} {'|a|^2 per step':>16} {'ctrl cost / trial':>18} {'trial return':>14} "
      f"{'largest |a|':>12}  (mean over {a.seeds} seeds; s)")
for name in a.experiments:
    cfg = apply_overrides(experiments.get(name), list(a.set))
    tr = make_train(cfg)
    t0 = time.time()
    init = jax.jit(jax.vmap(tr.init))(jax.random.split(jax.random.PRNGKey(0), a.seeds))
    _, roll = jax.jit(jax.vmap(tr.rollout))(init)
    t = roll.traj  # leaves (seeds, T, E, ...)
    sq = np.asarray(jnp.sum(t.action.astype(jnp.float32) ** 2, axis=-1))  # (seeds, T, E)
    steps = cfg.num_steps
    per_seed_sq = sq.mean(axis=(1, 2))
    trial_return = np.asarray(t.reward).sum(axis=1).mean(axis=1)  # one trial per env when T is its length
    print(f"{name:24} {per_seed_sq.mean():16.4g} {a.ctrl_cost * steps * per_seed_sq.mean():18.4g} "
          f"{trial_return.mean():14.4g} {float(jnp.abs(t.action).max()):12.4g}  ({time.time() - t0:.0f} s)",
          flush=True)
