"""One frozen dataclass describes an experiment; `--set key=value` overrides its fields.

Defaults are VariBAD's Grid-World settings (SPEC section 4); experiments in `experiments/`
override what differs. Every field is a plain value, so a config round-trips through JSON.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field, fields
from typing import Any

ARCHITECTURES = ("standard", "hypernetwork", "film")
ENCODERS = ("rl2", "varibad")
SCHEMES = {
    "standard": ("normc", "orthogonal", "kaiming"),
    "hypernetwork": ("kaiming", "normc", "orthogonal", "hfi", "weight", "bias", "weight_bias"),
    "film": ("normc", "bias"),
}
BASE_SIZE_NAMES = ("XS", "S", "M", "L", "XL", "XXL")


class ConfigError(ValueError):
    """A config value or override that cannot be used; the message names the field."""


@dataclass(frozen=True)
class Config:
    # --- task ---
    env: str = "grid_world"
    episodes_per_trial: int = 0  # 0: the task's paper default (Grid-World 4, MuJoCo 2)

    # --- budget and batch ---
    frames: int = 2_000_000  # environment steps per seed
    num_envs: int = 16  # parallel environments per seed
    num_steps: int = 60  # rollout length per update (per env)
    updates_per_chunk: int = 0  # 0: choose so that about 100 chunks are logged
    seed: int = 0

    # --- task encoder ---
    encoder: str = "rl2"
    gru_size: int = 128
    latent_dim: int = 5  # VariBAD latent m
    embed_dim: int = 16  # embedding width of action / reward / state before the GRU
    # VariBAD
    vae_lr: float = 1e-3
    kl_weight: float = 0.01
    decoder: str = "reward"  # reward | state
    reward_likelihood: str = "auto"  # auto | bernoulli | gaussian; auto: Bernoulli (Grid-World), Gaussian (MuJoCo)
    vae_updates: int = 3  # VAE gradient steps per policy update
    vae_buffer_trials: int = 1000  # complete trials kept on the device, at least (each env its latest ceil(N/E))
    vae_batch_trials: int = 25
    vae_subsample_elbos: int = 0  # 0: the ELBO at every t of the trial; else this many t per trial
    vae_subsample_decodes: int = 0  # 0: decode every transition of the trial; else this many per ELBO term
    vae_gru_unroll: int = 1  # GRU steps per loop iteration of the VAE update's scan over a trial (same result)

    # --- policy ---
    architecture: str = "standard"
    init: str = "normc"  # see SCHEMES
    base_size: str = "M"
    latent_embedding_dim: int = 10  # latent encoder width (hypernetwork input)
    hyper_hidden: int = 0  # 0: linear hypernetwork; else one hidden layer of this width
    fused: bool = True  # fused hypernetwork apply (no per-sample weights)
    hidden_gain: float = 5.0 / 3.0  # normc gain of hidden base layers (tanh)
    actor_head_gain: float = 0.0  # 0: 0.01 for categorical, 1.0 for Gaussian (VariBAD)
    hyper_head_gain: float = math.sqrt(2.0)  # gain of f's output layers under HyperInit
    init_log_std: float = 0.0

    # --- PPO ---
    lr: float = 1e-3
    ppo_epochs: int = 2
    num_minibatches: int = 4  # per epoch, each a slice of the envs (whole rollouts, time order kept)
    ppo_minibatch_samples: int = 0  # > 0: instead, minibatches of this many (t, env) samples whatever num_envs
    # is (one minibatch if the batch is smaller; `minibatches` is the count): the reference's PPO rate at any batch
    ppo_pass_samples: int = 65536  # most (t, env) samples per forward/backward pass: a larger minibatch
    # accumulates its gradient over equal env slices (`accumulation_passes`); same gradient, bounded memory
    clip_eps: float = 0.05
    value_coef: float = 0.5
    value_loss: str = "mse"  # mse | huber (smooth L1, delta 1: VariBAD's default; both clipped)
    entropy_coef: float = 0.01
    gamma: float = 0.95
    gae_lambda: float = 0.95
    max_grad_norm: float = 0.5
    adam_eps: float = 1e-8
    normalise_obs: bool = True
    normalise_rewards: bool = True
    normalise_latent: bool = True

    # --- host loop ---
    checkpoint_every: int = 10  # chunks between checkpoints ...
    checkpoint_min_seconds: float = 30.0  # ... but at most one per this many seconds (the last one always)
    description: str = field(default="", compare=False)

    # derived -------------------------------------------------------------------------
    @property
    def steps_per_update(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def minibatches(self) -> int:
        """PPO minibatches per epoch: `num_minibatches`, or as many as `ppo_minibatch_samples` makes."""
        if self.ppo_minibatch_samples > 0:
            return max(1, self.steps_per_update // self.ppo_minibatch_samples)
        return self.num_minibatches

    @property
    def accumulation_passes(self) -> int:
        """Passes per PPO minibatch: the fewest equal env slices of at most `ppo_pass_samples` samples."""
        envs = self.num_envs // self.minibatches
        k = max(1, -(-envs * self.num_steps // self.ppo_pass_samples))
        while envs % k:
            k += 1
        return k

    @property
    def num_updates(self) -> int:
        return max(1, self.frames // self.steps_per_update)

    @property
    def chunk_updates(self) -> int:
        if self.updates_per_chunk > 0:
            return min(self.updates_per_chunk, self.num_updates)
        return max(1, self.num_updates // 100)

    @property
    def num_chunks(self) -> int:
        return max(1, self.num_updates // self.chunk_updates)

    @property
    def total_frames(self) -> int:
        """Frames actually trained per seed (whole chunks of whole updates)."""
        return self.num_chunks * self.chunk_updates * self.steps_per_update

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    def replace(self, **kw) -> Config:
        return dataclasses.replace(self, **kw).validate()

    def validate(self) -> Config:
        def bad(name, msg):
            raise ConfigError(f"invalid value for {name}={getattr(self, name)!r}: {msg}")

        for name in ("frames", "num_envs", "num_steps", "gru_size", "latent_dim", "ppo_epochs",
                     "num_minibatches", "latent_embedding_dim", "embed_dim", "checkpoint_every", "ppo_pass_samples",
                     "vae_gru_unroll"):
            if getattr(self, name) <= 0:
                bad(name, "must be positive")
        if self.checkpoint_min_seconds < 0:
            bad("checkpoint_min_seconds", "must be 0 or more")
        for name in ("lr", "vae_lr", "max_grad_norm", "adam_eps"):
            if not getattr(self, name) > 0:
                bad(name, "must be positive")
        for name in ("vae_subsample_elbos", "vae_subsample_decodes"):
            if getattr(self, name) < 0:
                bad(name, "must be 0 (all) or a positive count")
        if self.hyper_hidden < 0:
            bad("hyper_hidden", "must be 0 (linear) or a positive width")
        if not 0 < self.gamma <= 1:
            bad("gamma", "must lie in (0, 1]")
        if not 0 <= self.gae_lambda <= 1:
            bad("gae_lambda", "must lie in [0, 1]")
        if self.encoder not in ENCODERS:
            bad("encoder", f"choose one of {', '.join(ENCODERS)}")
        if self.architecture not in ARCHITECTURES:
            bad("architecture", f"choose one of {', '.join(ARCHITECTURES)}")
        if self.init not in SCHEMES[self.architecture]:
            bad("init", f"{self.architecture} supports {', '.join(SCHEMES[self.architecture])}")
        if self.base_size not in BASE_SIZE_NAMES:
            bad("base_size", f"choose one of {', '.join(BASE_SIZE_NAMES)}")
        if self.value_loss not in ("mse", "huber"):
            bad("value_loss", "choose mse or huber")
        if self.decoder not in ("reward", "state"):
            bad("decoder", "choose reward or state")
        if self.ppo_minibatch_samples < 0:
            bad("ppo_minibatch_samples", "must be 0 (use num_minibatches) or a positive count")
        if self.ppo_minibatch_samples > 0 and self.num_envs % self.minibatches:
            bad("ppo_minibatch_samples", f"makes {self.minibatches} minibatches, which must divide num_envs="
                f"{self.num_envs} (minibatches are slices of whole env rollouts)")
        if self.ppo_minibatch_samples == 0 and self.num_envs % self.num_minibatches:
            bad("num_minibatches", f"must divide num_envs={self.num_envs} (recurrent minibatches split envs)")
        if self.frames < self.steps_per_update:
            bad("frames", f"must be at least num_envs * num_steps = {self.steps_per_update}")
        return self


FIELD_TYPES = {f.name: f.type for f in fields(Config)}


def parse_value(name: str, text: str) -> Any:
    """Parse `text` for field `name` with the field's type; raises ConfigError naming the field."""
    if name not in FIELD_TYPES:
        raise ConfigError(f"unknown config key {name!r}; valid keys: {', '.join(sorted(FIELD_TYPES))}")
    kind = FIELD_TYPES[name]
    try:
        if kind == "bool":
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if kind == "int":
            value = float(text)  # accept 4e6
            if value != int(value):
                raise ValueError
            return int(value)
        if kind == "float":
            return float(text)
        return text
    except ValueError:
        expected = {"int": "an integer", "float": "a number", "bool": "true or false"}.get(kind, kind)
        raise ConfigError(f"invalid value for {name}: {text!r} is not {expected}") from None


def apply_overrides(config: Config, overrides: list[str]) -> Config:
    """Apply `key=value` strings to `config`, then validate."""
    values = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, text = item.split("=", 1)
        values[key.strip()] = parse_value(key.strip(), text.strip())
    return dataclasses.replace(config, **values).validate()


def from_dict(d: dict[str, Any]) -> Config:
    known = {k: v for k, v in d.items() if k in FIELD_TYPES}
    return Config(**known)
