"""Meta-World experiments (Table 2), on MJX (`envs/metaworld/`): ML1 Pick-Place, and ML10 (below).

Settings per member are the reference's: jacooba/hyper `config/metaworld/args_ml1_pickplace_varibad.py` with
its experiment set (`experiment_sets/init_main_result.py`, "film-pickplace2"): 8 processes x 600 steps =
4,800 frames per update (here 192 envs x 25 steps), 2 PPO epochs x 8 minibatches, clip 0.1, entropy 0.001,
gamma 0.97, GAE lambda 0.9; VariBAD with GRU 256, latent 5, KL weight 1, a Gaussian reward decoder, 3 VAE
steps of 10 trials per update (buffer 10,000 trials, ELBO over 50 x 50 drawn terms); base size XL, latent
embedding 10; 5e7 frames; 2 episodes of 500 steps per training trial. The metric is the reference's
meta-test success: every 25 updates, 10-episode trials on the 50 held-out test variations (8 tasks, its
process count), the fraction of episodes in which the puck reached the goal at some step (`success_*` in
summary.json), beside the return.

Deliberate deviations: the reward is Meta-World v1's (the paper's Pick-Place version), where the fork's
config runs v2 by default; rewards are scaled with the clip at 10 of every other task, where the reference's
Meta-World configs clip at 1e5. Learning rates: 1e-4 for hypernetworks and FiLM, 3e-4 for the standard
policy (the largest rate of the reference's ML1 sweep {3e-4, 1e-4, 3e-5}; `--lrs 3e-4,1e-4,3e-5` runs that
sweep in one program). Running them needs the `metaworld` extra (`make metaworld`: the scene's assets).

ML10 (`ml10_{standard,hfi,bias}`, `ml10_rl2_{standard,hfi,bias}`): jacooba/hyper
`config/metaworld/args_ml10_varibad.py`: 1e8 frames, 2 episodes per trial, Meta-World v2 rewards, GRU 128,
latent 5, embeddings action 16 / reward 16 / state 32, a VAE decoding rewards and next states (its
`decode_reward` and `decode_state`), the ML1 PPO settings (its config's), and its 4,800 frames per update as
200 envs x 24 steps (20 envs per training class; RL2: 40 x 120, four per class). Evaluation every 25 updates
on the five held-out classes (10 trials of 10 episodes, two per class), the paper's meta-test success, averaged
over the last 10% of training as the paper's ML10 figures are (`metric_window`; 1% elsewhere). The
paper swept {3e-3, 1e-3, 3e-4, 1e-4, 3e-5} on ML10: `--lrs 3e-3,1e-3,3e-4,1e-4,3e-5` runs the sweep in one
program; the registered rates are ML1's. Deliberate deviations: the decoders' hidden layers are this
project's MuJoCo ones (64, 32), where the reference's ML10 config has (128, 64, 32); base size XL and latent
embedding 10 as in ML1's experiment set (its ML10 config's policy is 128 x 128 with embeddings of 64).
"""

from __future__ import annotations

from hyperjax.config import Config

ML1 = Config(env="ml1_pick_place", frames=50_000_000, num_envs=192, num_steps=25, ppo_epochs=2, num_minibatches=8,
             clip_eps=0.1, entropy_coef=0.001, gamma=0.97, gae_lambda=0.9, encoder="varibad", gru_size=256,
             latent_dim=5, kl_weight=1.0, decoder="reward", vae_updates=3, vae_batch_trials=10,
             vae_buffer_trials=10_000, vae_subsample_elbos=50, vae_subsample_decodes=50, vae_gru_unroll=8,
             base_size="XL", latent_embedding_dim=10, value_loss="huber", adam_eps=1e-8, eval_every=25,
             eval_tasks=8, eval_split="test", eval_episodes=10, checkpoint_every=10)
METHODS = {
    "standard": (dict(architecture="standard", init="normc", lr=3e-4), "standard policy"),
    "hfi": (dict(architecture="hypernetwork", init="hfi", lr=1e-4), "HN, HFI"),
    "bias": (dict(architecture="hypernetwork", init="bias", lr=1e-4), "HN, Bias-HyperInit"),
    "film_normc": (dict(architecture="film", init="normc", lr=1e-4), "FiLM, Normc"),
    "film_bias": (dict(architecture="film", init="bias", lr=1e-4), "FiLM, Bias-HyperInit"),
}

EXPERIMENTS: dict[str, Config] = {}
for method, (settings, title) in METHODS.items():
    EXPERIMENTS[f"ml1_pick_place_{method}"] = ML1.replace(
        **settings, description=f"Meta-World ML1 Pick-Place: VariBAD + {title} (XL), 5e7 frames")
for method in ("standard", "bias"):
    EXPERIMENTS[f"ml1_pick_place_rl2_{method}"] = ML1.replace(
        **METHODS[method][0], encoder="rl2", gru_size=128, num_envs=8, num_steps=600,
        description=f"Meta-World ML1 Pick-Place: RL2 (GRU 128) + {METHODS[method][1]} (XL), 5e7 frames")

ML10 = ML1.replace(env="ml10", frames=100_000_000, num_envs=200, num_steps=24, gru_size=128, action_embed_dim=16,
                   reward_embed_dim=16, state_embed_dim=32, decoder="reward+state", eval_tasks=10, metric_window=0.1)
for method in ("standard", "hfi", "bias"):
    settings, title = METHODS[method]
    EXPERIMENTS[f"ml10_{method}"] = ML10.replace(
        **settings, description=f"Meta-World ML10: VariBAD + {title} (XL), 1e8 frames")
    EXPERIMENTS[f"ml10_rl2_{method}"] = ML10.replace(
        **settings, encoder="rl2", num_envs=40, num_steps=120,
        description=f"Meta-World ML10: RL2 (GRU 128) + {title} (XL), 1e8 frames")
