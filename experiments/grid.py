"""Grid-World experiments (SPEC sections 3-5)."""

from __future__ import annotations

from hyperjax.config import Config

# VariBAD's Grid-World settings: PPO 2 epochs x 4 minibatches, clip 0.05, entropy 0.01,
# gamma 0.95, GAE 0.95; we run more parallel envs per seed than the reference's 16 for speed.
GRID = Config(env="grid_world", frames=4_000_000, num_envs=32, num_steps=60, ppo_epochs=2, num_minibatches=4,
              clip_eps=0.05, entropy_coef=0.01, gamma=0.95, gae_lambda=0.95)

# VariBAD's Grid-World VAE (SPEC section 4): GRU 64, latent 5, kl_weight 0.01, reward decoder, VAE Adam 1e-3,
# 3 VAE steps of 25 trials per update, and VariBAD's PPO value loss (clipped Huber; the field's default is
# squared error). 64 envs x 60 steps per update (the reference: 16 x 60) keeps the 2-core
# CPU busy; 60 steps = one whole 4 x 15-step trial per env per update.
VARIBAD_GRID = GRID.replace(encoder="varibad", gru_size=64, latent_dim=5, kl_weight=0.01, decoder="reward",
                            num_envs=64, num_steps=60, value_loss="huber")
_ENVS = "Grid-World, 4e6 frames, 64 envs x 60 steps"

EXPERIMENTS = {
    # 2 PPO minibatches instead of VariBAD's 4: half the sequential GRU re-unrolls per update, which
    # on a 2-core CPU is ~20% more env-steps/s at the same return (35.26 vs 35.45, 5 seeds, 4e6 frames);
    # the clipped Huber value loss like every VariBAD run (35.50 ± 0.78 vs 35.26 ± 0.48 with squared error)
    "grid_rl2": GRID.replace(
        encoder="rl2", architecture="standard", init="normc", base_size="XS", gru_size=32, num_envs=64, lr=1e-3,
        num_minibatches=2, value_loss="huber",
        description="RL2 (GRU 32) + standard actor-critic (XS) on Grid-World, 4e6 frames"),
    "grid_standard": VARIBAD_GRID.replace(
        architecture="standard", init="normc", base_size="M", lr=1e-3,
        description=f"VariBAD + standard actor-critic (M, lr 1e-3) on {_ENVS}"),
    **{f"grid_{init}": VARIBAD_GRID.replace(
        architecture="hypernetwork", init=init, base_size="XS", lr=1e-4,
        description=f"VariBAD + hypernetwork (XS, lr 1e-4), {label}, on {_ENVS}")
       for init, label in [("kaiming", "naive Kaiming"), ("normc", "naive Normc"), ("orthogonal", "naive Orthogonal"),
                           ("hfi", "HFI"), ("weight", "Weight-HyperInit"), ("bias", "Bias-HyperInit")]},
    **{f"grid_film_{init}": VARIBAD_GRID.replace(
        architecture="film", init=init, base_size="XS", lr=1e-4,
        description=f"VariBAD + FiLM (XS, lr 1e-4), {label}, on {_ENVS}")
       for init, label in [("normc", "naive Normc"), ("bias", "Bias-HyperInit")]},
}
