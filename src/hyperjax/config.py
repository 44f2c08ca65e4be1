"""One frozen dataclass describes an experiment; `--set key=value` overrides its fields.

Every field is declared with its type, group, default, valid range or choices and a one-line help text
(`F(...)`): the declaration is the parse table (`parse_value`), the validation (`Config.validate`, which
rejects NaN, infinities and out-of-range values) and the documentation (`describe`, `hyperjax config`).
Keys may be flat (`lr`) or dotted with their group (`ppo.lr`). Defaults are a small Grid-World setting;
`experiments/` holds the reference's settings per task. Every field is a plain value, so a config
round-trips through JSON; `from_dict` refuses keys it does not know.

`Config` is the experiment's record (what the CLI, `config.json` and `experiments/` read and write) and the
trainer, which composes the modules, reads it whole. The modules take only their group, as a narrow frozen
section: `PolicyConfig.of(config)` for the actor-critic and its initialisers, `EncoderConfig.of(config)` for
the task encoders (RL2's GRU, VariBAD's VAE). A section has exactly its group's fields, with the same
declarations, so a module cannot read (or be retraced on) a setting outside its group.
"""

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
GROUPS = ("env", "run", "eval", "encoder", "policy", "ppo")
RUN_DIR_KEYS = ("experiment", "seeds", "lrs", "inits", "processes")  # what a run's config.json holds besides the fields
# keys that set several fields at once (config.json files of earlier versions hold `embed_dim`)
ALIASES = {"embed_dim": ("action_embed_dim", "reward_embed_dim", "state_embed_dim")}


class ConfigError(ValueError):
    """A config value or override that cannot be used; the message names the field."""


def F(default, group: str, help: str, *, lo=None, hi=None, lo_open: bool = False, choices=None, compare=True):
    """A config field: `lo <= value <= hi` (`lo < value` with `lo_open`), or one of `choices`."""
    return field(default=default, compare=compare,
                 metadata={"group": group, "help": help, "lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices})


@dataclass(frozen=True)
class Config:
    # --- task ---
    env: str = F("grid_world", "env", "task distribution (hyperjax_envs.names())")
    episodes_per_trial: int = F(0, "env", "episodes per trial; 0: the task's paper default", lo=0, hi=1000)

    # --- budget and batch ---
    frames: int = F(2_000_000, "run", "environment steps per member", lo=1, hi=10**13)
    num_envs: int = F(16, "ppo", "parallel environments per member", lo=1, hi=2**24)
    num_steps: int = F(60, "ppo", "rollout length per update (per env)", lo=1, hi=10**6)
    updates_per_chunk: int = F(0, "run", "updates per logged chunk; 0: about 100 chunks in a run", lo=0)
    seed: int = F(0, "run", "base seed (member s uses the s-th key split from it)", lo=0, hi=2**31 - 1)

    # --- task encoder ---
    encoder: str = F("rl2", "encoder", "task encoder", choices=ENCODERS)
    gru_size: int = F(128, "encoder", "GRU hidden size", lo=1, hi=65536)
    latent_dim: int = F(5, "encoder", "VariBAD latent m's dimension", lo=1, hi=4096)
    action_embed_dim: int = F(16, "encoder", "width of the action embedding before the GRU and in the decoders; 0: "
                              "actions are not input", lo=0, hi=65536)
    reward_embed_dim: int = F(16, "encoder", "width of the reward embedding before the GRU", lo=1, hi=65536)
    state_embed_dim: int = F(16, "encoder", "width of the state embedding before the GRU and in the decoders", lo=1,
                             hi=65536)
    vae_lr: float = F(1e-3, "encoder", "VAE Adam learning rate", lo=0.0, hi=1.0, lo_open=True)
    kl_weight: float = F(0.01, "encoder", "weight of the ELBO's KL terms", lo=0.0, hi=1e6)
    decoder: str = F("reward", "encoder", "what the VAE decodes", choices=("reward", "state", "reward+state"))
    reward_likelihood: str = F("auto", "encoder", "reward decoder; auto: Bernoulli (discrete tasks), Gaussian",
                               choices=("auto", "bernoulli", "gaussian"))
    vae_updates: int = F(3, "encoder", "VAE gradient steps per policy update", lo=0, hi=10**4)
    vae_buffer_trials: int = F(1000, "encoder", "complete trials kept for the VAE, at least", lo=1, hi=10**8)
    vae_batch_trials: int = F(25, "encoder", "trials per VAE step", lo=1, hi=10**6)
    vae_subsample_elbos: int = F(0, "encoder", "0: the ELBO at every t of a trial; else this many t", lo=0)
    vae_subsample_decodes: int = F(0, "encoder", "0: decode every transition; else this many per ELBO term", lo=0)
    vae_gru_unroll: int = F(1, "encoder", "GRU steps per loop iteration of the VAE's scan (same result)", lo=1,
                            hi=4096)
    normalise_latent: bool = F(True, "encoder", "running normalisation of VariBAD's latent for the policy")

    # --- policy ---
    architecture: str = F("standard", "policy", "policy architecture", choices=ARCHITECTURES)
    init: str = F("normc", "policy", "initialisation scheme (depends on the architecture: SCHEMES)")
    base_size: str = F("M", "policy", "base network widths (networks/base.py BASE_SIZES)", choices=BASE_SIZE_NAMES)
    latent_embedding_dim: int = F(10, "policy", "latent encoder width (the hypernetwork's input)", lo=1, hi=65536)
    hyper_hidden: int = F(0, "policy", "0: linear hypernetwork; else one hidden layer of this width", lo=0,
                          hi=65536)
    fused: bool = F(True, "policy", "fused hypernetwork apply (no per-sample weights)")
    hidden_gain: float = F(5.0 / 3.0, "policy", "normc gain of hidden base layers (tanh)", lo=0.0, hi=100.0,
                           lo_open=True)
    actor_head_gain: float = F(0.0, "policy", "0: 0.01 for categorical, 1.0 for Gaussian policies", lo=0.0,
                               hi=100.0)
    hyper_head_gain: float = F(math.sqrt(2.0), "policy", "gain of f's output layers under HyperInit", lo=0.0,
                               hi=100.0, lo_open=True)
    init_log_std: float = F(0.0, "policy", "initial log-std of a Gaussian policy", lo=-20.0, hi=20.0)

    # --- PPO ---
    lr: float = F(1e-3, "ppo", "policy learning rate (init's default; --lrs sweeps it)", lo=0.0, hi=1.0,
                  lo_open=True)
    ppo_epochs: int = F(2, "ppo", "PPO epochs per update", lo=1, hi=10**4)
    num_minibatches: int = F(4, "ppo", "minibatches per epoch, each a slice of the envs", lo=1)
    ppo_minibatch_samples: int = F(0, "ppo", "> 0: minibatches of this many samples instead, at any num_envs",
                                   lo=0)
    ppo_pass_samples: int = F(65536, "ppo", "most samples per forward/backward pass (gradient accumulation)", lo=1)
    clip_eps: float = F(0.05, "ppo", "PPO clip range (ratio and value)", lo=0.0, hi=1.0, lo_open=True)
    value_coef: float = F(0.5, "ppo", "value loss coefficient", lo=0.0, hi=1e6)
    value_loss: str = F("mse", "ppo", "value loss (both clipped); huber: smooth L1, VariBAD's",
                        choices=("mse", "huber"))
    entropy_coef: float = F(0.01, "ppo", "entropy bonus coefficient", lo=0.0, hi=1e6)
    gamma: float = F(0.95, "ppo", "discount", lo=0.0, hi=1.0, lo_open=True)
    gae_lambda: float = F(0.95, "ppo", "GAE lambda", lo=0.0, hi=1.0)
    max_grad_norm: float = F(0.5, "ppo", "global gradient-norm clip", lo=0.0, hi=1e6, lo_open=True)
    adam_eps: float = F(1e-8, "ppo", "Adam epsilon", lo=0.0, hi=1.0, lo_open=True)
    normalise_obs: bool = F(True, "ppo", "running normalisation of states for the policy")
    normalise_rewards: bool = F(True, "ppo", "scale rewards by the running std of the discounted return")

    # --- evaluation (the paper's metric) ---
    eval_every: int = F(0, "eval", "updates between evaluations on fresh tasks; 0: none", lo=0)
    eval_tasks: int = F(16, "eval", "fresh tasks (one whole trial each) per evaluation and member", lo=1, hi=2**20)
    eval_split: str = F("train", "eval", "task variations evaluated: the training ones, or held-out test ones "
                        "(tasks with a split, e.g. Meta-World)", choices=("train", "test"))
    eval_episodes: int = F(0, "eval", "episodes per evaluation trial; 0: as in training", lo=0, hi=1000)
    metric_window: float = F(0.01, "eval", "summary.json's metric: the mean over this last fraction of training "
                             "(the paper's 1%; ML10: 10%)", lo=0.0, hi=1.0, lo_open=True)

    # --- host loop ---
    checkpoint_every: int = F(10, "run", "chunks between checkpoints ...", lo=1)
    checkpoint_min_seconds: float = F(30.0, "run", "... but at most one per this many seconds (and the last)",
                                      lo=0.0, hi=1e9)
    description: str = F("", "run", "one line shown by `hyperjax list`", compare=False)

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

    def replace(self, **kw) -> "Config":
        return dataclasses.replace(self, **kw).validate()

    def validate(self) -> "Config":
        """Every field against its declaration, then the checks across fields; ConfigError naming the field."""

        def bad(name, msg):
            raise ConfigError(f"invalid value for {name}={getattr(self, name)!r}: {msg}")

        for f in fields(self):
            check_field(f, getattr(self, f.name), bad)
        from hyperjax_envs.registry import resolve

        try:
            resolve(self.env)  # a registered name, an entry point, or MODULE:FACTORY (imported here)
        except ValueError as e:
            raise ConfigError(f"invalid value for env: {e}") from None
        if self.init not in SCHEMES[self.architecture]:
            bad("init", f"{self.architecture} supports {', '.join(SCHEMES[self.architecture])}")
        if self.ppo_minibatch_samples > 0 and self.num_envs % self.minibatches:
            bad("ppo_minibatch_samples", f"makes {self.minibatches} minibatches, which must divide num_envs="
                f"{self.num_envs} (minibatches are slices of whole env rollouts)")
        if self.ppo_minibatch_samples == 0 and self.num_envs % self.num_minibatches:
            bad("num_minibatches", f"must divide num_envs={self.num_envs} (recurrent minibatches split envs)")
        if self.frames < self.steps_per_update:
            bad("frames", f"must be at least num_envs * num_steps = {self.steps_per_update}")
        return self


def _section(name: str, group: str, doc: str) -> type:
    """A frozen dataclass of `Config`'s `group` fields (same types, defaults and declarations), with
    `of(config)`, the section of a `Config`."""
    group_fields = [(f.name, f.type, field(default=f.default, metadata=f.metadata))
                    for f in fields(Config) if f.metadata["group"] == group]
    cls = dataclasses.make_dataclass(name, group_fields, frozen=True)
    cls.__module__ = __name__
    cls.of = classmethod(lambda c, config: c(**{n: getattr(config, n) for n, _, _ in group_fields}))
    cls.__doc__ = doc
    return cls


PolicyConfig = _section("PolicyConfig", "policy", "The actor-critic's settings (the `policy` group of `Config`).")
EncoderConfig = _section("EncoderConfig", "encoder", "The task encoder's settings (the `encoder` group of `Config`).")


def check_field(f: dataclasses.Field, value, bad) -> None:
    """`value` against field `f`'s declared type, range and choices (`bad(name, message)` raises)."""
    m, kind = f.metadata, f.type
    if kind is bool:
        if not isinstance(value, bool):
            bad(f.name, "must be true or false")
        return
    if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        bad(f.name, "must be an integer")
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            bad(f.name, "must be a number")
        if not math.isfinite(value):
            bad(f.name, "must be finite")
    if kind is str and not isinstance(value, str):
        bad(f.name, "must be a string")
    if m.get("choices") and value not in m["choices"]:
        bad(f.name, f"choose one of {', '.join(m['choices'])}")
    lo, hi = m.get("lo"), m.get("hi")
    if lo is not None and (value <= lo if m.get("lo_open") else value < lo):
        bad(f.name, f"must be {'above' if m.get('lo_open') else 'at least'} {lo:g}")
    if hi is not None and value > hi:
        bad(f.name, f"must be at most {hi:g}")


FIELDS = {f.name: f for f in fields(Config)}
DOTTED = {f"{f.metadata['group']}.{f.name}": f.name for f in fields(Config)}


def _targets(key: str) -> tuple[str, ...]:
    """The fields a key sets: one (flat `lr`, dotted `ppo.lr`), or an alias's (`embed_dim`, `encoder.embed_dim`)."""
    alias = key.partition(".")[2] if key.startswith("encoder.") else key
    return ALIASES.get(alias) or (field_name(key),)


def field_name(key: str) -> str:
    """The field a flat (`lr`) or dotted (`ppo.lr`) key names; ConfigError for an unknown key."""
    if key in FIELDS:
        return key
    if key in DOTTED:
        return DOTTED[key]
    raise ConfigError(f"unknown config key {key!r}; valid keys: {', '.join(sorted(FIELDS))} "
                      f"(or dotted with their group, e.g. ppo.lr; `hyperjax config` lists them)")


def parse_value(key: str, text: str) -> Any:
    """Parse `text` for the field `key` names with the field's type; raises ConfigError naming the field."""
    name = field_name(key)
    kind = FIELDS[name].type
    try:
        if kind is bool:
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if kind is int:
            value = float(text)  # accept 4e6
            if not math.isfinite(value) or value != int(value):
                raise ValueError
            return int(value)
        if kind is float:
            return float(text)
        return text
    except (ValueError, OverflowError):
        expected = {int: "an integer", float: "a number", bool: "true or false"}.get(kind, str(kind))
        raise ConfigError(f"invalid value for {name}: {text!r} is not {expected}") from None


def apply_overrides(config: Config, overrides: list[str]) -> Config:
    """Apply `key=value` strings to `config`, then validate."""
    values = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, text = item.split("=", 1)
        for name in _targets(key.strip()):
            values[name] = parse_value(name, text.strip())
    return dataclasses.replace(config, **values).validate()


def from_dict(d: dict[str, Any]) -> Config:
    """The config of a dict of fields (flat or dotted keys, e.g. a run's config.json, whose run-directory keys
    `RUN_DIR_KEYS` are skipped); ConfigError for an unknown key or a bad value."""
    values = {name: v for k, v in d.items() if k not in RUN_DIR_KEYS for name in _targets(k)}
    try:
        return Config(**values).validate()
    except TypeError as e:
        raise ConfigError(str(e)) from None


def describe(config: Config | None = None) -> list[dict]:
    """Every field: name, dotted key, type, value (of `config`, default the defaults), default and help."""
    config = config or Config()
    return [{"name": f.name, "key": f"{f.metadata['group']}.{f.name}", "type": f.type.__name__,
             "value": getattr(config, f.name), "default": f.default, "help": f.metadata["help"]}
            for f in fields(Config)]
