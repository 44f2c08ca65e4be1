"""The host loop: compile once, run chunks of updates, log, checkpoint, summarise.

All side effects of a run live here. Inside a chunk everything is one jitted, vmapped call
over seeds; between chunks the loop pulls a few scalars per seed to the host, updates the
progress bar, appends a row to `metrics.csv` (and TensorBoard), and saves checkpoints.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import time
from pathlib import Path

import jax
import numpy as np

from hyperjax.config import Config
from hyperjax.train import METRIC_KEYS, make_train


class RunError(RuntimeError):
    """A run that cannot start or continue; the message is one line for the user."""


def chunk_returns(metrics) -> np.ndarray:
    """Mean trial return per seed over the chunk (nan where no trial finished)."""
    s, n = np.asarray(metrics["trial_return_sum"]), np.asarray(metrics["trials"])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def final_metric(frames: np.ndarray, returns: np.ndarray, fraction: float = 0.01) -> np.ndarray:
    """The paper's metric per seed: mean return over the last `fraction` of training.

    `frames (C,)` at the end of each logged chunk, `returns (C, S)`. Uses at least the last chunk."""
    start = frames[-1] * (1 - fraction)
    rows = frames > start
    rows[-1] = True
    return np.nanmean(returns[rows], axis=0)


def mean_se(x: np.ndarray) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    se = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else 0.0
    return float(np.mean(x)), se


def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d.platform)}"


def prepare_out_dir(out: Path, experiment: str) -> None:
    """Refuse a directory that holds another experiment; clear an old run of the same one."""
    cfg_file = out / "config.json"
    if cfg_file.exists():
        try:
            previous = json.loads(cfg_file.read_text()).get("experiment")
        except (json.JSONDecodeError, OSError):
            previous = None
        if previous != experiment:
            raise RunError(f"{out} holds a run of experiment {previous!r}, not {experiment!r}; choose another --out")
    for name in ("metrics.csv", "summary.json", "curve.png", "checkpoints", "tensorboard"):
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
    out.mkdir(parents=True, exist_ok=True)


def plot_curve(out: Path, experiment: str, frames: np.ndarray, returns: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    mean = np.nanmean(returns, axis=1)
    if returns.shape[1] > 1:
        se = np.nanstd(returns, axis=1, ddof=1) / np.sqrt(returns.shape[1])
        ax.fill_between(frames, mean - se, mean + se, alpha=0.3, label="68% CI (± s.e.)")
    ax.plot(frames, mean, label=f"mean of {returns.shape[1]} seed(s)")
    ax.set_xlabel("frames (env steps per seed)")
    ax.set_ylabel("trial return")
    ax.set_title(experiment)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "curve.png", dpi=120)
    plt.close(fig)


def run(experiment: str, config: Config, seeds: int, out: Path, progress: bool = True) -> dict:
    """Train `seeds` seeds of `config` (vmapped) and write the run directory `out`."""
    from tqdm import tqdm

    out = Path(out)
    prepare_out_dir(out, experiment)
    (out / "config.json").write_text(json.dumps({"experiment": experiment, "seeds": seeds, **config.to_dict()},
                                                indent=2, sort_keys=True))
    wall_start = time.perf_counter()
    trainer = make_train(config)
    keys = jax.random.split(jax.random.PRNGKey(config.seed), seeds)
    state = jax.jit(jax.vmap(trainer.init))(keys)

    t0 = time.perf_counter()
    chunk_fn = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0).lower(state).compile()
    compile_seconds = time.perf_counter() - t0

    from hyperjax.checkpoint import Checkpointer
    from hyperjax.metrics_log import MetricsLog

    ckpt = Checkpointer(out / "checkpoints")
    log = MetricsLog(out, seeds)
    frames_per_chunk = config.chunk_updates * config.steps_per_update
    frames_done, train_seconds = 0, 0.0
    all_frames, all_returns = [], []
    bar = tqdm(total=config.total_frames, unit="frames", disable=not progress, dynamic_ncols=True,
               desc=experiment, unit_scale=True)
    try:
        for chunk in range(config.num_chunks):
            t = time.perf_counter()
            state, metrics = chunk_fn(state)
            metrics = jax.device_get(metrics)
            dt = time.perf_counter() - t
            train_seconds += dt
            frames_done += frames_per_chunk
            returns = chunk_returns(metrics)
            if not np.all(np.isfinite([np.asarray(metrics[k]) for k in METRIC_KEYS])):
                bad = [int(s) for s in np.where(~np.isfinite(np.asarray(metrics["value_loss"])))[0]]
                raise RunError(f"non-finite loss in chunk {chunk} (seeds {bad or 'all'}); "
                               f"last good checkpoint kept in {out / 'checkpoints'}")
            sps = frames_per_chunk * seeds / dt
            log.write(chunk=chunk, frames=frames_done, returns=returns, metrics=metrics, sps=sps,
                      wall=time.perf_counter() - wall_start)
            all_frames.append(frames_done)
            all_returns.append(returns)
            bar.update(frames_per_chunk)
            bar.set_postfix(ret=f"{np.nanmean(returns):.2f}", sps=f"{sps:,.0f}")
            if (chunk + 1) % config.checkpoint_every == 0 or chunk + 1 == config.num_chunks:
                ckpt.save(chunk + 1, state)
    finally:
        bar.close()
        log.close()
        ckpt.close()

    frames_arr, returns_arr = np.asarray(all_frames), np.stack(all_returns)
    per_seed = final_metric(frames_arr, returns_arr)
    ret_mean, ret_se = mean_se(per_seed)
    summary = {
        "experiment": experiment,
        "frames": int(frames_done),
        "seeds": seeds,
        "return_mean": ret_mean,
        "return_se": ret_se,
        "return_per_seed": [float(x) for x in per_seed],
        "metric": "mean trial return over the last 1% of training; mean and s.e. over seeds",
        "env_steps_per_second": frames_done * seeds / train_seconds,
        "compile_seconds": compile_seconds,
        "train_seconds": train_seconds,
        "wall_seconds": time.perf_counter() - wall_start,
        "jax_version": jax.__version__,
        "device": device_name(),
        "cpu_count": os.cpu_count(),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_curve(out, experiment, frames_arr, returns_arr)
    return summary


def read_metrics(out: Path) -> tuple[np.ndarray, np.ndarray]:
    """(frames (C,), returns (C, S)) from a run's metrics.csv."""
    with open(Path(out) / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    seed_cols = sorted((k for k in rows[0] if k.startswith("return_seed_")), key=lambda k: int(k.rsplit("_", 1)[1]))
    frames = np.asarray([int(r["frames"]) for r in rows])
    returns = np.asarray([[float(r[c]) for c in seed_cols] for r in rows])
    return frames, returns


__all__ = ["RunError", "run", "read_metrics", "final_metric", "mean_se", "chunk_returns"]
