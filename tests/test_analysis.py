"""hyperjax.analysis: loading a run, rollouts with the generated parameters, the comparison helpers,
clear errors, and the analysis notebook executed end to end on a tiny run (the CI notebook check)."""

import json
import os
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hyperjax import analysis as A
from hyperjax import experiments
from hyperjax.checkpoint import Checkpointer
from hyperjax.networks.base import base_apply
from hyperjax.runner import run

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "analysis.ipynb"
# grid_bias (VariBAD + hypernetwork, Bias-HyperInit), shrunk to train in seconds: 3 chunks of one update
TINY = experiments.get("grid_bias").replace(frames=3 * 8 * 60, num_envs=8, num_steps=60, updates_per_chunk=1,
                                            checkpoint_every=1, gru_size=16, vae_buffer_trials=32,
                                            vae_batch_trials=4)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis") / "grid_bias"
    run("grid_bias", TINY, 1, out, progress=False)
    return out


@pytest.fixture(scope="module")
def loaded(tiny_run):
    return A.load_run(tiny_run)


def base_tree(lead, widths=(6, 5, 3), seed=0):
    rng = np.random.default_rng(seed)
    dims = list(widths)
    names = ["hidden_0", "hidden_1", "head"][:len(dims) - 1]
    return {n: {"kernel": jnp.asarray(rng.normal(size=(*lead, dims[i], dims[i + 1])), jnp.float32),
                "bias": jnp.asarray(rng.normal(size=(*lead, dims[i + 1])), jnp.float32)}
            for i, n in enumerate(names)}


# --- helpers ---------------------------------------------------------------------------------


def test_flatten_and_flatten_layers_shapes_and_order():
    tree = base_tree((4, 7), widths=(6, 5, 4, 3))
    assert A.flatten(tree, lead=2).shape == (4, 7, 6 * 5 + 5 + 5 * 4 + 4 + 4 * 3 + 3)
    layers = A.flatten_layers(tree, lead=2)
    assert list(layers) == ["hidden_0", "hidden_1", "head"]  # network order, not alphabetical
    assert {k: v.shape for k, v in layers.items()} == {"hidden_0": (4, 7, 35), "hidden_1": (4, 7, 24),
                                                       "head": (4, 7, 15)}
    np.testing.assert_array_equal(A.flatten(tree["head"], lead=2)[1, 2],
                                  np.concatenate([tree["head"]["bias"][1, 2], tree["head"]["kernel"][1, 2].ravel()]))
    with pytest.raises(ValueError, match="leading axes"):
        A.flatten({"a": jnp.zeros((2, 3)), "b": jnp.zeros((3, 3))}, lead=1)


def test_similarity_and_distance_helpers():
    x = np.array([[1.0, 0.0], [0.0, 2.0], [-3.0, 0.0]], np.float32)
    cos = A.cosine_matrix(x)
    np.testing.assert_allclose(cos, [[1, 0, -1], [0, 1, 0], [-1, 0, 1]], atol=1e-6)
    dist = A.distance_matrix(x)
    np.testing.assert_allclose(dist, [[0, np.sqrt(5), 4], [np.sqrt(5), 0, np.sqrt(13)], [4, np.sqrt(13), 0]],
                               rtol=1e-6)
    assert A.cosine_matrix(x, x[:2]).shape == (3, 2)
    assert A.mean_off_diagonal(cos) == pytest.approx(-1 / 3)
    a, b = base_tree((5, 2)), base_tree((5, 2), seed=1)
    per_layer = A.layer_distance(a, A.last_step(a), lead=2)
    assert {k: v.shape for k, v in per_layer.items()} == {"hidden_0": (5, 2), "hidden_1": (5, 2)}
    np.testing.assert_allclose(per_layer["hidden_1"][-1], 0.0)
    np.testing.assert_allclose(A.layer_cosine(a, a, lead=2)["hidden_0"], 1.0, rtol=1e-5)
    assert A.layer_cosine(a, b, lead=2)["hidden_0"].shape == (5, 2)


def test_pca_finds_the_main_direction_and_projects():
    rng = np.random.default_rng(0)
    direction = np.array([3.0, 4.0, 0.0]) / 5
    x = rng.normal(size=(50, 4, 1)) * 10 * direction + rng.normal(size=(50, 4, 3)) * 0.01 + 7.0
    p = A.pca(x, k=2)
    assert p.scores.shape == (50, 4, 2) and p.components.shape == (2, 3) and p.explained.shape == (2,)
    np.testing.assert_allclose(p.components[0], direction, atol=1e-3)  # sign fixed: largest loading positive
    assert p.explained[0] > 0.999
    np.testing.assert_allclose(p.project(x), p.scores, atol=1e-9)


def test_bias_hyperinit_generates_identical_parameters_for_every_task():
    config = experiments.get("grid_bias")
    e, tree = A.init_generated(config, jax.random.PRNGKey(0), n=6)
    assert e.shape == (6, config.latent_embedding_dim)
    assert float(A.distance_matrix(e).max()) > 0.1  # the embeddings differ ...
    flat = A.flatten(tree)
    assert flat.shape[0] == 6
    np.testing.assert_allclose(A.cosine_matrix(flat), 1.0, rtol=1e-6)  # ... the generated networks do not
    np.testing.assert_allclose(A.distance_matrix(flat), 0.0, atol=1e-6)
    _, naive = A.init_generated(config.replace(init="kaiming"), jax.random.PRNGKey(0), n=6)
    assert A.mean_off_diagonal(A.cosine_matrix(A.flatten(naive))) < 0.5


def test_init_comparison_rows():
    config = experiments.get("grid_bias")
    rows = A.init_comparison(config, schemes=["bias", "hfi"], n=4)
    assert [(r["scheme"], r["layer"]) for r in rows] == [(s, layer) for s in ("bias", "hfi")
                                                         for layer in ("hidden_0", "hidden_1", "head")]
    bias = {r["layer"]: r for r in rows if r["scheme"] == "bias"}
    assert bias["hidden_0"]["gain"] == pytest.approx(config.hidden_gain, rel=0.05)  # normc's own gain, 5/3
    assert bias["hidden_0"]["cosine"] == pytest.approx(1.0, abs=1e-5)


# --- a run directory -------------------------------------------------------------------------


def checkpoint_steps(run_dir):
    return sorted(int(p.name) for p in (run_dir / "checkpoints").iterdir() if p.name.isdigit())


def test_load_run_restores_the_latest_checkpoint(tiny_run, loaded):
    assert loaded.experiment == "grid_bias" and loaded.step == 3 and loaded.labels == ["seed_0"]
    assert loaded.config == TINY
    ck = Checkpointer(tiny_run / "checkpoints")
    direct = ck.restore(loaded.state)
    ck.close()
    for x, y in zip(jax.tree.leaves(loaded.state), jax.tree.leaves(direct), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert int(loaded.member(0).update) == 3
    first = checkpoint_steps(tiny_run)[0]  # the run saves at the end, and earlier unless saves are throttled
    earlier = A.load_run(tiny_run, step=first)
    assert earlier.step == first and int(earlier.member(0).update) == first  # one update per chunk


def test_rollout_records_every_step_and_the_parameters_reproduce_the_policy(loaded):
    tasks = A.task_set(loaded)
    roll = A.rollout(loaded, tasks, params="full")
    T, B = 60, 21
    assert A.task_labels(tasks)[:2] == ["(0, 2)", "(0, 3)"]
    assert roll.obs.shape == (T, B, 3) and roll.action.shape == (T, B) and roll.reward.shape == (T, B)
    assert roll.latent.shape == (T, B, 2 * TINY.latent_dim) and roll.embedding.shape == (T, B, 10)
    assert roll.in_trial.all() and roll.episode_done.sum(axis=0).tolist() == [4] * B
    np.testing.assert_allclose(roll.trial_return, roll.reward.sum(axis=0), rtol=1e-6)
    assert roll.params["hidden_0"]["kernel"].shape == (T, B, 64, 64)
    assert roll.params["head"]["bias"].shape == (T, B, 5)
    # every task starts from the same prior, so step 0 generates the same network for all of them
    np.testing.assert_allclose(A.cosine_matrix(A.flatten(A.generated(loaded, roll.embedding[0]))), 1.0, rtol=1e-5)

    # the generated network on the state embedding gives the logits the policy acts with
    trainer, state = loaded.trainer, loaded.member(0)
    t = 20
    obs = trainer.normalise_obs(state.obs_stats, jnp.asarray(roll.obs[t]))
    logits, _ = trainer.act(state, state.params, obs, jnp.asarray(roll.latent[t]))
    encoder = state.params["params"]["policy"]["state_encoder"]
    state_emb = jnp.tanh(obs @ encoder["kernel"] + encoder["bias"])
    params_t = jax.tree.map(lambda x: jnp.asarray(x[t]), roll.params)
    np.testing.assert_allclose(jax.vmap(base_apply)(params_t, state_emb), logits, rtol=1e-4, atol=1e-5)

    summary = A.rollout(loaded, tasks, params="summary").summary
    full = A.layer_distance(roll.params, A.last_step(roll.params), lead=2)
    for layer in ("hidden_0", "hidden_1", "head"):
        assert summary["distance_to_last"][layer].shape == (T, B)
        np.testing.assert_allclose(summary["distance_to_last"][layer], full[layer], rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(summary["distance_to_last"][layer][-1], 0.0, atol=1e-6)
        np.testing.assert_allclose(summary["cosine_to_last"][layer][-1], 1.0, rtol=1e-5)
    assert A.rollout(loaded, tasks, params="none").params is None


def test_learning_curve(tiny_run):
    frames, returns, labels = A.learning_curve(tiny_run)
    assert frames.tolist() == [480, 960, 1440] and returns.shape == (3, 1) and labels == ["seed_0"]


# --- clear errors ----------------------------------------------------------------------------


def copy_run(src, dst, edit=None):
    shutil.copytree(src, dst)
    if edit:
        config = json.loads((dst / "config.json").read_text())
        (dst / "config.json").write_text(json.dumps({**config, **edit}))
    return dst


def one_line_error(path, match, **kw):
    with pytest.raises(A.AnalysisError, match=match) as info:
        A.load_run(path, **kw)
    assert "\n" not in str(info.value)


def test_missing_or_incompatible_run_directories_fail_with_one_line(tiny_run, tmp_path):
    one_line_error(tmp_path / "nowhere", r"nowhere is not a run directory \(it does not exist\)")
    (tmp_path / "file").write_text("x")
    one_line_error(tmp_path / "file", "is a file, not a directory")
    (tmp_path / "empty").mkdir()
    one_line_error(tmp_path / "empty", r"is not a run directory \(no config.json\)")
    no_ckpt = tmp_path / "no_ckpt"
    no_ckpt.mkdir()
    shutil.copy(tiny_run / "config.json", no_ckpt / "config.json")
    one_line_error(no_ckpt, "no checkpoint to resume in .*no_ckpt/checkpoints")
    one_line_error(copy_run(tiny_run, tmp_path / "bad_value", {"base_size": "XXXL"}),
                   "config.json is not a run config .*base_size")
    one_line_error(copy_run(tiny_run, tmp_path / "other_shape", {"gru_size": 24}),
                   "checkpoint 3 in .* does not match .*config.json .*shape mismatch")
    available = ", ".join(map(str, checkpoint_steps(tiny_run)))
    one_line_error(tiny_run, f"no checkpoint at step 7 .*available: {available}$", step=7)


def test_bad_requests_fail_with_one_line(loaded):
    with pytest.raises(A.AnalysisError, match="member 1 out of range"):
        loaded.member(1)
    with pytest.raises(A.AnalysisError, match="unknown params='all'"):
        A.rollout(loaded, params="all")
    with pytest.raises(A.AnalysisError, match="unknown net 'value'"):
        A.generated(loaded, jnp.zeros((2, 10)), net="value")
    with pytest.raises(A.AnalysisError, match="standard architecture"):
        A.init_generated(experiments.get("grid_rl2"), jax.random.PRNGKey(0))
    with pytest.raises(A.AnalysisError, match="has no metrics.csv"):
        A.learning_curve(loaded.path / "checkpoints")


# --- the notebook ----------------------------------------------------------------------------


@pytest.mark.slow
def test_notebook_executes_end_to_end_on_a_tiny_run(tiny_run, monkeypatch):
    """`make notebook-check`: run notebooks/analysis.ipynb headless against the tiny run, in memory."""
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("HYPERJAX_RUN", str(tiny_run))
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 6  # every figure was drawn
    text = "".join(o.get("text", "") for o in outputs)
    assert str(tiny_run) in text  # it analysed the run it was pointed at


def test_committed_notebook_shows_its_outputs_and_stays_small():
    import nbformat

    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.outputs for c in code if "plt." in c.source), "commit the notebook executed (plots on GitHub)"
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]
    assert os.path.getsize(NOTEBOOK) < 1.5 * 2**20
    assert 'os.environ.get("HYPERJAX_RUN"' in code[0].source  # the run directory is set in the first cell
