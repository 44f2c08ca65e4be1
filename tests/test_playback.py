"""`hyperjax eval` and `hyperjax render` on a trained run: the training metric's own evaluation on more tasks,
eval.json, and a Grid-World trial as an animated image; bad requests get one line and exit 2."""

import json

import numpy as np
import pytest
from PIL import Image

from hyperjax.cli import main
from hyperjax.config import Config
from hyperjax.runner import run

TINY = Config(env="grid_world", encoder="rl2", architecture="standard", base_size="XS", gru_size=8, num_envs=8,
              num_steps=30, num_minibatches=2, frames=8 * 30 * 2, updates_per_chunk=1, eval_every=1, eval_tasks=4,
              checkpoint_min_seconds=0)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "grid_rl2"
    run("grid_rl2", TINY, 2, out, progress=False)
    return out


def test_eval_prints_every_member_and_writes_eval_json(trained, capsys):
    assert main(["eval", str(trained), "--tasks", "6", "--seed", "3"]) == 0
    printed = capsys.readouterr().out
    assert "seed_0" in printed and "seed_1" in printed and "over 6 tasks, greedy" in printed
    result = json.loads((trained / "eval.json").read_text())
    assert result["tasks"] == 6 and result["greedy"] and set(result["members"]) == {"seed_0", "seed_1"}
    returns = np.asarray([m["returns"] for m in result["members"].values()])
    assert returns.shape == (2, 6) and np.isfinite(returns).all()
    # the same tasks and policy give the same returns: evaluation is deterministic given its seed
    assert main(["eval", str(trained), "--tasks", "6", "--seed", "3"]) == 0
    again = json.loads((trained / "eval.json").read_text())
    assert again["members"] == result["members"]
    assert main(["eval", str(trained), "--tasks", "6", "--seed", "3", "--sample"]) == 0
    assert not json.loads((trained / "eval.json").read_text())["greedy"]


def test_render_writes_an_animated_gif_of_one_trial(trained, tmp_path, capsys):
    out = tmp_path / "trial.gif"
    assert main(["render", str(trained), "--out", str(out), "--task", "2", "--sample"]) == 0
    assert "60 frames" in capsys.readouterr().out  # one 4 x 15-step trial
    with Image.open(out) as gif:
        assert 1 < gif.n_frames <= 60  # Pillow merges consecutive equal frames (steps the agent stood still)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"))
    assert first.shape[2] == 3 and not np.array_equal(first, last)  # the agent moved


def test_bad_requests_get_one_line_and_exit_2(trained, tmp_path, capsys):
    assert main(["eval", str(tmp_path / "nowhere")]) == 2
    assert main(["render", str(trained), "--task", "99"]) == 2
    assert main(["eval", str(trained), "--test"]) == 2  # Grid-World has no held-out split
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("hyperjax: error: ") for line in err)
    assert "out of range" in err[1] and "no held-out split" in err[2]


def test_wandb_logging_records_each_chunks_scalars(tmp_path, monkeypatch):
    """--wandb: each chunk's scalars go to the W&B run (a recording stand-in here)."""
    import hyperjax.runner as runner

    logged = []

    class Recording:
        def log(self, scalars):
            logged.append(scalars)

        def finish(self):
            logged.append("finished")

    monkeypatch.setattr(runner, "_wandb_run", lambda *args: Recording())
    run("grid_rl2", TINY, 1, tmp_path / "recorded", progress=False, wandb="hyperjax-test")
    assert logged[-1] == "finished" and [x["chunk"] for x in logged[:-1]] == [0, 1]
    assert {"eval_return/mean", "return/mean", "loss/value_loss", "frames"} <= set(logged[-2])


@pytest.mark.slow
def test_wandb_offline_run_writes_its_run_file(tmp_path, monkeypatch):
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    out = tmp_path / "offline"
    run("grid_rl2", TINY, 1, out, progress=False, wandb="hyperjax-test")
    run_id = (out / "wandb_run_id").read_text().strip()
    files = list((out / "wandb").glob(f"offline-run-*-{run_id}/run-{run_id}.wandb"))
    assert len(files) == 1 and files[0].stat().st_size > 0
