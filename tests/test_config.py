"""The config's field table: parsing, declared ranges and choices, dotted keys, unknown keys, descriptions."""

import dataclasses
import json
import math
from pathlib import Path

import pytest

from hyperjax.config import DOTTED, FIELDS, Config, ConfigError, apply_overrides, describe, from_dict, parse_value


def test_every_field_declares_a_group_and_help_and_every_numeric_field_a_range():
    for name, f in FIELDS.items():
        assert f.metadata["group"] in ("env", "run", "eval", "encoder", "policy", "ppo"), name
        assert f.metadata["help"], name
        if f.type in (int, float) and name != "seed":
            assert f.metadata["lo"] is not None, name  # every number has a declared lower bound
        assert f.type in (int, float, bool, str), name  # real types: the parse table needs no string annotations


@pytest.mark.parametrize("name", sorted(n for n, f in FIELDS.items() if f.type in (int, float)))
def test_non_finite_and_out_of_range_values_are_refused(name):
    f = FIELDS[name]
    lo, hi = f.metadata["lo"], f.metadata["hi"]
    bad = ["nan", "inf", "-inf"]
    if lo is not None:
        bad.append(repr(lo if f.metadata["lo_open"] else (lo - 1 if f.type is int else lo - 1e-3)))
    if hi is not None:
        bad.append(repr(hi + 1 if f.type is int else hi * 2 + 1))
    for text in bad:
        with pytest.raises(ConfigError, match=name):
            apply_overrides(Config(), [f"{name}={text}"])


def test_the_issues_examples_are_refused_and_legal_values_pass():
    for item in ("episodes_per_trial=-1", "clip_eps=-1", "entropy_coef=nan", "checkpoint_min_seconds=nan",
                 "lr=inf", "frames=1e30", "gamma=0", "gae_lambda=1.5", "env=nowhere", "init=hfi"):
        with pytest.raises(ConfigError):
            apply_overrides(Config(), [item])
    c = apply_overrides(Config(), ["gamma=1", "gae_lambda=0", "entropy_coef=0", "episodes_per_trial=0",
                                   "fused=false", "value_loss=huber"])
    assert (c.gamma, c.gae_lambda, c.fused, c.value_loss) == (1.0, 0.0, False, "huber")


def test_dotted_keys_name_the_same_fields_as_flat_ones():
    assert DOTTED["ppo.lr"] == "lr" and DOTTED["encoder.kl_weight"] == "kl_weight"
    assert apply_overrides(Config(), ["ppo.lr=3e-4", "encoder.gru_size=32"]) == \
        apply_overrides(Config(), ["lr=3e-4", "gru_size=32"])
    assert parse_value("run.frames", "4e6") == 4_000_000
    with pytest.raises(ConfigError, match="unknown config key 'policy.lr'"):
        parse_value("policy.lr", "1e-3")  # lr is in group ppo


def test_from_dict_refuses_unknown_keys_and_loads_every_committed_run_config():
    saved = dict(Config().to_dict(), experiment="grid_bias", seeds=5, lrs=[1e-3])
    assert from_dict(saved) == Config()
    with pytest.raises(ConfigError, match="unknown config key 'learning_rate'"):
        from_dict(dict(saved, learning_rate=1e-3))
    configs = sorted(Path(__file__).parents[1].glob("results/**/config.json"))
    assert configs
    for path in configs:  # results written by earlier versions still load
        from_dict(json.loads(path.read_text()))


def test_describe_lists_every_field_with_type_default_and_help():
    rows = describe(Config(lr=3e-4))
    assert [r["name"] for r in rows] == [f.name for f in dataclasses.fields(Config)]
    lr = next(r for r in rows if r["name"] == "lr")
    assert lr["key"] == "ppo.lr" and lr["type"] == "float" and lr["value"] == 3e-4
    assert math.isclose(lr["default"], 1e-3) and "learning rate" in lr["help"]


def test_modules_take_only_their_group_so_settings_outside_it_reach_no_module():
    """The narrow sections hold exactly their group's fields; a change outside a group leaves its section (and
    so the flax module built from it, a hashable definition) equal, and a change inside it does not."""
    from hyperjax.agent import Agent
    from hyperjax.config import EncoderConfig, PolicyConfig
    from hyperjax.networks.policy import ActorCritic

    for section, group in ((PolicyConfig, "policy"), (EncoderConfig, "encoder")):
        names = [f.name for f in dataclasses.fields(section)]
        assert names == [n for n, f in FIELDS.items() if f.metadata["group"] == group]
        assert all(dataclasses.fields(section)[i].metadata == FIELDS[n].metadata for i, n in enumerate(names))
    base = Config(architecture="hypernetwork", init="bias", encoder="varibad")
    outside = base.replace(lr=3e-4, gru_size=64, num_envs=32, eval_every=3)
    assert ActorCritic(PolicyConfig.of(base), 4, True) == ActorCritic(PolicyConfig.of(outside), 4, True)
    assert hash(PolicyConfig.of(base)) == hash(PolicyConfig.of(outside))
    assert EncoderConfig.of(base) != EncoderConfig.of(outside)  # gru_size is the encoder's
    assert PolicyConfig.of(base) != PolicyConfig.of(base.replace(init="hfi"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        PolicyConfig.of(base).init = "hfi"
    agent = Agent(EncoderConfig.of(base), PolicyConfig.of(base), 4, True)
    assert not hasattr(agent.policy_config, "lr") and not hasattr(agent.encoder_config, "architecture")


def test_embed_dim_sets_the_three_embedding_widths_and_an_action_width_of_0_drops_the_action():
    """`embed_dim` (config.json files of earlier versions, `--set`) is an alias of the three widths; each
    width shapes its layer, and action 0 leaves the action out of the GRU's input and of the decoders."""
    import jax
    import jax.numpy as jnp

    from hyperjax.config import EncoderConfig
    from hyperjax.encoders.varibad import VAE

    old = from_dict({"embed_dim": 8, "encoder": "varibad"})
    assert (old.action_embed_dim, old.reward_embed_dim, old.state_embed_dim) == (8, 8, 8)
    assert apply_overrides(Config(), ["encoder.embed_dim=4"]).state_embed_dim == 4
    with pytest.raises(ConfigError, match="action_embed_dim"):
        apply_overrides(Config(), ["embed_dim=-1"])
    for action, decoder in ((0, "reward"), (0, "state"), (6, "state")):
        cfg = Config(encoder="varibad", decoder=decoder, action_embed_dim=action, reward_embed_dim=3,
                     state_embed_dim=32)
        vae = VAE(EncoderConfig.of(cfg), 7, 2, False)
        params = jax.eval_shape(vae.init, jax.random.key(0), jnp.zeros((1, cfg.gru_size)), jnp.zeros((1, 2)),
                                jnp.zeros((1,)), jnp.zeros((1, 7)))["params"]
        core = params["encoder"]["core"]
        assert core["state_embed"]["kernel"].shape == (7, 32) and core["reward_embed"]["kernel"].shape == (1, 3)
        assert ("action_embed" in core) == (action > 0) and ("action_embed" in params["decoder"]) == (action > 0)
        assert core["gru"]["ir"]["kernel"].shape[0] == action + 3 + 32  # the GRU's input: the embeddings
