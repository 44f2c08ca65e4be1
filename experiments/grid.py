"""Grid-World experiments (SPEC sections 3-5)."""

from __future__ import annotations

from hyperjax.config import Config

# VariBAD's Grid-World settings: PPO 2 epochs x 4 minibatches, clip 0.05, entropy 0.01,
# gamma 0.95, GAE 0.95; we run more parallel envs per seed than the reference's 16 for speed.
GRID = Config(env="grid_world", frames=4_000_000, num_envs=32, num_steps=60, ppo_epochs=2, num_minibatches=4,
              clip_eps=0.05, entropy_coef=0.01, gamma=0.95, gae_lambda=0.95)

EXPERIMENTS = {
    "grid_rl2": GRID.replace(
        encoder="rl2", architecture="standard", init="normc", base_size="XS", gru_size=32, num_envs=64, lr=1e-3,
        description="RL2 (GRU 32) + standard actor-critic (XS) on Grid-World, 4e6 frames"),
}
