"""Research workflow: resume is bit-identical, vmapped seeds match separate runs, NaN guard (a diverged seed is
recorded, the others go on), bad input."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hyperjax
from hyperjax.checkpoint import Checkpointer, LayoutError
from hyperjax.config import Config
from hyperjax.metrics_log import MetricsLog
from hyperjax.runner import RunError, code_version, read_metrics, run
from hyperjax.train import METRIC_KEYS, Trainer, finished_trial_stats, make_train

TINY = Config(env="grid_world", frames=6 * 2 * 8 * 60, num_envs=8, num_steps=60, gru_size=8, base_size="XS",
              num_minibatches=2, updates_per_chunk=2, checkpoint_every=1, checkpoint_min_seconds=0,
              description="tiny")


def restore_final(out):
    trainer = make_train(TINY)
    like = jax.vmap(trainer.init)(jax.random.split(jax.random.PRNGKey(0), 1), jnp.full(1, TINY.lr))
    ck = Checkpointer(out / "checkpoints")
    state = ck.restore(like)
    ck.close()
    return state


def test_resume_after_crash_is_bit_identical_and_metrics_have_no_gaps(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    run("tiny", TINY, 1, a, progress=False)
    run("tiny", TINY, 1, b, progress=False)
    # simulate a crash during chunk 6: checkpoint 5 never written (4 is the latest), chunk 5 already logged
    for step in (5, 6):
        shutil.rmtree(b / "checkpoints" / str(step))
    lines = (b / "metrics.csv").read_text().splitlines()
    (b / "metrics.csv").write_text("\n".join(lines[:7]) + "\n")  # header + chunks 0..5; 5 must be redone
    (b / "summary.json").unlink()
    summary = run("tiny", TINY, 1, b, resume=True, progress=False)
    assert summary["resumed_from_chunk"] == 4
    sa, sb = restore_final(a), restore_final(b)
    for x, y in zip(jax.tree.leaves(sa), jax.tree.leaves(sb), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    fa, ra, _ = read_metrics(a)
    fb, rb, _ = read_metrics(b)
    np.testing.assert_array_equal(fa, fb)  # no gaps, no duplicates
    assert list(fb) == sorted(set(fb))
    np.testing.assert_array_equal(ra, rb)


def test_vmapped_seeds_match_separate_runs():
    trainer = make_train(TINY.replace(frames=3 * 2 * 8 * 60))
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    _, together = jax.jit(jax.vmap(trainer.train))(keys)
    single = jax.jit(trainer.train)
    for i in range(3):
        _, alone = single(keys[i])
        # batching can reorder float reductions; the trajectories must still agree closely
        np.testing.assert_allclose(np.asarray(together["trial_return_sum"][i]), np.asarray(alone["trial_return_sum"]),
                                   rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(np.asarray(together["value_loss"][i]), np.asarray(alone["value_loss"]),
                                   rtol=1e-3, atol=1e-5)


def test_nan_in_the_first_chunk_says_no_checkpoint_was_written(tmp_path, monkeypatch):
    original = Trainer.run_chunk

    def poisoned(self, state, chunk=0):
        state, metrics = original(self, state, chunk)
        return state, dict(metrics, value_loss=jnp.float32(jnp.nan))

    monkeypatch.setattr(Trainer, "run_chunk", poisoned)
    with pytest.raises(RunError, match=r"chunk 0 \(seed_0\).*stopped; no checkpoint was written before it$"):
        run("tiny", TINY, 1, tmp_path / "r", progress=False)


def test_planted_nan_stops_run_and_previous_checkpoint_restores(tmp_path, monkeypatch):
    original = Trainer.run_chunk

    def poisoned(self, state, chunk=0):
        state, metrics = original(self, state, chunk)
        metrics["value_loss"] = jnp.where(state.update > 3 * self.config.chunk_updates, jnp.nan,
                                          metrics["value_loss"])
        return state, metrics

    monkeypatch.setattr(Trainer, "run_chunk", poisoned)
    with pytest.raises(RunError, match=r"non-finite loss or parameters in chunk 3 \(seed_0\).*checkpoint: chunk 3"):
        run("tiny", TINY, 1, tmp_path / "r", progress=False)
    monkeypatch.setattr(Trainer, "run_chunk", original)
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())  # the report can show the failure
    assert summary["diverged"] == {"seed_0": 3} and "every member has diverged" in summary["stopped"]
    assert np.isnan(summary["return_mean"])
    ck = Checkpointer(tmp_path / "r" / "checkpoints")
    assert ck.latest_step() == 3
    ck.close()
    state = restore_final(tmp_path / "r")
    assert int(state.update[0]) == 3 * TINY.chunk_updates
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(state.params))


def test_a_diverged_seed_is_recorded_and_the_others_train_on(tmp_path, monkeypatch):
    from hyperjax import parallel

    original = parallel.sharded_chunk

    def poison_seed_1_from_chunk_2(*args, **kwargs):
        state, chunk_fn = original(*args, **kwargs)
        calls = []

        def poisoned(s, index):
            s, m = chunk_fn(s, index)
            calls.append(1)
            if len(calls) > 2:
                m = dict(m, value_loss=m["value_loss"].at[1].set(jnp.nan))
            return s, m

        return state, poisoned

    monkeypatch.setattr(parallel, "sharded_chunk", poison_seed_1_from_chunk_2)
    summary = run("tiny", TINY, 2, tmp_path / "r", progress=False)
    assert summary["diverged"] == {"seed_1": 2}
    assert json.loads((tmp_path / "r" / "diverged.json").read_text()) == {"seed_1": 2}
    _, returns, _ = read_metrics(tmp_path / "r")
    assert returns.shape == (6, 2) and np.isnan(returns[2:, 1]).all() and np.isfinite(returns[:, 0]).all()
    assert np.isnan(summary["return_per_member"]["seed_1"])
    assert summary["return_mean"] == summary["return_per_member"]["seed_0"] and summary["return_se"] == 0.0
    with open(tmp_path / "r" / "metrics.csv") as f:  # the logged losses are those of the seed that trains on
        assert all(np.isfinite(float(row["value_loss"])) for row in csv.DictReader(f))


def test_learning_rate_sweep_crossed_with_seeds(tmp_path):
    summary = run("tiny", TINY.replace(frames=2 * 2 * 8 * 60), 2, tmp_path / "s", lrs=[1e-3, 1e-4], progress=False)
    assert set(summary["per_lr"]) == {"0.001", "0.0001"}
    assert list(summary["return_per_member"]) == ["lr0.001_seed_0", "lr0.001_seed_1", "lr0.0001_seed_0",
                                                  "lr0.0001_seed_1"]
    _, returns, labels = read_metrics(tmp_path / "s")
    assert returns.shape == (2, 4) and labels[0] == "lr0.001_seed_0"
    with open(tmp_path / "s" / "metrics.csv") as f:  # losses per learning rate too; their mean is the members'
        for row in csv.DictReader(f):
            per_lr = [float(row[f"approx_kl_lr{lr}"]) for lr in ("0.001", "0.0001")]
            assert np.mean(per_lr) == pytest.approx(float(row["approx_kl"]), rel=1e-4)
            assert per_lr[0] != per_lr[1]  # the two rates train differently
    assert summary["code"] == code_version()


def test_code_version_names_this_checkouts_commit():
    root = Path(__file__).resolve().parents[1]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True)
    code = code_version()
    assert code["version"] == hyperjax.__version__
    if head.returncode != 0:  # not a git checkout (e.g. an unpacked sdist): nothing to name
        assert code["git_commit"] is None and code["git_dirty"] is None
        return
    assert code["git_commit"] == head.stdout.strip()
    changed = subprocess.run(["git", "diff", "HEAD", "--name-only", "--", "src", "envs", "experiments"], cwd=root,
                             capture_output=True, text=True, check=True).stdout.strip()
    assert code["git_dirty"] == bool(changed)


def test_resume_errors_are_one_line(tmp_path):
    with pytest.raises(RunError, match="not a run directory"):
        run("tiny", TINY, 1, tmp_path / "missing", resume=True, progress=False)
    out = tmp_path / "r"
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"experiment": "tiny", "seeds": 1, "lrs": [1e-3],
                                                 **TINY.to_dict()}))
    with pytest.raises(RunError, match="no checkpoint to resume"):
        run("tiny", TINY, 1, out, resume=True, progress=False)
    with pytest.raises(RunError, match="already holds a run of 'tiny'; continue it with: .* --resume, or start "
                                       "over with --overwrite"):
        run("other", TINY, 1, out, progress=False)


def test_corrupted_checkpoints_are_reported(tmp_path):
    out = tmp_path / "r"
    run("tiny", TINY.replace(frames=2 * 2 * 8 * 60), 1, out, progress=False)
    for f in (out / "checkpoints").rglob("*"):
        if f.is_file() and f.stat().st_size > 0 and f.name != "hyperjax_sha256.json":
            f.write_bytes(b"garbage")
    with pytest.raises(RunError, match="no intact checkpoint in .*checkpoint 2: .* truncated.*; 1 older one"):
        run("tiny", TINY, 1, out, resume=True, progress=False)


def test_checkpoint_of_another_state_layout_names_the_differing_leaves(tmp_path):
    ck = Checkpointer(tmp_path / "c")
    ck.save(1, {"params": {"w": jnp.ones(3)}, "buffer": {"size": jnp.int32(2)}})
    ck.close()
    ck = Checkpointer(tmp_path / "c")
    same = ck.restore({"params": {"w": jnp.zeros(3)}, "buffer": {"size": jnp.int32(0)}})
    assert np.array_equal(np.asarray(same["params"]["w"]), np.ones(3))
    with pytest.raises(LayoutError, match=r"2 leaves differ, e.g. buffer.length, buffer.size"):
        ck.restore({"params": {"w": jnp.zeros(3)}, "buffer": {"length": jnp.zeros(2, jnp.int32)}})
    ck.close()


@pytest.mark.slow
def test_ctrl_c_checkpoints_and_resumes(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "hyperjax.cli", "run", "grid_rl2", "--out", str(out), "--quiet",
           "--set", "frames=40000", "num_envs=8", "num_steps=60", "updates_per_chunk=2", "checkpoint_every=100",
           "gru_size=8", "num_minibatches=2"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=dict(os.environ, JAX_PLATFORMS="cpu"))
    deadline = time.time() + 240
    while time.time() < deadline and not (out / "metrics.csv").exists() or \
            len((out / "metrics.csv").read_text().splitlines()) < 3:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 130, err
    assert "SIGINT: stopped after chunk" in err and "--resume" in err
    rows = len((out / "metrics.csv").read_text().splitlines()) - 1
    ck = Checkpointer(out / "checkpoints")
    assert ck.latest_step() == rows  # the chunk in flight finished, was logged and checkpointed
    ck.close()
    r = subprocess.run([sys.executable, "-m", "hyperjax.cli", "run", "grid_rl2", "--out", str(out), "--quiet",
                        "--resume"], capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stderr
    frames, _, _ = read_metrics(out)
    per_chunk = 2 * 8 * 60  # updates_per_chunk x num_envs x num_steps
    assert list(frames) == [per_chunk * (i + 1) for i in range(len(frames))]  # no gap, no duplicate
    assert frames[-1] == (40000 // 480) // 2 * per_chunk


def test_checkpoints_every_k_chunks_but_not_within_min_seconds(tmp_path):
    every = run("tiny", TINY, 1, tmp_path / "every", progress=False)
    assert every["checkpoints_saved"] == TINY.num_chunks == 6
    spaced = run("tiny", TINY.replace(checkpoint_min_seconds=3600), 1, tmp_path / "spaced", progress=False)
    assert spaced["checkpoints_saved"] == 1  # only the final one
    ck = Checkpointer(tmp_path / "spaced" / "checkpoints")
    assert ck.latest_step() == TINY.num_chunks
    ck.close()


def test_resume_keeps_rows_of_a_metrics_file_without_per_lr_columns(tmp_path):
    """A sweep logged before the per-learning-rate loss columns existed still resumes: its rows are kept by
    column name, with NaN where the new columns have no value, and the train time is read from its column."""
    labels, groups = ["lr0.1_seed_0", "lr0.01_seed_0"], {"lr0.1": [0], "lr0.01": [1]}
    metrics = {**{k: np.array([0.1, 0.3]) for k in METRIC_KEYS}, "trials": np.array([1, 1])}
    old = MetricsLog(tmp_path, labels)  # the earlier layout: member means only
    for c in range(3):
        old.write(chunk=c, frames=100 * (c + 1), returns=np.array([1.0, 2.0]), metrics=metrics, sps=10.0,
                  train_seconds=c + 1.0)
    old.close()
    log = MetricsLog(tmp_path, labels, keep_chunks=2, groups=groups)
    assert log.last_train_seconds == 2.0
    log.write(chunk=2, frames=300, returns=np.array([1.0, 2.0]), metrics=metrics, sps=10.0, train_seconds=3.0)
    log.close()
    with open(tmp_path / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["chunk"] for r in rows] == ["0", "1", "2"]
    assert all(float(r["approx_kl"]) == pytest.approx(0.2) for r in rows)
    assert all(r["approx_kl_lr0.1"] == "nan" for r in rows[:2])
    assert float(rows[2]["approx_kl_lr0.1"]) == pytest.approx(0.1)
    assert float(rows[2]["approx_kl_lr0.01"]) == pytest.approx(0.3)


def test_finished_trial_return_ignores_trials_in_progress():
    """Only finished trials count, and a non-finite return of a trial still running does not reach the sum."""
    returns = jnp.array([[3.0, jnp.inf], [jnp.nan, 5.0], [2.0, -jnp.inf]])  # (steps, envs)
    dones = jnp.array([[True, False], [False, True], [False, False]])
    stats = finished_trial_stats(returns, dones)
    assert float(stats["trial_return_sum"]) == 8.0
    assert float(stats["trials"]) == 2.0
