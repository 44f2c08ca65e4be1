"""The CLI's config discovery and relaunch: `hyperjax config`, `run --config`, `--env`, presets, the CPU hint."""

import json

from hyperjax import experiments
from hyperjax.cli import _cpu_hint, _run_config, build_parser, main


def test_config_lists_every_field_with_type_value_and_help(capsys):
    assert main(["config", "grid_bias"]) == 0
    out = capsys.readouterr().out
    assert "ppo.lr" in out and "float" in out and "policy learning rate" in out
    assert "encoder.kl_weight" in out and "(default 0.01)" in out  # grid_bias sets 1.0 over the default
    assert main(["config", "no_such_experiment"]) == 2


def test_run_config_relaunches_a_saved_config_json(tmp_path):
    saved = experiments.get("grid_rl2").replace(lr=3e-4, gru_size=24)
    path = tmp_path / "config.json"
    path.write_text(json.dumps({"experiment": "grid_rl2", "seeds": 3, "lrs": [3e-4], **saved.to_dict()}))
    args = build_parser().parse_args(["run", "--config", str(path), "--set", "num_envs=32"])
    config = _run_config(args)
    assert config == saved.replace(num_envs=32)
    assert (args.experiment, args.seeds, args.lrs) == ("grid_rl2", 3, [3e-4])
    path.write_text(json.dumps({"experiment": "grid_rl2", "learning_rate": 1e-3}))
    assert main(["run", "--config", str(path), "--out", str(tmp_path / "r")]) == 2  # unknown key
    assert not (tmp_path / "r").exists()


def test_env_flag_and_presets_reach_the_config(tmp_path, capsys):
    assert main(["run", "grid_rl2", "--env", "nowhere:Task", "--out", str(tmp_path / "r")]) == 2
    assert "cannot import 'nowhere'" in capsys.readouterr().err and not (tmp_path / "r").exists()
    args = build_parser().parse_args(["run", "ant_dir_bias+large_batch"])
    assert _run_config(args).num_envs == 2048


def test_a_gpu_sized_experiment_on_the_cpu_prints_one_line_with_a_command_that_fits(capsys):
    args = build_parser().parse_args(["run", "ant_dir_bias"])
    _cpu_hint(args, _run_config(args))
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sized for a GPU" in err[0] and "hyperjax run ant_dir_bias --frames 25600" in err[0]
    args = build_parser().parse_args(["run", "grid_bias"])
    _cpu_hint(args, _run_config(args))
    assert capsys.readouterr().err == ""
