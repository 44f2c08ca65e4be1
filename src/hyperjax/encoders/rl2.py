"""RL2's task encoder: a GRU over (previous action, previous reward, current state).

The hidden state is the task embedding the policy conditions on; it is reset to zero only at
trial starts (not at episode boundaries inside a trial) and trained end to end through the
PPO loss. Each input is embedded (Linear -> ReLU) before the GRU, as in VariBAD's encoder; as there,
the embeddings have PyTorch's default Linear initialisation and the GRU orthogonal weights (input and
recurrent; per gate here, over the stacked gates in PyTorch) and zero biases.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import linen as nn

from hyperjax.encoders.base import TaskEncoder
from hyperjax.initialisers.base import orthogonal
from hyperjax.networks.linear import TorchLinear


def encode_action(action: jax.Array, action_dim: int, discrete: bool) -> jax.Array:
    """(B,) int or (B, A) float -> (B, A) float."""
    if discrete:
        return jax.nn.one_hot(action, action_dim)
    return action.astype(jnp.float32)


def embed_widths(config) -> tuple[int, int, int]:
    """(action, reward, state) embedding widths of an `EncoderConfig`."""
    return config.action_embed_dim, config.reward_embed_dim, config.state_embed_dim


class TransitionGRU(nn.Module):
    """The recurrent encoder: embed (a, r, s) (Linear -> ReLU each, of `widths`; an action width of 0 leaves
    the action out, as the reference's `action_embedding_size` 0), then a GRU step.

    `embed` has no recurrence, so a rollout embeds all `(T, B)` inputs at once and only the
    GRU cell runs inside the time scan."""

    hidden_size: int
    widths: tuple[int, int, int]  # action, reward, state

    def setup(self):
        action, reward, state = self.widths
        self.action_embed = TorchLinear(action) if action else None
        self.reward_embed = TorchLinear(reward)
        self.state_embed = TorchLinear(state)
        self.gru = nn.GRUCell(self.hidden_size, kernel_init=orthogonal(), recurrent_kernel_init=orthogonal())

    def embed(self, action: jax.Array, reward: jax.Array, state: jax.Array) -> jax.Array:
        """(..., A), (...), (..., S) -> (..., sum of the widths)."""
        parts = [nn.relu(self.reward_embed(reward[..., None])), nn.relu(self.state_embed(state))]
        if self.action_embed is not None:
            parts.insert(0, nn.relu(self.action_embed(action)))
        return jnp.concatenate(parts, axis=-1)

    def step(self, h: jax.Array, embedded: jax.Array) -> jax.Array:
        h, _ = self.gru(h, embedded)
        return h

    def __call__(self, h, action, reward, state):
        return self.step(h, self.embed(action, reward, state))


def reset_at_trial_start(h: jax.Array, trial_start: jax.Array) -> jax.Array:
    """Zero the hidden state of every env whose trial starts now; `h (B, H)`, `trial_start (B,)`."""
    return jnp.where(trial_start[:, None], 0.0, h)


def task_encoder(agent, hidden_size: int) -> TaskEncoder:
    """RL2 as a `TaskEncoder`: the GRU's weights are the agent's (`agent.encode`, `agent.encode_sequence`),
    so the PPO loss trains them; the latent is the GRU state itself, and there is no state or update of
    its own."""

    def latent(params, state, h, x):
        h = agent.apply(params, h, x, method="encode")
        return h, h

    def loss_latents(params, state, h0, xs, latents):
        return agent.apply(params, h0, xs, method="encode_sequence")

    return TaskEncoder(
        init=lambda key, num_envs, trial_length, episodes: None,
        latent=latent,
        policy_input=lambda state, latent: latent,
        observe=lambda state, h, action, reward, next_obs, done: h,
        record=lambda state, obs, action, reward, next_obs, done: state,
        loss_latents=loss_latents,
        update=None,
        hidden_size=hidden_size,
        latent_size=hidden_size,
    )
