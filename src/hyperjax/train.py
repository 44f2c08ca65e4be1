"""The trainer: `make_train(config)` builds pure, jit-compiled functions over a `TrainState`.

    trainer = make_train(config)
    state = trainer.init(key, lr)                  # one member (seed, learning rate)
    state, metrics = trainer.run_chunk(state)      # `chunk_updates` updates, one lax.scan
    state, metrics = trainer.train(key)            # the whole run: init + scan over chunks
    result = trainer.evaluate(state)               # the policy's mode on fresh tasks: return, success

One update, top to bottom in this file: `rollout` (lax.scan over `num_steps` vmapped env steps) ->
`ppo_update` (GAE, then PPO epochs x recurrent minibatches) -> the normalisation statistics and the task
encoder's own `update` (VariBAD: its VAE steps); every `eval_every` updates, `evaluate` (the paper's
metric). The task encoder is a `TaskEncoder` (encoders/base.py): the trainer has no encoder-specific
code. Everything a run needs lives in `TrainState`, a pytree, so `jax.vmap` sweeps members (seeds,
learning rates) and checkpoints hold it whole. Metrics are summed per chunk, never kept per step: memory
does not grow with training.

The learning rate lives in the optimiser's state (`optax.inject_hyperparams`), set by `init(key, lr)`:
the optimiser is built once, and the rate in `config.lr` is only `init`'s default.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from hyperjax_envs import MixtureTrial, Trial, TrialState, make, trial_of
from jax.flatten_util import ravel_pytree

from hyperjax.agent import Agent, StepInput, init_params
from hyperjax.config import SCHEMES, Config, ConfigError, EncoderConfig, PolicyConfig
from hyperjax.encoders import rl2, varibad
from hyperjax.encoders.base import TaskEncoder
from hyperjax.ppo import distributions as dist
from hyperjax.ppo.gae import gae
from hyperjax.ppo.loss import normalise_advantages, ppo_loss
from hyperjax.ppo.normalisation import (
    RunningStats,
    discounted_return,
    init_stats,
    normalise,
    scale_rewards,
    update_stats,
)


class EnvCarry(NamedTuple):
    """The batch of environments and what the agent remembers about them, `(E, ...)`."""

    trial_state: TrialState
    obs: jax.Array  # raw s_t
    prev_action: jax.Array
    prev_reward: jax.Array
    trial_start: jax.Array  # bool
    hidden: jax.Array  # (E, H) the task encoder's recurrent state before step t
    discounted_return: jax.Array  # for reward normalisation
    trial_return: jax.Array  # return of the trial in progress


class TrainState(NamedTuple):
    params: Any  # the agent's: policy (and RL2's GRU)
    opt_state: Any
    obs_stats: RunningStats
    return_stats: RunningStats
    env: EnvCarry
    key: jax.Array
    update: jax.Array  # () int32, updates done
    encoder: Any = None  # the task encoder's own state (VariBAD: VAE, optimiser, trial buffer, latent stats)


class Transition(NamedTuple):
    x: StepInput  # what the agent saw (raw obs; normalised at use)
    hidden: jax.Array
    latent: jax.Array  # what the encoder gave the policy (before `policy_input`)
    action: jax.Array  # the sampled action
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array  # the trial ended


class Rollout(NamedTuple):
    traj: Transition  # leaves (T, E, ...)
    last_value: jax.Array  # (E,) value of the state after the last step
    discounted_returns: jax.Array  # (T, E) running discounted returns, for reward normalisation
    stats: dict  # trial-return sum and count of the trials that finished


# Metrics of a chunk (the host divides sums by counts). Encoder metrics are 0 where the encoder has none.
PPO_METRIC_KEYS = ("policy_loss", "value_loss", "entropy", "approx_kl", "grad_norm")
METRIC_KEYS = PPO_METRIC_KEYS + varibad.VAE_METRIC_KEYS  # averaged over a chunk's updates
EVAL_KEYS = ("eval_return_sum", "eval_success_sum", "eval_train_return_sum", "eval_train_success_sum", "evals")
# on a mixture of task classes with a success criterion (ML10): the evaluation's success per class, (classes,)
CLASS_KEYS = ("eval_class_success_sum", "eval_train_class_success_sum")
SUMMED_KEYS = ("trial_return_sum", "trials", *EVAL_KEYS, *CLASS_KEYS)  # summed over a chunk
EVAL_STREAM = 0x5EED  # folded into a member's key for its evaluation rollouts


def finished_trial_stats(trial_returns: jax.Array, dones: jax.Array) -> dict:
    """Sum and count of the returns of the trials that finished (`dones`); the running returns of trials still
    in progress are left out by selection, so a non-finite one cannot reach the sum."""
    return {"trial_return_sum": jnp.sum(jnp.where(dones, trial_returns, 0.0)),
            "trials": jnp.sum(dones.astype(jnp.float32))}


def make_optimizer(config: Config) -> optax.GradientTransformation:
    """PPO's optimiser: global-norm clip, then Adam, over all policy parameters as one flat vector
    (`optax.flatten`: a few kernels over one vector instead of a few per leaf; the same arithmetic). The
    learning rate is a hyperparameter in the state (`set_learning_rate`), so members can differ in it."""
    return optax.flatten(optax.chain(
        optax.clip_by_global_norm(config.max_grad_norm),
        optax.inject_hyperparams(optax.adam)(learning_rate=config.lr, eps=config.adam_eps)))


def set_learning_rate(opt_state, lr):
    return optax.tree_utils.tree_set(opt_state, learning_rate=jnp.asarray(lr, jnp.float32))


def _zero_where(done: jax.Array, v: jax.Array) -> jax.Array:
    return jnp.where(done.reshape(done.shape + (1,) * (v.ndim - 1)), jnp.zeros_like(v), v)


@dataclass(frozen=True)
class Trainer:
    config: Config
    trial: Trial
    agent: Agent
    encoder: TaskEncoder
    optimizer: optax.GradientTransformation
    inits: tuple[str, ...] = ()  # initialisation schemes members may choose from (one parameter layout)
    eval_trial: Trial | None = None  # the evaluation's tasks and trial length (None: the training trial's)
    train_eval_trial: Trial | None = None  # with held-out evaluation tasks: the same evaluation on training tasks

    # ------------------------------------------------------------------ init
    def init(self, key: jax.Array, lr=None, scheme=0) -> TrainState:
        """A member's state: parameters drawn with `inits[scheme]` (default: `config.init`), Adam at `lr`."""
        cfg, trial = self.config, self.trial
        k_params, k_env, key = jax.random.split(key, 3)
        if len(self.inits) > 1:  # the schemes share one parameter layout, so a member picks its draw
            draws = [partial(init_params, self.agent.clone(policy_config=replace(self.agent.policy_config, init=s)),
                             k_params, trial.obs_dim) for s in self.inits]
            params = jax.lax.switch(scheme, draws)
        else:
            params = init_params(self.agent, k_params, trial.obs_dim)
        opt_state = set_learning_rate(self.optimizer.init(params), cfg.lr if lr is None else lr)
        env = self.reset_envs(k_env, cfg.num_envs)
        encoder = self.encoder.init(jax.random.fold_in(k_params, 1), cfg.num_envs, trial.max_trial_length,
                                    trial.n_episodes)
        return TrainState(params, opt_state, init_stats((trial.obs_dim,)), init_stats(), env, key, jnp.int32(0),
                          encoder)

    def reset_envs(self, key: jax.Array, n: int, tasks=None, trial: Trial | None = None) -> EnvCarry:
        """`n` fresh trials of `trial` (default the training one): of `tasks`, leaves `(n, ...)`, or of tasks
        drawn from its distribution."""
        trial = trial or self.trial
        keys = jax.random.split(key, n)
        trial_state, obs = trial.reset_batch(keys, tasks)
        prev_action = jnp.zeros((n,), jnp.int32) if self.trial.discrete else jnp.zeros((n, self.trial.action_dim))
        return EnvCarry(trial_state, obs, prev_action, jnp.zeros(n), jnp.ones(n, bool),
                        jnp.zeros((n, self.encoder.hidden_size)), jnp.zeros(n), jnp.zeros(n))

    # ---------------------------------------------------------- acting
    def log_std(self, params):
        return None if self.trial.discrete else params["params"]["policy"]["log_std"]

    def act(self, state: TrainState, params, obs, latent):
        """The actor-critic on normalised `obs` and the encoder's `latent` -> (actor_out, value)."""
        return self.agent.apply(params, obs, self.encoder.policy_input(state.encoder, latent), method=Agent.act)

    def policy_step(self, state: TrainState, hidden, x: StepInput):
        """One step of the agent on raw inputs `x` (batch `(E, ...)`): -> (hidden, latent, actor_out, value).

        `hidden` is the encoder state before step t; the returned one has folded in what the policy needs
        to act at t, and `latent` is what the encoder gave the policy."""
        x = x._replace(obs=self.normalise_obs(state.obs_stats, x.obs))
        hidden, latent = self.encoder.latent(state.params, state.encoder, hidden, x)
        actor_out, value = self.act(state, state.params, x.obs, latent)
        return hidden, latent, actor_out, value

    def embedding(self, state: TrainState, obs, latent):
        """The policy's latent embedding e (a hypernetwork's input) at raw `obs (..., S)` and the encoder's
        `latent (..., L)`, as the actor-critic computes it."""
        obs = self.normalise_obs(state.obs_stats, obs)
        _, sown = self.agent.apply(state.params, obs, self.encoder.policy_input(state.encoder, latent),
                                   method=Agent.act, mutable="intermediates")
        return sown["intermediates"]["policy"]["embedding"][0]

    def normalise_obs(self, stats, obs):
        return normalise(stats, obs) if self.config.normalise_obs else obs

    def env_step(self, state: TrainState, env: EnvCarry, encoder, key, *, greedy: bool, learn: bool,
                 trial: Trial | None = None):
        """Act in every env of `env` (trials of `trial`, default the training one) and step it:
        -> (env, encoder, (transition, trial return so far, TimeStep)).

        `greedy`: the policy's mode (argmax / Gaussian mean) instead of a sample. `learn`: record the
        transition into the encoder's state (training rollouts), and resample tasks at trial ends."""
        trial = trial or self.trial
        x = StepInput(env.obs, env.prev_action, env.prev_reward, env.trial_start)
        h, latent, actor_out, value = self.policy_step(state, env.hidden, x)
        log_std = self.log_std(state.params)
        discrete = self.trial.discrete
        action = dist.mode(actor_out, discrete) if greedy else dist.sample(key, actor_out, log_std, discrete)
        logp = dist.log_prob(actor_out, log_std, action, discrete)
        # the sampled action itself, unclipped, as VariBAD: the task charges its control cost on it and clamps
        # what the simulator sees; the encoder sees it too
        trial_state, ts = trial.step_batch(env.trial_state, action, resample_task=learn)
        h = self.encoder.observe(encoder, h, action, ts.reward, ts.next_obs, ts.done)
        if learn:
            encoder = self.encoder.record(encoder, env.obs, action, ts.reward, ts.next_obs, ts.done)
        new_env = EnvCarry(trial_state, ts.obs, _zero_where(ts.done, action), _zero_where(ts.done, ts.reward),
                           ts.done, h, discounted_return(env.discounted_return, ts.reward, ts.done, self.config.gamma),
                           _zero_where(ts.done, env.trial_return + ts.reward))
        transition = Transition(x, env.hidden, latent, action, logp, value, ts.reward, ts.done)
        return new_env, encoder, (transition, env.trial_return + ts.reward, ts)

    # --------------------------------------------------------------- rollout
    def rollout(self, state: TrainState) -> tuple[TrainState, Rollout]:
        """`num_steps` steps of every env with sampled actions, recording into the encoder's state."""

        def step(carry, key):
            env, encoder = carry
            env, encoder, (transition, trial_return, _) = self.env_step(state, env, encoder, key, greedy=False,
                                                                        learn=True)
            return (env, encoder), (transition, trial_return, env.discounted_return)

        keys = jax.random.split(state.key, self.config.num_steps + 1)
        (env, encoder), (traj, trial_returns, disc_returns) = jax.lax.scan(step, (state.env, state.encoder),
                                                                           keys[1:])
        _, _, _, last_value = self.policy_step(state, env.hidden, StepInput(env.obs, env.prev_action,
                                                                            env.prev_reward, env.trial_start))
        rollout = Rollout(traj, last_value, disc_returns, finished_trial_stats(trial_returns, traj.done))
        return state._replace(env=env, key=keys[0], encoder=encoder), rollout

    # ---------------------------------------------------------------- update
    def loss(self, params, state: TrainState, mb: Transition, advantages, returns):
        """PPO loss of minibatch `mb (T, B, ...)` under `params`; `state` supplies the rollout's normalisation
        statistics and the encoder's state."""
        cfg = self.config
        xs = mb.x._replace(obs=self.normalise_obs(state.obs_stats, mb.x.obs))
        latents = self.encoder.loss_latents(params, state.encoder, mb.hidden[0], xs, mb.latent)
        actor_out, value = self.act(state, params, xs.obs, latents)
        log_std = self.log_std(params)
        new_logp = dist.log_prob(actor_out, log_std, mb.action, self.trial.discrete)
        ent = dist.entropy(actor_out, log_std, self.trial.discrete)
        return ppo_loss(new_logp, mb.log_prob, advantages, value, mb.value, returns, ent,
                        clip_eps=cfg.clip_eps, value_coef=cfg.value_coef, entropy_coef=cfg.entropy_coef,
                        value_loss=cfg.value_loss)

    def minibatch_gradient(self, params, state: TrainState, batch):
        """((loss, parts), grads) of minibatch `batch = (mb, advantages, returns)`, each leaf (T, B, ...),
        in `accumulation_passes` passes over equal env slices, averaged: the loss is a mean over samples,
        so this is the one-pass gradient with 1/K of the activation memory."""
        grad_fn = jax.value_and_grad(self.loss, has_aux=True)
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

    def ppo_update(self, state: TrainState, rollout: Rollout):
        """GAE and the PPO epochs on one rollout -> (state with new params, optimiser, return stats, key;
        per-minibatch loss parts)."""
        cfg, traj = self.config, rollout.traj
        return_stats = update_stats(state.return_stats, rollout.discounted_returns.reshape(-1))
        rewards = scale_rewards(return_stats, traj.reward) if cfg.normalise_rewards else traj.reward
        advantages, returns = gae(rewards, traj.value, traj.done, rollout.last_value, cfg.gamma, cfg.gae_lambda)
        advantages = normalise_advantages(advantages)  # over the whole batch, once, as the reference

        def minibatch_step(carry, idx):
            params, opt_state = carry
            take = lambda v: jnp.take(v, idx, axis=1)  # split envs, keep time order
            batch = (jax.tree.map(take, traj), take(advantages), take(returns))
            (_, parts), grads = self.minibatch_gradient(params, state, batch)
            updates, opt_state = self.optimizer.update(grads, opt_state)  # Adam needs no params
            params = optax.apply_updates(params, updates)
            # the norm of the flat vector the optimiser sees: one reduction, not one per leaf
            parts = dict(parts, grad_norm=optax.tree.norm(ravel_pytree(grads)[0]))
            return (params, opt_state), parts

        def epoch(carry, key):
            perm = jax.random.permutation(key, cfg.num_envs).reshape(cfg.minibatches, -1)
            return jax.lax.scan(minibatch_step, carry, perm)

        key, k_epochs = jax.random.split(state.key)
        (params, opt_state), parts = jax.lax.scan(epoch, (state.params, state.opt_state),
                                                  jax.random.split(k_epochs, cfg.ppo_epochs))
        return state._replace(params=params, opt_state=opt_state, return_stats=return_stats, key=key), parts

    def update(self, state: TrainState, _=None):
        """One update: rollout -> PPO (under the rollout's normalisation statistics) -> observation statistics
        and the task encoder's own update."""
        state, rollout = self.rollout(state)
        state, parts = self.ppo_update(state, rollout)
        traj, key = rollout.traj, state.key
        obs_stats = update_stats(state.obs_stats, traj.x.obs.reshape(-1, traj.x.obs.shape[-1])) \
            if self.config.normalise_obs else state.obs_stats
        encoder, encoder_metrics = state.encoder, {}
        if self.encoder.update is not None:
            key, k_encoder = jax.random.split(key)
            encoder, encoder_metrics = self.encoder.update(encoder, traj.latent, k_encoder)
        state = state._replace(obs_stats=obs_stats, key=key, update=state.update + 1, encoder=encoder)
        zeros = dict.fromkeys(varibad.VAE_METRIC_KEYS, jnp.float32(0))
        metrics = {k: v.mean() for k, v in parts.items()} | zeros | encoder_metrics | rollout.stats
        return state, metrics

    # ----------------------------------------------------------------- chunk
    def run_chunk(self, state: TrainState, chunk=0):
        """`chunk_updates` updates of chunk number `chunk`, evaluating after every `eval_every`-th update of
        the run; metrics summed (returns, trial and evaluation counts) or averaged (losses). On a mixture of
        task classes with a success criterion the evaluation's success is summed per class too (`CLASS_KEYS`,
        `(classes,)`; `class_trials`).

        `chunk` must not be batched when the chunk is vmapped over members (`in_axes=(0, None)`): the
        evaluation is then a real branch, run only when due."""
        cfg = self.config

        def step(state, i):
            state, metrics = self.update(state)
            if not cfg.eval_every:
                return state, metrics
            due = (chunk * cfg.chunk_updates + i + 1) % cfg.eval_every == 0

            def evaluation_of(s):
                result = self.evaluate(s)
                out = {"eval_return_sum": result["return"].mean(), "eval_success_sum": result["success"].mean(),
                       "eval_train_return_sum": jnp.float32(0), "eval_train_success_sum": jnp.float32(0),
                       "evals": jnp.float32(1)}
                if self.train_eval_trial is not None:
                    on_train = self.evaluate(s, trial=self.train_eval_trial)
                    out |= {"eval_train_return_sum": on_train["return"].mean(),
                            "eval_train_success_sum": on_train["success"].mean()}
                for k, trial in class_trials.items():
                    out[k] = trial.class_means((result if k == CLASS_KEYS[0] else on_train)["success"])
                return out

            def no_evaluation(s):
                return dict.fromkeys(EVAL_KEYS, jnp.float32(0)) | {k: jnp.zeros(len(t.env.members))
                                                                   for k, t in class_trials.items()}

            return state, metrics | jax.lax.cond(due, evaluation_of, no_evaluation, state)

        class_trials = self.class_trials()
        state, per_update = jax.lax.scan(step, state, jnp.arange(cfg.chunk_updates))
        metrics = {k: per_update[k].mean() for k in METRIC_KEYS}
        for k in SUMMED_KEYS:
            if k in per_update:
                metrics[k] = per_update[k].sum(axis=0)
            elif k not in CLASS_KEYS:  # a run without evaluation: zero sums and counts
                metrics[k] = jnp.float32(0)
        return state, metrics

    def train(self, key: jax.Array, lr=None):
        """The whole run in one call (tests, sweeps): returns (final state, per-chunk metrics)."""
        return jax.lax.scan(self.run_chunk, self.init(key, lr), jnp.arange(self.config.num_chunks))

    # ------------------------------------------------------------ evaluation
    def class_trials(self) -> dict[str, MixtureTrial]:
        """The evaluations whose success is also summed per class (mixtures of task classes with a success
        criterion), by their chunk-metric key of `CLASS_KEYS`."""
        if not self.config.eval_every:
            return {}
        trials = dict(zip(CLASS_KEYS, (self.eval_trial or self.trial, self.train_eval_trial), strict=True))
        return {k: t for k, t in trials.items() if isinstance(t, MixtureTrial) and t.has_success}

    def play(self, state: TrainState, env: EnvCarry, key: jax.Array, steps: int, greedy: bool,
             trial: Trial | None = None):
        """`steps` steps of the trials in `env` (of `trial`, default the training one) with `state`'s policy,
        tasks never resampled and nothing learned: -> per step `(transition, TimeStep, TrialState acted in)`,
        leaves `(steps, n, ...)`."""

        def step(env, k):
            acted_in = env.trial_state
            env, _, (transition, _, ts) = self.env_step(state, env, state.encoder, k, greedy=greedy, learn=False,
                                                        trial=trial)
            return env, (transition, ts, acted_in)

        return jax.lax.scan(step, env, jax.random.split(key, steps))[1]

    def evaluate(self, state: TrainState, key: jax.Array | None = None, tasks: int | None = None,
                 greedy: bool = True, trial: Trial | None = None) -> dict:
        """One whole trial of the evaluation trial (`trial`, default `eval_split`'s tasks and `eval_episodes`
        episodes) on each of `tasks` (default `eval_tasks`) fresh tasks, acting with the policy's mode (`greedy`;
        else sampled actions) and the encoder running as in training, nothing learned -> {"return": (tasks,) the trial's
        return, "success": (tasks,) the fraction of its episodes in which the task's success criterion held at
        some step (0 for tasks without one)}.

        The reference's metric (jacooba/hyper `utils/evaluation.py`): fresh tasks, every episode of the trial,
        deterministic actions, raw rewards, success per episode. `key` defaults to a stream derived from the
        state's key without advancing it, so evaluating changes nothing that training computes."""
        trial = trial or self.eval_trial or self.trial
        key = jax.random.fold_in(state.key, EVAL_STREAM) if key is None else key
        k_reset, k_play = jax.random.split(key)
        env = self.reset_envs(k_reset, tasks or self.config.eval_tasks, trial=trial)
        _, ts, _ = self.play(state, env, k_play, trial.max_trial_length, greedy=greedy, trial=trial)
        in_trial = jnp.cumsum(ts.done, axis=0) - ts.done == 0  # up to and including the step that ends the trial
        episode = jnp.cumsum(ts.episode_done, axis=0) - ts.episode_done  # (T, n) the episode each step is in
        solved = [jnp.any(ts.success & in_trial & (episode == k), axis=0) for k in range(trial.n_episodes)]
        return {"return": jnp.sum(jnp.where(in_trial, ts.reward, 0.0), axis=0),
                "success": jnp.mean(jnp.stack(solved).astype(jnp.float32), axis=0)}


def make_trial(config: Config) -> Trial:
    return trial_of(make(config.env), config.episodes_per_trial or None)


def make_eval_trial(config: Config, trial: Trial) -> Trial | None:
    """The evaluation's trial where it differs from training's (held-out tasks, another episode count);
    ConfigError where the task has no held-out split or the observation would change shape."""
    if config.eval_split == "train" and not config.eval_episodes:
        return None
    env = trial.env
    if config.eval_split == "test":
        if not hasattr(env, "split"):
            raise ConfigError(f"invalid value for eval_split='test': the task {config.env!r} has no held-out split")
        env = make(config.env, split="test")
    evaluation = trial_of(env, config.eval_episodes or trial.n_episodes)
    if evaluation.obs_dim != trial.obs_dim:
        raise ConfigError(f"invalid value for eval_episodes={config.eval_episodes}: trials of "
                          f"{evaluation.n_episodes} and {trial.n_episodes} episodes observe differently (the "
                          f"episode-done flag exists only with more than one)")
    return evaluation


def make_encoder(config: Config, trial: Trial, agent: Agent) -> TaskEncoder:
    if config.encoder == "rl2":
        return rl2.task_encoder(agent, config.gru_size)
    return varibad.task_encoder(varibad.VAE(EncoderConfig.of(config), trial.obs_dim, trial.action_dim, trial.discrete))


def make_train(config: Config, inits: tuple[str, ...] = ()) -> Trainer:
    """The trainer of `config`; `inits`: initialisation schemes its members may be drawn with (`init`'s
    `scheme` indexes them; default `config.init` alone; one scheme replaces `config.init`). They must share one
    parameter layout: the hypernetwork schemes of one base size do (`check_inits`)."""
    config = config.validate()
    inits = tuple(inits) or (config.init,)
    check_inits(config, inits)
    if len(inits) == 1:
        config = config.replace(init=inits[0])
    trial = make_trial(config)
    agent = Agent(EncoderConfig.of(config), PolicyConfig.of(config), trial.action_dim, trial.discrete)
    evaluation = make_eval_trial(config, trial)
    on_train = trial_of(trial.env, evaluation.n_episodes) if config.eval_split == "test" else None
    return Trainer(config, trial, agent, make_encoder(config, trial, agent), make_optimizer(config), inits,
                   evaluation, on_train)


def check_inits(config: Config, inits: tuple[str, ...]) -> None:
    """ConfigError unless every scheme in `inits` exists for `config.architecture`, once."""
    valid = SCHEMES[config.architecture]
    for name in inits:
        if name not in valid:
            raise ConfigError(f"invalid init scheme {name!r} for architecture {config.architecture}: choose from "
                              f"{', '.join(valid)}")
    if len(set(inits)) != len(inits):
        raise ConfigError(f"init schemes repeat: {','.join(inits)}")
