"""Parameter counts of the actor-critic, for plotting the scaling study against base or total size.

Counted from the parameter shapes of `ActorCritic.init` (`jax.eval_shape`: nothing is allocated),
so they hold for every architecture, base size and hypernetwork width.

* `base_actor`, `base_critic`: parameters of the base network acting on the state embedding, as a
  plain MLP (kernels and biases). Hypernetwork: what it generates per sample. FiLM: its own kernels
  plus the generated biases (the scales fold into the kernels). Standard: its actor / critic MLPs,
  whose first layer also takes `e`; there the base network is the whole policy after the encoders.
* `generated_actor`, `generated_critic`: numbers the hypernetwork produces per sample (FiLM: a scale
  and a bias per unit; standard: 0).
* `hypernetwork`: learned parameters of the actor and critic hypernetworks (heads + hidden layer).
* `learned_base`: learned parameters of the base networks themselves (standard: = `base`; FiLM:
  its kernels; hypernetwork: 0).
* `encoders`: state and latent encoders; `other`: the Gaussian log-std.
* `total` = encoders + learned_base + hypernetwork + other: every learned policy parameter (the task
  encoder, GRU / VAE, is not part of the policy and is not counted).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hyperjax.config import Config, PolicyConfig
from hyperjax.initialisers.base import as_template
from hyperjax.networks.base import BASE_SIZES, base_shapes, count_params


def parameter_counts(config: Config, obs_dim: int, action_dim: int, *, discrete: bool = False,
                     latent_input_dim: int | None = None) -> dict[str, int]:
    """Counts for the actor-critic of `config` (`ActorCritic(PolicyConfig.of(config), action_dim, discrete)`)
    on `obs (B, obs_dim)`.

    `latent_input_dim`: width of the latent the policy receives (default: VariBAD's (mean, logvar),
    2 * config.latent_dim); it only changes `encoders` and `total`.
    """
    from hyperjax.networks.policy import ActorCritic

    latent_input_dim = latent_input_dim or 2 * config.latent_dim
    model = ActorCritic(PolicyConfig.of(config), action_dim, discrete)
    params = jax.eval_shape(model.init, jax.random.key(0), jnp.zeros((1, obs_dim)),
                            jnp.zeros((1, latent_input_dim)))["params"]
    widths = BASE_SIZES[config.base_size]
    outs = {"actor": action_dim, "critic": 1}
    own = {h: count_params(params[h]) for h in outs}  # everything under the actor / critic module

    if config.architecture == "standard":
        base, generated, learned_base = own, {h: 0 for h in outs}, own
    else:
        base = {h: count_params(as_template(base_shapes(widths, out))) for h, out in outs.items()}
        if config.architecture == "hypernetwork":
            generated, learned_base = base, {h: 0 for h in outs}
        else:  # film: a scale and a bias per unit; its own kernels are learned
            generated = {h: 2 * sum((*widths[1:], out)) for h, out in outs.items()}
            learned_base = {h: count_params(params[h]["base"]) for h in outs}
    counts = {
        "base_actor": base["actor"], "base_critic": base["critic"], "base": base["actor"] + base["critic"],
        "generated_actor": generated["actor"], "generated_critic": generated["critic"],
        "hypernetwork": sum(own.values()) - sum(learned_base.values()),
        "learned_base": sum(learned_base.values()),
        "encoders": count_params(params["state_encoder"]) + count_params(params["latent_encoder"]),
        "other": count_params(params.get("log_std", {})),
        "total": count_params(params),
    }
    assert counts["total"] == sum(counts[k] for k in ("encoders", "learned_base", "hypernetwork", "other"))
    return counts
