"""The evaluation metric end to end: metrics.csv's evaluation columns, summary.json's evaluation and training
figures, per-scheme summaries of a multi-scheme run, and `hyperjax report` on them."""

import json

import numpy as np
import pytest

from hyperjax.config import Config
from hyperjax.report import load_runs, table1
from hyperjax.runner import final_metric, read_metrics, run

TINY = Config(env="grid_world", encoder="varibad", architecture="hypernetwork", init="bias", base_size="XS",
              gru_size=16, latent_dim=3, num_envs=8, num_steps=30, num_minibatches=2, frames=8 * 30 * 6,
              updates_per_chunk=2, vae_buffer_trials=16, vae_batch_trials=4, eval_every=1, eval_tasks=4,
              checkpoint_min_seconds=0)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "grid_bias"
    summary = run("grid_bias", TINY, 2, out, progress=False, inits=["hfi", "bias"])
    return out, summary


def test_evaluation_returns_are_logged_per_member_and_are_the_summarys_metric(finished):
    out, summary = finished
    frames, evals, labels = read_metrics(out, prefix="eval_return_")
    assert labels == ["hfi_seed_0", "hfi_seed_1", "bias_seed_0", "bias_seed_1"]
    assert evals.shape == (3, 4) and np.isfinite(evals).all()  # every chunk evaluated (eval_every=1)
    _, train, _ = read_metrics(out)
    np.testing.assert_allclose(list(summary["return_per_member"].values()), final_metric(frames, evals), rtol=1e-5)
    np.testing.assert_allclose(list(summary["train_return_per_member"].values()), final_metric(frames, train),
                               rtol=1e-5)
    assert summary["metric"].startswith("mean return of the evaluation trials")
    assert json.loads((out / "summary.json").read_text())["inits"] == ["hfi", "bias"]


def test_a_multi_scheme_run_is_summarised_and_reported_per_scheme(finished):
    out, summary = finished
    per_member = np.asarray(list(summary["return_per_member"].values()))
    assert summary["per_init"]["hfi"]["return_mean"] == pytest.approx(per_member[:2].mean())
    assert summary["per_init"]["bias"]["return_mean"] == pytest.approx(per_member[2:].mean())
    runs = load_runs(out.parent)
    assert sorted(r.method for r in runs) == ["bias", "hfi"]
    by_method = {r.method: r for r in runs}
    np.testing.assert_allclose(by_method["bias"].per_seed, per_member[2:])
    md, methods, envs, _ = table1(runs)
    assert envs == ["grid"] and set(methods) == {"hfi", "bias"}
    assert "evaluation trial return" in md
