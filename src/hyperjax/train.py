"""The trainer: `make_train(config)` builds pure, jit-compiled functions over a `TrainState`.

    trainer = make_train(config)
    state = trainer.init(key)                      # one seed
    state, metrics = trainer.run_chunk(state)      # `chunk_updates` PPO updates, one lax.scan
    state, metrics = trainer.train(key)            # the whole run: init + scan over chunks

One update = rollout (lax.scan over `num_steps` vmapped env steps) -> GAE -> PPO epochs x
recurrent minibatches (lax.scans) [-> VariBAD: `vae_updates` VAE steps on its trial buffer].
The encoder-specific parts are three small methods: `_encode` (the latent before acting),
`observe` (the encoder state after the env step) and `_policy_out` in the loss — RL2 re-unrolls
its GRU there (the RL loss trains it); VariBAD uses the latents stored in the rollout, so no RL
gradient reaches its encoder. Everything a run needs lives in `TrainState`, a pytree,
so `jax.vmap` sweeps seeds (and learning rates: `init(key, lr)`), and checkpoints hold it
whole. Metrics are summed per chunk, never kept per step: memory does not grow with training.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from hyperjax_envs import Trial, TrialState, make
from jax.flatten_util import ravel_pytree

from hyperjax.agent import Agent, StepInput, init_params, latent_size, unroll
from hyperjax.config import Config
from hyperjax.encoders import varibad
from hyperjax.ppo import distributions as dist
from hyperjax.ppo.gae import gae
from hyperjax.ppo.loss import normalise_advantages, ppo_loss
from hyperjax.ppo.normalisation import RunningStats, init_stats, normalise, scale_rewards, update_stats


class EnvCarry(NamedTuple):
    """The batch of environments and what the agent remembers about them, `(E, ...)`."""

    trial_state: TrialState
    obs: jax.Array  # raw s_t
    prev_action: jax.Array
    prev_reward: jax.Array
    trial_start: jax.Array  # bool
    # (E, H) RL2: GRU state before reset-masking; VariBAD: GRU state of the posterior after the
    # trial's transitions so far (zero at a trial start)
    hidden: jax.Array
    discounted_return: jax.Array  # for reward normalisation
    trial_return: jax.Array  # return of the trial in progress


class TrainState(NamedTuple):
    params: Any
    opt_state: Any
    obs_stats: RunningStats
    return_stats: RunningStats
    env: EnvCarry
    key: jax.Array
    update: jax.Array  # () int32, updates done
    latent_stats: RunningStats | None = None  # VariBAD: running stats of (mean, logvar) for the policy
    vae: varibad.VAEState | None = None  # VariBAD: the VAE, its optimiser, its trial buffer


class Transition(NamedTuple):
    x: StepInput  # what the agent saw (raw obs; normalised at use)
    hidden: jax.Array
    latent: jax.Array  # what the encoder gave the policy (VariBAD: raw (mean, logvar), a constant)
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array


# Metrics summed over a chunk; the host divides sums by counts.
# VAE metrics are the per-trial ELBO sums (0 for RL2, and while the VAE buffer is empty).
METRIC_KEYS = ("policy_loss", "value_loss", "entropy", "approx_kl", "grad_norm", "vae_loss", "vae_reconstruction",
               "vae_kl")
VAE_METRIC_KEYS = ("vae_loss", "vae_reconstruction", "vae_kl")


def finished_trial_stats(trial_returns: jax.Array, dones: jax.Array) -> dict:
    """Sum and count of the returns of the trials that finished (`dones`); the running returns of trials still
    in progress are left out by selection, so a non-finite one cannot reach the sum."""
    return {"trial_return_sum": jnp.sum(jnp.where(dones, trial_returns, 0.0)),
            "trials": jnp.sum(dones.astype(jnp.float32))}


def clip_adam(config: Config, lr) -> optax.GradientTransformation:
    """PPO's optimiser: global-norm clip, then Adam (learning rate in the state, so `init(key, lr)` sweeps it)."""
    return optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm),
        optax.inject_hyperparams(optax.adam)(learning_rate=lr, eps=config.adam_eps),
    )


def make_optimizer(config: Config, lr) -> optax.GradientTransformation:
    """`clip_adam` over all policy parameters as one flat vector (`optax.flatten`): a PPO minibatch step
    on the GPU is bound by its number of kernels, and this runs the clip and Adam as a few kernels over
    one vector instead of a few per parameter leaf (the same arithmetic; 6% more training env-steps/s for
    `ant_dir_bias` at 16384 envs on an H200, BENCHMARKS.md)."""
    return optax.flatten(clip_adam(config, lr))


@dataclass(frozen=True)
class Trainer:
    config: Config
    trial: Trial
    agent: Agent
    vae: varibad.VAE | None = None  # VariBAD only

    # ------------------------------------------------------------------ init
    def init(self, key: jax.Array, lr=None) -> TrainState:
        cfg, trial = self.config, self.trial
        lr = cfg.lr if lr is None else lr
        k_params, k_env, key = jax.random.split(key, 3)
        params = init_params(self.agent, k_params, trial.obs_dim)
        opt_state = make_optimizer(cfg, lr).init(params)
        trial_state, obs = jax.vmap(trial.reset)(jax.random.split(k_env, cfg.num_envs))
        E = cfg.num_envs
        prev_action = jnp.zeros((E,), jnp.int32) if trial.discrete else jnp.zeros((E, trial.action_dim))
        env = EnvCarry(trial_state, obs, prev_action, jnp.zeros(E), jnp.ones(E, bool),
                       jnp.zeros((E, cfg.gru_size)), jnp.zeros(E), jnp.zeros(E))
        latent_stats = vae = None
        if self.vae is not None:
            latent_stats = init_stats((latent_size(cfg),))
            vae = varibad.init_state(self.vae, jax.random.fold_in(k_params, 1), E, trial.max_trial_length)
        return TrainState(params, opt_state, init_stats((trial.obs_dim,)), init_stats(), env, key, jnp.int32(0),
                          latent_stats, vae)

    # --------------------------------------------------------------- rollout
    def _norm_obs(self, stats, obs):
        return normalise(stats, obs) if self.config.normalise_obs else obs

    def _policy_input(self, stats, x: StepInput) -> StepInput:
        return x._replace(obs=self._norm_obs(stats, x.obs))

    def policy_latent(self, state: TrainState, latent):
        """The latent as the policy's latent encoder receives it (VariBAD: normalised)."""
        if self.vae is not None and self.config.normalise_latent:
            return normalise(state.latent_stats, latent)
        return latent

    def _encode(self, state: TrainState, h, x: StepInput):
        """The latent the policy acts on at step t -> (h, latent). `x` has normalised obs."""
        if self.vae is None:  # RL2: fold (a_{t-1}, r_{t-1}, s_t) into the GRU; the latent is its state
            h = self.agent.apply(state.params, h, x, method=Agent.encode)
            return h, h
        mean, logvar = self.vae.apply(state.vae.params, h, method=varibad.VAE.latent)  # q_t; prior at trial start
        return h, jax.lax.stop_gradient(jnp.concatenate([mean, logvar], axis=-1))

    def policy_step(self, state: TrainState, hidden, x: StepInput):
        """One step of the agent on raw inputs `x` (batch `(E, ...)`): -> (hidden, latent, actor_out, value).

        `hidden` is the encoder state before step t; the returned one has folded in what the policy needs
        to act at t (RL2), and `latent` is what the policy received. The rollout and `hyperjax.analysis`
        both act through this."""
        x = self._policy_input(state.obs_stats, x)
        hidden, latent = self._encode(state, hidden, x)
        actor_out, value = self._act(state, state.params, x.obs, latent)
        return hidden, latent, actor_out, value

    def observe(self, state: TrainState, h, action, reward, next_obs, done):
        """The encoder state after transition t: VariBAD folds (a_t, r_t, s_{t+1}) in, zero where the trial ended."""
        if self.vae is None:
            return h
        h = self.vae.apply(state.vae.params, h, action, reward, next_obs, method=varibad.VAE.step)
        return jnp.where(done[:, None], 0.0, h)

    def _act(self, state: TrainState, params, obs, latent):
        return self.agent.apply(params, obs, self.policy_latent(state, latent), method=Agent.act)

    def _rollout(self, state: TrainState):
        cfg, trial = self.config, self.trial
        log_std = state.params["params"]["policy"].get("log_std") if not trial.discrete else None

        def env_step(carry, key):
            env, vae = carry
            x = StepInput(env.obs, env.prev_action, env.prev_reward, env.trial_start)
            h, latent, actor_out, value = self.policy_step(state, env.hidden, x)
            action = dist.sample(key, actor_out, log_std, trial.discrete)
            logp = dist.log_prob(actor_out, log_std, action, trial.discrete)
            env_action = action if trial.discrete else jnp.clip(action, -1.0, 1.0)
            trial_state, ts = jax.vmap(trial.step)(env.trial_state, env_action)
            done = ts.done
            h = self.observe(state, h, env_action, ts.reward, ts.next_obs, done)
            if vae is not None:
                vae = varibad.record(vae, env.obs, env_action, ts.reward, ts.next_obs, done)
            zero_if_done = lambda v: jnp.where(done.reshape(done.shape + (1,) * (v.ndim - 1)), jnp.zeros_like(v), v)
            new_env = EnvCarry(
                trial_state=trial_state,
                obs=ts.obs,
                prev_action=zero_if_done(action),
                prev_reward=zero_if_done(ts.reward),
                trial_start=done,
                hidden=h,
                discounted_return=env.discounted_return * cfg.gamma * (1.0 - done) + ts.reward,
                trial_return=zero_if_done(env.trial_return + ts.reward),
            )
            transition = Transition(x, env.hidden, latent, action, logp, value, ts.reward, done)
            stats = (env.trial_return + ts.reward, done, new_env.discounted_return)
            return (new_env, vae), (transition, stats)

        keys = jax.random.split(state.key, cfg.num_steps + 1)
        (env, vae), (traj, (trial_returns, dones, disc_returns)) = jax.lax.scan(env_step, (state.env, state.vae),
                                                                                keys[1:])
        _, _, _, last_value = self.policy_step(state, env.hidden, StepInput(env.obs, env.prev_action,
                                                                            env.prev_reward, env.trial_start))
        stats = finished_trial_stats(trial_returns, dones)
        return state._replace(env=env, key=keys[0], vae=vae), traj, last_value, disc_returns, stats

    # ---------------------------------------------------------------- update
    def _policy_out(self, params, state: TrainState, mb: Transition):
        """(actor_out, value) of minibatch `mb (T, B, ...)` under `params`, as the PPO loss needs them."""
        x = self._policy_input(state.obs_stats, mb.x)
        if self.vae is None:  # RL2: re-unroll the GRU from the rollout's hidden state, through the RL loss
            _, actor_out, value = unroll(self.agent, params, mb.hidden[0], x)
            return actor_out, value
        return self._act(state, params, x.obs, mb.latent)  # VariBAD: the rollout's latents

    def _loss(self, params, state: TrainState, mb: Transition, advantages, returns):
        """PPO loss of minibatch `mb`; `state` supplies the rollout's normalisation statistics."""
        cfg, trial = self.config, self.trial
        actor_out, value = self._policy_out(params, state, mb)
        log_std = params["params"]["policy"].get("log_std") if not trial.discrete else None
        new_logp = dist.log_prob(actor_out, log_std, mb.action, trial.discrete)
        ent = dist.entropy(actor_out, log_std, trial.discrete)
        return ppo_loss(new_logp, mb.log_prob, advantages, value, mb.value, returns, ent,
                        clip_eps=cfg.clip_eps, value_coef=cfg.value_coef, entropy_coef=cfg.entropy_coef,
                        value_loss=cfg.value_loss)

    def _minibatch_grad(self, params, state: TrainState, batch):
        """((loss, parts), grads) of minibatch `batch = (mb, advantages, returns)`, each leaf (T, B, ...),
        in `accumulation_passes` passes over equal env slices, averaged: the loss is a mean over samples,
        so this is the one-pass gradient with 1/K of the activation memory."""
        grad_fn = jax.value_and_grad(self._loss, has_aux=True)
        K = self.config.accumulation_passes
        if K == 1:
            return grad_fn(params, state, *batch)
        slices = jax.tree.map(lambda v: jnp.swapaxes(v.reshape(v.shape[0], K, -1, *v.shape[2:]), 0, 1), batch)

        def one_pass(total, s):
            return jax.tree.map(jnp.add, total, grad_fn(params, state, *s)), None

        zero = jax.tree.map(jnp.zeros_like,
                            jax.eval_shape(grad_fn, params, state, *jax.tree.map(lambda v: v[0], slices)))
        total, _ = jax.lax.scan(one_pass, zero, slices)
        return jax.tree.map(lambda x: x / K, total)

    def _ppo(self, state: TrainState, traj: Transition, last_value, disc_returns):
        """GAE and the PPO epochs on one rollout -> (state with new params, optimiser, return stats, key;
        per-minibatch loss parts)."""
        cfg = self.config
        return_stats = update_stats(state.return_stats, disc_returns.reshape(-1))
        rewards = scale_rewards(return_stats, traj.reward) if cfg.normalise_rewards else traj.reward
        advantages, returns = gae(rewards, traj.value, traj.done, last_value, cfg.gamma, cfg.gae_lambda)

        optimizer = make_optimizer(cfg, cfg.lr)
        M = cfg.minibatches

        def minibatch_step(carry, idx):
            params, opt_state = carry
            take = lambda v: jnp.take(v, idx, axis=1)  # split envs, keep time order
            batch = (jax.tree.map(take, traj), normalise_advantages(take(advantages)), take(returns))
            (_, parts), grads = self._minibatch_grad(params, state, batch)
            updates, opt_state = optimizer.update(grads, opt_state)  # Adam needs no params
            params = optax.apply_updates(params, updates)
            # the norm of the flat vector the optimiser sees: one reduction, not one per leaf
            parts = dict(parts, grad_norm=optax.tree.norm(ravel_pytree(grads)[0]))
            return (params, opt_state), parts

        def epoch(carry, key):
            perm = jax.random.permutation(key, cfg.num_envs).reshape(M, -1)
            return jax.lax.scan(minibatch_step, carry, perm)

        key, k_epochs = jax.random.split(state.key)
        (params, opt_state), parts = jax.lax.scan(epoch, (state.params, state.opt_state),
                                                  jax.random.split(k_epochs, cfg.ppo_epochs))
        return state._replace(params=params, opt_state=opt_state, return_stats=return_stats, key=key), parts

    def _update(self, state: TrainState, _):
        """One update: rollout -> PPO (under the rollout's normalisation statistics) -> statistics, VAE steps."""
        cfg = self.config
        state, traj, last_value, disc_returns, episode_stats = self._rollout(state)
        state, parts = self._ppo(state, traj, last_value, disc_returns)
        key = state.key
        obs_stats = update_stats(state.obs_stats, traj.x.obs.reshape(-1, traj.x.obs.shape[-1])) \
            if cfg.normalise_obs else state.obs_stats
        latent_stats, vae, vae_metrics = state.latent_stats, state.vae, {k: jnp.float32(0) for k in VAE_METRIC_KEYS}
        if self.vae is not None:
            if cfg.normalise_latent:
                latent_stats = update_stats(latent_stats, traj.latent.reshape(-1, traj.latent.shape[-1]))
            key, k_vae = jax.random.split(key)
            vae, vae_metrics = varibad.train_steps(self.vae, vae, k_vae)
        state = state._replace(obs_stats=obs_stats, key=key, update=state.update + 1, latent_stats=latent_stats,
                               vae=vae)
        metrics = {k: v.mean() for k, v in parts.items()} | vae_metrics | episode_stats
        return state, metrics

    # ----------------------------------------------------------------- chunk
    def run_chunk(self, state: TrainState):
        """`chunk_updates` updates; metrics summed (returns, trial counts) or averaged (losses)."""
        state, per_update = jax.lax.scan(self._update, state, None, length=self.config.chunk_updates)
        metrics = {k: per_update[k].mean() for k in METRIC_KEYS}
        metrics["trial_return_sum"] = per_update["trial_return_sum"].sum()
        metrics["trials"] = per_update["trials"].sum()
        return state, metrics

    def train(self, key: jax.Array, lr=None):
        """The whole run in one call (tests, sweeps): returns (final state, per-chunk metrics)."""
        return jax.lax.scan(lambda s, _: self.run_chunk(s), self.init(key, lr), None, length=self.config.num_chunks)


def make_trial(config: Config) -> Trial:
    return Trial(make(config.env), config.episodes_per_trial or None)


def make_train(config: Config) -> Trainer:
    config = config.validate()
    trial = make_trial(config)
    vae = None
    if config.encoder == "varibad":
        varibad.check_config(config)
        varibad.reward_likelihood(config, trial.discrete)  # validates the name
        vae = varibad.VAE(config, trial.obs_dim, trial.action_dim, trial.discrete)
    return Trainer(config, trial, Agent(config, trial.action_dim, trial.discrete), vae)
