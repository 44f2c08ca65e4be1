"""MuJoCo experiments (MJX): every Table 1 row on every MuJoCo column (SPEC sections 3-5).

Names: `<env>_<method>` with env in cheetah_dir, walker, ant_dir, humanoid_dir and method in
standard, kaiming, normc, orthogonal, hfi, weight, bias, film_normc, film_bias (VariBAD task
encoder), plus `<env>_rl2_standard` and `<env>_rl2_bias`.

Settings per member are the reference's: jacooba/hyper `config/mujoco/args_<task>_varibad.py` with the
overrides of its `experiment_sets/all_envs.py` (base size XL, GRU 256, 7.5e7 frames; Cheetah-Dir 400
steps per update with 2 PPO epochs x 4 minibatches), the paper's learning rates (1e-4 for hypernetworks
and FiLM, 1e-3 for the standard model). Per update: 16 processes x `policy_num_steps` frames (Ant-Dir and
Walker 3,200, Cheetah-Dir 6,400, Humanoid-Dir 12,800), the config's PPO epochs, minibatches and clip,
one VAE step of 10 trials (buffer 10,000 trials, ELBO over 50 drawn time steps x 50 drawn transitions),
evaluation every 25 updates on 16 fresh tasks. Trials: one episode for Cheetah-Dir and Ant-Dir (the
fork's `max_rollouts_per_task`), two for Walker and Humanoid-Dir (Humanoid-Dir is not in the fork:
lmzintgraf/varibad's config).

Deliberate deviations: VariBAD's frames per update are laid out as more envs x 25 steps (Ant-Dir 128 x 25 for
16 x 200): the recurrent state carries across rollouts, and GAE's (gamma lambda)^25 = 0.03 makes the
truncation immaterial; RL2 keeps the reference's 16 envs x `policy_num_steps`, its PPO's BPTT horizon. One
embedding width (16: `action_embed_dim`, `reward_embed_dim`, `state_embed_dim`) for action, reward and state
before the GRU, where the reference uses 16 / 16 / 32 (Walker 32 / 32 / 32). The latent embedding is 10 wide
everywhere (the fork's sets: 10 for Ant-Dir, 25 elsewhere). `+large_batch` (e.g. `ant_dir_bias+large_batch`)
is the earlier throughput layout: 2048 envs x 25 steps per update with the reference's minibatch size in
samples.
"""

from __future__ import annotations

from hyperjax.config import Config

REFERENCE_PROCESSES = 16
ROLLOUT = 25  # VariBAD's steps per env per update here


def per_update(policy_num_steps: int) -> dict:
    """The reference's 16 x `policy_num_steps` frames per update as envs x 25-step rollouts."""
    return dict(num_envs=REFERENCE_PROCESSES * policy_num_steps // ROLLOUT, num_steps=ROLLOUT)


MUJOCO = Config(frames=75_000_000, base_size="XL", gru_size=256, encoder="varibad", vae_updates=1,
                vae_batch_trials=10, vae_buffer_trials=10_000, vae_subsample_elbos=50, vae_subsample_decodes=50,
                vae_gru_unroll=8, value_loss="huber", adam_eps=1e-8, eval_every=25, eval_tasks=16,
                checkpoint_every=10, **per_update(200))

TASKS = {
    "cheetah_dir": MUJOCO.replace(env="cheetah_dir", episodes_per_trial=1, **per_update(400), ppo_epochs=2,
                                  num_minibatches=4, clip_eps=0.1, entropy_coef=0.01, gamma=0.97, gae_lambda=0.9,
                                  latent_dim=5, decoder="reward", kl_weight=0.1),
    "walker": MUJOCO.replace(env="walker_params", episodes_per_trial=2, **per_update(200), ppo_epochs=2,
                             num_minibatches=2, clip_eps=0.05, entropy_coef=0.01, gamma=0.97, gae_lambda=0.9,
                             latent_dim=10, decoder="state", kl_weight=1.0),
    "ant_dir": MUJOCO.replace(env="ant_dir", episodes_per_trial=1, **per_update(200), ppo_epochs=2,
                              num_minibatches=1, clip_eps=0.1, entropy_coef=0.01, gamma=0.97, gae_lambda=0.9,
                              latent_dim=5, decoder="reward", kl_weight=0.1),
    "humanoid_dir": MUJOCO.replace(env="humanoid_dir", episodes_per_trial=2, frames=100_000_000, **per_update(800),
                                   ppo_epochs=4, num_minibatches=2, clip_eps=0.1, entropy_coef=0.001, gamma=0.99,
                                   gae_lambda=0.9, latent_dim=10, decoder="reward", kl_weight=0.1),
}
POLICY_NUM_STEPS = {"cheetah_dir": 400, "walker": 200, "ant_dir": 200, "humanoid_dir": 800}

# Throughput work: the earlier layout, 2048 envs x 25 steps per update, PPO minibatches of the reference's size
# in samples, 3 VAE steps of 25 trials per update
LARGE_BATCH = {"num_envs": 2048, "num_steps": ROLLOUT, "vae_updates": 3, "vae_batch_trials": 25,
               "vae_buffer_trials": 4096}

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
            **METHODS[method], encoder="rl2", gru_size=128, num_envs=REFERENCE_PROCESSES,
            num_steps=POLICY_NUM_STEPS[task],
            description=f"{TITLES[task]}: RL2 (GRU 128) + {NAMES[method]} (XL), {base.frames:.2g} frames")
