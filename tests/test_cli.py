"""Bad input: one clear line on stderr, exit code 2, nothing written."""

import subprocess
import sys

import pytest

from hyperjax.cli import main


def run_cli(args, tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exc:
        sys.exit(main([*args, "--out", str(out)] if args and args[0] == "run" else args))
    err = capsys.readouterr().err.strip()
    return exc.value.code, err, out


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "no_such_experiment"], "unknown experiment 'no_such_experiment'; valid experiments: "),
        (["run", "grid_rl2", "--set", "no_such_key=1"], "unknown config key 'no_such_key'"),
        (["run", "grid_rl2", "--set", "lr=fast"], "invalid value for lr: 'fast' is not a number"),
        (["run", "grid_rl2", "--set", "num_envs=2.5"], "invalid value for num_envs: '2.5' is not an integer"),
        (["run", "grid_rl2", "--set", "lr"], "--set expects key=value"),
        (["run", "grid_rl2", "--set", "init=hfi"], "invalid value for init='hfi': standard supports"),
        (["run", "grid_rl2", "--frames", "0"], "argument --frames: must be a positive integer"),
        (["run", "grid_rl2", "--frames", "-5"], "argument --frames: must be a positive integer"),
        (["run", "grid_rl2", "--seeds", "0"], "argument --seeds: must be a positive integer"),
        (["run", "grid_rl2", "--set", "gamma=1.5"], "invalid value for gamma=1.5"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(args, message, tmp_path, capsys):
    code, err, out = run_cli(args, tmp_path, capsys)
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert message in err
    assert not out.exists()


def test_unknown_experiment_lists_valid_names(tmp_path, capsys):
    _, err, _ = run_cli(["run", "nope"], tmp_path, capsys)
    assert "grid_rl2" in err


def test_list_prints_names_with_descriptions(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    names = [line.split()[0] for line in lines]
    assert "grid_rl2" in names
    assert all(len(line.split()) > 1 for line in lines)


def test_console_script_is_installed():
    r = subprocess.run([sys.executable, "-m", "hyperjax.cli", "list"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "grid_rl2" in r.stdout


def test_run_shorter_than_a_trial_says_no_return(tmp_path, capsys):
    """A run that ends before any trial finishes has no return to report; the CLI says so instead of 'nan'."""
    args = ["run", "grid_rl2", "--frames", "20", "--quiet",
            "--set", "num_envs=2", "num_steps=10", "num_minibatches=1", "updates_per_chunk=1"]
    assert main([*args, "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "no return: no member finished a trial" in out and "nan" not in out
