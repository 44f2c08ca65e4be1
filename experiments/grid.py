"""Grid-World experiments (SPEC sections 3-5) on the reference's settings.

Per member and update, as jacooba/hyper `config/gridworld/args_grid_varibad.py` (and lmzintgraf/varibad's
config of the same name): 16 envs x 60 steps = 960 frames, 2 PPO epochs x 4 minibatches, clip 0.05,
entropy 0.1, gamma 0.95, GAE lambda 0.95, Adam eps 1e-5, the clipped Huber value loss; VariBAD: GRU 64,
latent 5, KL weight 1, a Bernoulli reward decoder, 3 VAE steps of 25 trials per update (VAE lr 1e-3);
running normalisation of states, latents and rewards (the fork's setting). The metric is the reference's
evaluation every 5 updates (the fork's `experiment_sets/all_envs.py`) on 16 fresh tasks.

Deliberate deviations: one embedding width (16) for action, reward and state before the GRU (the fields
`action_embed_dim`, `reward_embed_dim`, `state_embed_dim`; `embed_dim` sets all three), where the reference
embeds no action and uses 8 (reward) and 32 (state) (a controlled run with those did no better); the latent
embedding, the hypernetwork's input, 10 wide where the fork's experiment sets use 25 (controlled runs with 25
came closer to the paper's Bias-HyperInit, HFI and Normc rows: `results/grid_faithful/README.md`); GRU 64 as
the config file, where the fork's experiment sets override it to 256; base sizes M (standard) and XS
(hypernetwork, FiLM) as the paper's appendix states for Grid-World, where the experiment sets use XL
throughout.
"""

from __future__ import annotations

from hyperjax.config import Config

GRID = Config(env="grid_world", frames=4_000_000, num_envs=16, num_steps=60, ppo_epochs=2, num_minibatches=4,
              clip_eps=0.05, entropy_coef=0.1, gamma=0.95, gae_lambda=0.95, adam_eps=1e-5, value_loss="huber",
              eval_every=5, eval_tasks=16)
VARIBAD_GRID = GRID.replace(encoder="varibad", gru_size=64, latent_dim=5, kl_weight=1.0, decoder="reward",
                            vae_updates=3, vae_batch_trials=25)
_ENVS = "Grid-World, 4e6 frames, 16 envs x 60 steps"
_SCHEMES = [("kaiming", "naive Kaiming"), ("normc", "naive Normc"), ("orthogonal", "naive Orthogonal"),
            ("hfi", "HFI"), ("weight", "Weight-HyperInit"), ("bias", "Bias-HyperInit")]

EXPERIMENTS = {
    "grid_rl2": GRID.replace(
        encoder="rl2", architecture="standard", init="normc", base_size="XS", gru_size=64, lr=1e-3,
        description=f"RL2 (GRU 64) + standard actor-critic (XS) on {_ENVS}"),
    "grid_standard": VARIBAD_GRID.replace(
        architecture="standard", init="normc", base_size="M", lr=1e-3,
        description=f"VariBAD + standard actor-critic (M, lr 1e-3) on {_ENVS}"),
    **{f"grid_{init}": VARIBAD_GRID.replace(
        architecture="hypernetwork", init=init, base_size="XS", lr=1e-4,
        description=f"VariBAD + hypernetwork (XS, lr 1e-4), {label}, on {_ENVS}") for init, label in _SCHEMES},
    **{f"grid_film_{init}": VARIBAD_GRID.replace(
        architecture="film", init=init, base_size="XS", lr=1e-4,
        description=f"VariBAD + FiLM (XS, lr 1e-4), {label}, on {_ENVS}")
       for init, label in [("normc", "naive Normc"), ("bias", "Bias-HyperInit")]},
}

# Throughput work: 4x the envs per update (fewer updates per frame than the reference).
LARGE_BATCH = {"num_envs": 64}
