"""The task-encoder interface: what the trainer needs from RL2, VariBAD or any new encoder.

A `TaskEncoder` is a NamedTuple of pure functions over the encoder's own state, in the spirit of
optax's `GradientTransformation`. The trainer calls them in this order for every step and update:

    state = enc.init(key, num_envs, trial_length, episodes)   once per member (episodes: per trial)
    h, latent = enc.latent(params, state, h, x)       before acting at step t (history up to s_t)
    latent = enc.policy_input(state, latent)          as the policy's latent encoder receives it
    h = enc.observe(state, h, a_t, r_t, s_t+1, done)  after the env step (done: the trial ended)
    state = enc.record(state, s_t, a_t, r_t, s_t+1, done)          training rollouts only
    latents = enc.loss_latents(params, state, h0, xs, latents)    inside the PPO loss
    state, metrics = enc.update(state, latents, key)  after the PPO epochs (None: nothing to train)

`params` are the agent's (policy and, for RL2, the GRU): an encoder trained by the RL loss reads its
weights from them, one with its own objective keeps them in `state`. `h` is the per-env recurrent state
`(E, hidden_size)`, zero at the start of a run. `x` is a `StepInput` with normalised observations;
`observe` and `record` get raw transitions. Shapes: `latent (E, latent_size)`; in `loss_latents`,
`h0 (B, H)` is the recurrent state before the minibatch's first step, `xs` and `latents` lead `(T, B)`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple


class TaskEncoder(NamedTuple):
    init: Callable
    latent: Callable
    policy_input: Callable
    observe: Callable
    record: Callable
    loss_latents: Callable
    update: Callable | None
    hidden_size: int
    latent_size: int
    metric_keys: tuple[str, ...] = ()  # what `update` reports (0 where it does not run)
