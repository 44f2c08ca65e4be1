"""MuJoCo experiments (MJX): every Table 1 row on every MuJoCo column (SPEC sections 3-5).

Names: `<env>_<method>` with env in cheetah_dir, walker, ant_dir, humanoid_dir and method in
standard, kaiming, normc, orthogonal, hfi, weight, bias, film_normc, film_bias (VariBAD task
encoder), plus `<env>_rl2_standard` and `<env>_rl2_bias`.

Settings are VariBAD's per task (PPO epochs / minibatches / clip, entropy, gamma, GAE lambda,
GRU, latent, decoder, KL weight) with the paper's changes: base size XL, learning rate 1e-4
for hypernetworks and FiLM, 1e-3 for the standard model, GRU 256 as the paper's experiment
sets, and the fork's budget of 7.5e7 frames. What differs from the reference: many parallel
environments (2048 per seed, for the GPU) with a 25-step rollout per update instead of
16 x 200-800; the recurrent state carries across rollouts, so trials of 400 steps span
many updates. Short rollouts buy back updates: at 2048 envs a 100-step rollout gives one PPO
update per 204,800 frames (the reference: one per 3,200), and PPO's clipped step moves the policy
only so far per update, so per frame it learned far slower (Ant-Dir at 2e7 frames, 5 seeds, GPU:
Standard -16.8 with 100 steps, 157 with 25; results/table1_gpu_rollout25/). RL2 keeps 100: its PPO
backpropagates through the GRU over the rollout, so there the rollout is also the BPTT horizon.

PPO keeps the reference's minibatch size in samples (its 16 x 200 = 3,200-frame batch over its
minibatch count: `ppo_minibatch_samples`), so at 2048 envs x 25 steps an epoch takes 16x the
reference's minibatch count and the gradient steps per frame are the reference's; a fixed minibatch
count would cut them 16-fold (the paper's 7.5e7 frames: ~11,700 PPO steps instead of ~188,000 for
Cheetah-Dir). On a CPU, pass e.g. SET="num_envs=128" (slow, but it runs): 128 x 25 = 3,200 frames per
update is the smallest batch that still holds a whole reference minibatch on every task.
"""

from __future__ import annotations

from hyperjax.config import Config

REFERENCE_BATCH = 16 * 200  # frames per PPO update in the reference (16 processes x 200 steps)


def reference_minibatches(n: int) -> dict:
    """The reference's `n` PPO minibatches per 3,200 frames, as a minibatch size that holds at any batch."""
    return dict(ppo_minibatch_samples=REFERENCE_BATCH // n)


# The ELBO of a 400-step trial has 401 x 400 (t, j) terms; the reference's MuJoCo configs sum 50 drawn t x 50
# drawn j per trial instead (vae_subsample_elbos / vae_subsample_decodes), and so do we. Their PPO uses the
# clipped Huber value loss (ppo_use_huberloss), so do we. The VAE update's GRU runs 8 steps per loop iteration over
# each 400-step trial: the same posteriors, its forward + backward in 38% less time on an H200 (bench_gru.py).
MUJOCO = Config(frames=75_000_000, num_envs=2048, num_steps=25, base_size="XL", gru_size=256,
                encoder="varibad", vae_buffer_trials=4096, vae_subsample_elbos=50, vae_subsample_decodes=50,
                vae_gru_unroll=8, value_loss="huber", checkpoint_every=10)

TASKS = {
    "cheetah_dir": MUJOCO.replace(env="cheetah_dir", ppo_epochs=2, **reference_minibatches(4), clip_eps=0.1,
                                  entropy_coef=0.01, gamma=0.97, gae_lambda=0.9, latent_dim=5, decoder="reward",
                                  kl_weight=0.1),
    "walker": MUJOCO.replace(env="walker_params", ppo_epochs=2, **reference_minibatches(2), clip_eps=0.05,
                             entropy_coef=0.01, gamma=0.97, gae_lambda=0.9, latent_dim=10, decoder="state",
                             kl_weight=1.0),
    "ant_dir": MUJOCO.replace(env="ant_dir", ppo_epochs=2, **reference_minibatches(1), clip_eps=0.1, entropy_coef=0.01,
                              gamma=0.97, gae_lambda=0.9, latent_dim=5, decoder="reward", kl_weight=0.1),
    "humanoid_dir": MUJOCO.replace(env="humanoid_dir", frames=100_000_000, ppo_epochs=4, **reference_minibatches(2),
                                   clip_eps=0.1, entropy_coef=0.001, gamma=0.99, gae_lambda=0.9, latent_dim=10,
                                   decoder="reward", kl_weight=0.1),
}

METHODS = {
    "standard": dict(architecture="standard", init="normc", lr=1e-3),
    "kaiming": dict(architecture="hypernetwork", init="kaiming", lr=1e-4),
    "normc": dict(architecture="hypernetwork", init="normc", lr=1e-4),
    "orthogonal": dict(architecture="hypernetwork", init="orthogonal", lr=1e-4),
    "hfi": dict(architecture="hypernetwork", init="hfi", lr=1e-4),
    "weight": dict(architecture="hypernetwork", init="weight", lr=1e-4),
    "bias": dict(architecture="hypernetwork", init="bias", lr=1e-4),
    "film_normc": dict(architecture="film", init="normc", lr=1e-4),
    "film_bias": dict(architecture="film", init="bias", lr=1e-4),
}
TITLES = {"cheetah_dir": "Cheetah-Dir", "walker": "Walker (random params)", "ant_dir": "Ant-Dir",
          "humanoid_dir": "Humanoid-Dir"}
NAMES = {"standard": "standard policy", "kaiming": "HN, naive Kaiming", "normc": "HN, naive Normc",
         "orthogonal": "HN, naive Orthogonal", "hfi": "HN, HFI", "weight": "HN, Weight-HyperInit",
         "bias": "HN, Bias-HyperInit", "film_normc": "FiLM, Normc", "film_bias": "FiLM, Bias-HyperInit"}

EXPERIMENTS: dict[str, Config] = {}
for task, base in TASKS.items():
    for method, settings in METHODS.items():
        EXPERIMENTS[f"{task}_{method}"] = base.replace(
            **settings, description=f"{TITLES[task]}: VariBAD + {NAMES[method]} (XL), {base.frames:.2g} frames")
    for method in ("standard", "bias"):
        EXPERIMENTS[f"{task}_rl2_{method}"] = base.replace(
            **METHODS[method], encoder="rl2", gru_size=128, num_steps=100,
            description=f"{TITLES[task]}: RL2 (GRU 128) + {NAMES[method]} (XL), {base.frames:.2g} frames")
