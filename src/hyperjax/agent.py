"""The meta-RL agent: task encoder + actor-critic, as one flax module with plain-pytree params.

Every encoder gives the policy a *latent* per step; `act(obs, latent)` is the actor-critic on it.

* RL2 (`encoder_config.encoder == "rl2"`): params `{"params": {"encoder": ..., "policy": ...}}`; the latent is
  the GRU state. `encode` folds one step `(a_{t-1}, r_{t-1}, s_t)` into it (reset at trial starts),
  `__call__` = encode + act, and `encode_sequence` runs the GRU over a whole rollout `(T, B, ...)` for
  RL2's recurrent PPO update: inputs embedded at once, only the GRU cell inside `lax.scan`.
* VariBAD: params `{"params": {"policy": ...}}` only. The recurrent VAE (`encoders/varibad.py`) has
  its own parameters and optimiser; its latents enter `act` as constants.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from flax import linen as nn

from hyperjax.config import EncoderConfig, PolicyConfig
from hyperjax.encoders.rl2 import TransitionGRU, embed_widths, encode_action, reset_at_trial_start
from hyperjax.networks.policy import ActorCritic


class StepInput(NamedTuple):
    """What the agent sees at time t, for a batch `(B, ...)` (or a rollout `(T, B, ...)`)."""

    obs: jax.Array  # normalised state s_t
    prev_action: jax.Array  # a_{t-1}, zero at trial start
    prev_reward: jax.Array  # r_{t-1}, zero at trial start
    trial_start: jax.Array  # bool: s_t is the first state of a trial


def latent_size(config: EncoderConfig) -> int:
    """Width of the latent the policy conditions on: RL2's GRU state, VariBAD's (mean, logvar)."""
    return config.gru_size if config.encoder == "rl2" else 2 * config.latent_dim


class Agent(nn.Module):
    encoder_config: EncoderConfig
    policy_config: PolicyConfig
    action_dim: int
    discrete: bool

    def setup(self):
        if self.encoder_config.encoder == "rl2":
            self.encoder = TransitionGRU(self.encoder_config.gru_size, embed_widths(self.encoder_config))
        self.policy = ActorCritic(self.policy_config, self.action_dim, self.discrete)

    def _embed(self, x: StepInput) -> jax.Array:
        return self.encoder.embed(encode_action(x.prev_action, self.action_dim, self.discrete), x.prev_reward, x.obs)

    def act(self, obs: jax.Array, latent: jax.Array):
        """`obs (..., S)`, `latent (..., latent_size)` -> (actor_out (..., A), value (...))."""
        return self.policy(obs, latent)

    def encode(self, h: jax.Array, x: StepInput) -> jax.Array:
        """RL2, one step: `h (B, H)` -> h'."""
        return self.encoder.step(reset_at_trial_start(h, x.trial_start), self._embed(x))

    def __call__(self, h: jax.Array, x: StepInput):
        """RL2, one step: `h (B, H)` -> (h', actor_out (B, A), value (B,))."""
        h = self.encode(h, x)
        actor_out, value = self.act(x.obs, h)
        return h, actor_out, value

    def encode_sequence(self, h0: jax.Array, xs: StepInput) -> jax.Array:
        """RL2, a rollout: `h0 (B, H)`, `xs` leading `(T, B)` -> the GRU state after each step `(T, B, H)`."""
        embedded = self._embed(xs)

        def gru(h, inp):
            e, start = inp
            h = self.encoder.step(reset_at_trial_start(h, start), e)
            return h, h

        _, hs = nn.scan(lambda mdl, h, inp: gru(h, inp), variable_broadcast="params", split_rngs={"params": False})(
            self, h0, (embedded, xs.trial_start))
        return hs


def init_params(agent: Agent, key: jax.Array, obs_dim: int):
    obs = jnp.zeros((1, obs_dim))
    if agent.encoder_config.encoder != "rl2":
        return agent.init(key, obs, jnp.zeros((1, latent_size(agent.encoder_config))), method=Agent.act)
    h = jnp.zeros((1, agent.encoder_config.gru_size))
    prev_action = jnp.zeros((1,), jnp.int32) if agent.discrete else jnp.zeros((1, agent.action_dim))
    x = StepInput(obs, prev_action, jnp.zeros((1,)), jnp.ones((1,), bool))
    return agent.init(key, h, x)
