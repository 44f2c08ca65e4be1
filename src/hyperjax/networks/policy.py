"""The actor-critic every trainer path uses, for the three policy families of the paper.

    obs (B, obs_dim) --normalised--> state encoder (Linear -> tanh, width w0) --> state_emb
    latent (B, latent_dim) --normalised--> latent encoder (Linear -> tanh, width 10) --> e

(both Linear layers with PyTorch's default initialisation, as the reference's)

* standard:      base MLP over concat(state_emb, e)        (e concatenated to the state)
* hypernetwork:  base MLP over state_emb, all of its parameters generated from e
* film:          base MLP over state_emb with its own weights, per-unit scale/bias from e

The actor and the critic each have their own base network (and hypernetwork heads); the
state and latent encoders are shared. Returns `(actor_out (B, A), value (B,))`: logits for a
categorical policy, means for a Gaussian one (its state-independent log-std is the
`log_std` parameter). The embedding `e` is sown as `intermediates/embedding` for analysis.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import linen as nn

from hyperjax.config import PolicyConfig
from hyperjax.initialisers.base import BASE_INITIALISERS, kaiming
from hyperjax.networks.base import BASE_SIZES, BaseMLP
from hyperjax.networks.linear import TorchLinear


def actor_head_gain(config: PolicyConfig, discrete: bool) -> float:
    if config.actor_head_gain > 0:
        return config.actor_head_gain
    return 0.01 if discrete else 1.0


class ActorCritic(nn.Module):
    config: PolicyConfig
    action_dim: int
    discrete: bool

    @nn.compact
    def __call__(self, obs: jax.Array, latent: jax.Array) -> tuple[jax.Array, jax.Array]:
        cfg = self.config
        widths = BASE_SIZES[cfg.base_size]
        # the embeddings as the reference's: PyTorch's default Linear, then tanh
        state_emb = jnp.tanh(TorchLinear(widths[0], name="state_encoder")(obs))
        e = jnp.tanh(TorchLinear(cfg.latent_embedding_dim, name="latent_encoder")(latent))
        self.sow("intermediates", "embedding", e)  # kept only when applied with mutable="intermediates"

        if cfg.architecture == "standard":
            x = jnp.concatenate([state_emb, e], axis=-1)
            f = BASE_INITIALISERS[cfg.init]
            actor_out = BaseMLP((*widths[1:], self.action_dim), kernel_init=f(cfg.hidden_gain),
                                head_init=f(actor_head_gain(cfg, self.discrete)), name="actor")(x)
            # PyTorch nn.Linear's default (Kaiming-uniform, a=sqrt(5)) on the critic head, as VariBAD
            value = BaseMLP((*widths[1:], 1), kernel_init=f(cfg.hidden_gain),
                            head_init=kaiming(1 / 3**0.5), name="critic")(x)
        elif cfg.architecture == "hypernetwork":
            from hyperjax.networks.hypernetwork import HyperBase

            actor_out = HyperBase.from_config(cfg, widths, self.action_dim, actor_head_gain(cfg, self.discrete),
                                              name="actor")(state_emb, e)
            value = HyperBase.from_config(cfg, widths, 1, 1.0, name="critic")(state_emb, e)
        else:
            from hyperjax.networks.film import FiLMBase

            actor_out = FiLMBase.from_config(cfg, widths, self.action_dim, actor_head_gain(cfg, self.discrete),
                                             name="actor")(state_emb, e)
            value = FiLMBase.from_config(cfg, widths, 1, 1.0, name="critic")(state_emb, e)

        if not self.discrete:
            self.param("log_std", nn.initializers.constant(cfg.init_log_std), (self.action_dim,))
        return actor_out, value[..., 0]
