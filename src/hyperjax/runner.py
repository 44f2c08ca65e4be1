"""The host loop: compile once, run chunks of updates, log, checkpoint, summarise.

All side effects of a run live here. A run is a batch of *members* — seeds, crossed with
learning rates when sweeping — trained by one jitted, vmapped call per chunk. Between chunks
the loop pulls a few scalars per member to the host, updates the progress bar, appends a row
to `metrics.csv` (and TensorBoard), and saves a checkpoint of the whole state every
`checkpoint_every` chunks (but not within `checkpoint_min_seconds` of the previous one, so that
saving stays a small share of training however short the chunks) and at the end. Ctrl-C
finishes the chunk in flight, saves, and exits; `--resume` continues from the latest checkpoint
with identical results. A member whose loss or parameters go non-finite is recorded as diverged
and the others go on; when none is left the run stops, keeping the last good checkpoint.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax import __version__
from hyperjax.config import Config, from_dict
from hyperjax.metrics_log import curve_points, mean_se
from hyperjax.train import METRIC_KEYS, make_train


class RunError(RuntimeError):
    """A run that cannot start or continue; the message is one line for the user."""


def code_version() -> dict:
    """Which code produced a run: hyperjax's version and, when it runs from a git checkout of the project, the
    commit and whether the code folders (src, envs, experiments) differed from it."""
    root = Path(__file__).resolve().parents[2]  # src/hyperjax/runner.py -> the checkout

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10,
                              check=True).stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")).resolve() != root:
            raise OSError("not this project's checkout")  # e.g. an installed copy inside another repository
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no", "--", "src", "envs", "experiments"))
    except (OSError, subprocess.SubprocessError):
        commit = dirty = None
    return {"version": __version__, "git_commit": commit, "git_dirty": dirty}


class RunInterrupted(RuntimeError):
    """Ctrl-C: the chunk in flight finished and was checkpointed."""


@dataclass(frozen=True)
class Members:
    """The vmapped axis of a run: every (initialisation scheme, learning rate, seed), in that order (scheme
    major). A seed draws the same key under every scheme and rate."""

    seeds: int
    lrs: tuple[float, ...]
    inits: tuple[str, ...] = ()  # () or one scheme: the config's own

    @property
    def schemes(self) -> tuple[str | None, ...]:
        return self.inits if len(self.inits) > 1 else (None,)

    @property
    def size(self) -> int:
        return self.seeds * len(self.lrs) * len(self.schemes)

    def cells(self) -> list[tuple[str | None, float, slice]]:
        """(scheme or None, learning rate, the slice of its seeds) for every scheme x rate."""
        n = self.seeds
        return [(init, lr, slice(i * n, (i + 1) * n))
                for i, (init, lr) in enumerate((a, b) for a in self.schemes for b in self.lrs)]

    @staticmethod
    def cell_name(init: str | None, lr: float | None) -> str:
        return "_".join(([init] if init else []) + ([f"lr{lr:g}"] if lr is not None else []))

    def _lr(self, lr: float) -> float | None:
        return lr if len(self.lrs) > 1 else None

    @property
    def labels(self) -> list[str]:
        return [f"{self.cell_name(init, self._lr(lr))}_seed_{s}".lstrip("_") for init, lr, _ in self.cells()
                for s in range(self.seeds)]

    def by_lr(self) -> list[tuple[float, slice]]:
        """(learning rate, the slice of its members) per rate, for a run of one scheme."""
        return [(lr, members) for _, lr, members in self.cells()]

    def lr_groups(self) -> dict[str, slice]:
        """{cell name: its members} for MetricsLog's per-cell columns; {} for one scheme at one rate."""
        cells = self.cells()
        return {self.cell_name(init, self._lr(lr)): m for init, lr, m in cells} if len(cells) > 1 else {}

    def keys_and_lrs(self, base_seed: int):
        """(keys, learning rates, scheme indices) per member, for `jax.vmap(trainer.init)`."""
        keys = jax.random.split(jax.random.PRNGKey(base_seed), self.seeds)  # shared across schemes and lrs
        cells = self.cells()
        keys = jnp.concatenate([keys] * len(cells))
        lrs = jnp.repeat(jnp.asarray([lr for _, lr, _ in cells], jnp.float32), self.seeds)
        schemes = jnp.repeat(jnp.arange(len(self.schemes), dtype=jnp.int32), self.seeds * len(self.lrs))
        return keys, lrs, schemes


def chunk_returns(metrics, total: str = "trial_return_sum", count: str = "trials") -> np.ndarray:
    """Mean trial return per member over the chunk (nan where no trial finished); with
    `total="eval_return_sum", count="evals"` the mean evaluation return (nan where none ran)."""
    s, n = np.asarray(metrics[total]), np.asarray(metrics[count])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def final_metric(frames: np.ndarray, returns: np.ndarray, fraction: float = 0.01) -> np.ndarray:
    """The paper's metric per member: mean return over the last `fraction` of training.

    `frames (C,)` at the end of each logged chunk, `returns (C, S)` (NaN: no trial finished in that chunk).
    The window always holds each member's last chunk with a finished trial: when trials are longer than the
    window (400-step MuJoCo trials, 100-step chunks, every env in step: 3 chunks in 4 finish none), the last 1%
    can be all NaN. NaN only for a member that never finished a trial."""
    returns = np.asarray(returns, dtype=float)
    finite = np.isfinite(returns)
    last = len(frames) - 1 - np.argmax(finite[::-1], axis=0)  # per member: last chunk with a value
    use = (frames > frames[-1] * (1 - fraction))[:, None] | (np.arange(len(frames))[:, None] == last[None])
    use &= finite
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(use, returns, 0.0).sum(axis=0) / use.sum(axis=0)


def read_diverged(out: Path, before_chunk: int) -> dict[str, int]:
    """{member label: chunk in which it went non-finite} of a run, for the chunks before `before_chunk`."""
    path = Path(out) / "diverged.json"
    if not before_chunk or not path.exists():
        return {}
    return {k: int(c) for k, c in json.loads(path.read_text()).items() if int(c) < before_chunk}


def write_diverged(out: Path, diverged: dict[str, int]) -> None:
    (Path(out) / "diverged.json").write_text(json.dumps(diverged, indent=2))


def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d.platform)}"


def read_config(out: Path) -> dict:
    path = Path(out) / "config.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RunError(f"{out} is not a run directory (no config.json)") from None
    except (json.JSONDecodeError, OSError) as e:
        raise RunError(f"{path} is unreadable: {e}") from None


def read_metrics(out: Path, prefix: str = "return_") -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(frames (C,), returns (C, members), member labels) from a run's metrics.csv: the training returns, or
    with `prefix="eval_return_"` the evaluation returns (an empty (C, 0) where the run has none)."""
    with open(Path(out) / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise RunError(f"{out}/metrics.csv has no rows")
    cols = [k for k in rows[0] if k.startswith(prefix) and k not in (f"{prefix}mean", f"{prefix}se")]
    frames = np.asarray([int(r["frames"]) for r in rows])
    returns = np.asarray([[float(r[c]) for c in cols] for r in rows]).reshape(len(rows), len(cols))
    return frames, returns, [c[len(prefix):] for c in cols]


def prepare_out_dir(out: Path, experiment: str) -> None:
    """Refuse a directory that holds another experiment (or isn't a run); clear an old run of this one."""
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} is a file, not a directory")
    if (out / "config.json").exists():
        previous = read_config(out).get("experiment")
        if previous != experiment:
            raise RunError(f"{out} holds a run of experiment {previous!r}, not {experiment!r}; choose another --out")
    elif out.exists() and any(out.iterdir()):
        raise RunError(f"{out} is not empty and holds no run; choose another --out")
    for name in ("metrics.csv", "summary.json", "diverged.json", "curve.png", "checkpoints", "tensorboard"):
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
    out.mkdir(parents=True, exist_ok=True)


def plot_curve(out: Path, experiment: str, frames: np.ndarray, returns: np.ndarray, members: Members,
               ylabel: str = "trial return") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for init, lr, cell in members.cells():
        r = returns[:, cell]
        x, mean, se = curve_points(frames, r)
        name = Members.cell_name(init, lr if len(members.lrs) > 1 else None).replace("_lr", " lr ")
        label = name or f"mean of {members.seeds} seed(s)"
        (line,) = ax.plot(x, mean, label=label)
        if members.seeds > 1:
            ax.fill_between(x, mean - se, mean + se, alpha=0.25, color=line.get_color())
    ax.set_xlabel("frames (env steps per seed)")
    ax.set_ylabel(ylabel)
    ax.set_title(experiment + ("  (band: ± s.e., 68% CI)" if members.seeds > 1 else ""))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "curve.png", dpi=120)
    plt.close(fig)


def cell_summaries(members: Members, per_member: np.ndarray, train_per_member: np.ndarray) -> dict:
    """Mean and s.e. over seeds per (scheme, learning rate) cell; the run's `return_mean` / `return_se` (and
    `train_return_*`) are its best learning rate's, per scheme in `per_init` where the run has several."""
    cells = {}
    for init, lr, seeds in members.cells():
        (m, se), (tm, tse) = mean_se(per_member[seeds]), mean_se(train_per_member[seeds])
        cells[(init, lr)] = {"return_mean": m, "return_se": se, "train_return_mean": tm, "train_return_se": tse}
    score = lambda cell: np.nan_to_num(cells[cell]["return_mean"], nan=-np.inf)

    def best(init):
        cell = max(((i, lr) for i, lr in cells if i == init), key=score)
        return dict(cells[cell], best_lr=cell[1])

    first = members.schemes[0]
    out = {**best(first), "per_lr": {f"{lr:g}": cells[(first, lr)] for lr in members.lrs}}
    if len(members.schemes) > 1:
        out["per_init"] = {init: best(init) for init in members.schemes}
    return out


def _all_finite(tree) -> jax.Array:
    """Per member: are all parameters finite? (leading axis = members)."""
    leaves = [jnp.all(jnp.isfinite(x).reshape(x.shape[0], -1), axis=1) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves), axis=0)


class _StopOnSigint:
    """First Ctrl-C asks the loop to stop after the chunk in flight; a second one kills."""

    def __init__(self):
        self.requested = False

    def __enter__(self):
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            signal.signal(signal.SIGINT, self._previous)
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self._previous)
        return False


def run(experiment: str, config: Config, seeds: int, out: Path, *, lrs: list[float] | None = None,
        resume: bool = False, progress: bool = True, devices: int | None = None,
        inits: list[str] | None = None) -> dict:
    """Train `seeds` seeds (x `lrs`) of `config`, vmapped, into the run directory `out`, on the first
    `devices` local devices (None: all; see parallel.py for how the state is split)."""
    from tqdm import tqdm

    from hyperjax import parallel
    from hyperjax.checkpoint import Checkpointer, LayoutError
    from hyperjax.metrics_log import MetricsLog

    out = Path(out)
    device_list = parallel.pick_devices(devices)
    if resume:
        saved = read_config(out)
        if saved.get("experiment") != experiment:
            raise RunError(f"{out} holds a run of experiment {saved.get('experiment')!r}, not {experiment!r}")
        config, seeds, lrs = from_dict(saved).validate(), int(saved["seeds"]), saved["lrs"]
        inits = saved.get("inits") or []
    else:
        lrs = [config.lr] if not lrs else list(lrs)
        inits = list(inits or [])
        trainer = make_train(config, tuple(inits))  # every check before anything is written
        prepare_out_dir(out, experiment)
        (out / "config.json").write_text(json.dumps(
            {"experiment": experiment, "seeds": seeds, "lrs": lrs, "inits": inits, **config.to_dict()}, indent=2,
            sort_keys=True))
    members = Members(seeds, tuple(float(x) for x in lrs), tuple(inits))

    wall_start = time.perf_counter()
    code = code_version()  # the code this process imported, before anything can change the checkout
    trainer = make_train(config, tuple(inits))
    state = jax.jit(jax.vmap(trainer.init))(*members.keys_and_lrs(config.seed))
    ckpt = Checkpointer(out / "checkpoints")
    start_chunk, train_seconds = 0, 0.0
    if resume:
        start_chunk = ckpt.latest_step() or 0
        if start_chunk == 0:
            ckpt.close()
            raise RunError(f"no checkpoint to resume in {out / 'checkpoints'}")
        try:
            state = ckpt.restore(state, start_chunk)
        except LayoutError as e:
            ckpt.close()
            raise RunError(f"{e}; it cannot be resumed by this version") from None
        except Exception as e:  # orbax raises many kinds on damaged files
            ckpt.close()
            raise RunError(f"checkpoint {start_chunk} in {out / 'checkpoints'} cannot be restored "
                           f"({type(e).__name__}); it may be corrupted") from None

    t0 = time.perf_counter()
    state, chunk_fn = parallel.sharded_chunk(trainer, state, device_list, members.size)
    compile_seconds = time.perf_counter() - t0
    finite_fn = jax.jit(lambda s: _all_finite(s.params))

    log = MetricsLog(out, members.labels, keep_chunks=start_chunk, groups=members.lr_groups(),
                     evaluation=bool(config.eval_every))
    diverged = read_diverged(out, before_chunk=start_chunk)  # label -> chunk in which it went non-finite
    if diverged:  # a resume drops what the chunks it replays will record again
        write_diverged(out, diverged)
    if resume:
        train_seconds = log.last_train_seconds
    frames_per_chunk = config.chunk_updates * config.steps_per_update
    bar = tqdm(total=config.total_frames, initial=start_chunk * frames_per_chunk, unit="frames",
               disable=not progress, dynamic_ncols=True, desc=experiment, unit_scale=True)
    chunk, host_seconds = start_chunk, 0.0  # host_seconds: logging + checkpointing between chunks
    shown, stopped = float("nan"), None
    last_save, saves = time.perf_counter(), 0
    try:
        with _StopOnSigint() as stop:
            while chunk < config.num_chunks:
                t = time.perf_counter()
                state, metrics = chunk_fn(state, chunk)
                metrics, finite = jax.device_get((metrics, finite_fn(state)))
                dt = time.perf_counter() - t
                losses_finite = np.all([np.isfinite(np.asarray(metrics[k])) for k in METRIC_KEYS], axis=0)
                new = [members.labels[i] for i in np.where(~(losses_finite & finite))[0]
                       if members.labels[i] not in diverged]
                if new and len(diverged) + len(new) == members.size:  # nothing left to train: stop, summarise
                    last = ckpt.latest_step()
                    kept = (f"last good checkpoint: chunk {last} in {out / 'checkpoints'}" if last is not None
                            else "no checkpoint was written before it")
                    stopped = (f"non-finite loss or parameters in chunk {chunk} ({', '.join(new)}): every member has "
                               f"diverged; stopped; {kept}")
                elif new:  # the others go on: vmapped members never mix
                    bar.write(f"{', '.join(new)} diverged in chunk {chunk} (non-finite loss or parameters): NaN "
                              f"returns from here on; the other members go on")
                if new:
                    diverged.update(dict.fromkeys(new, chunk))
                    write_diverged(out, diverged)
                train_seconds += dt
                t_host = time.perf_counter()
                chunk += 1
                gone = [members.labels.index(label) for label in diverged]
                returns = chunk_returns(metrics)
                eval_returns = chunk_returns(metrics, "eval_return_sum", "evals") if config.eval_every else None
                for r in (returns, eval_returns):
                    if r is not None:
                        r[gone] = np.nan
                sps = frames_per_chunk * members.size / dt
                mean = log.write(chunk=chunk - 1, frames=chunk * frames_per_chunk, returns=returns,
                                 metrics=metrics, sps=sps, train_seconds=train_seconds, eval_returns=eval_returns)
                shown = mean if math.isfinite(mean) else shown  # the latest chunk with a return
                bar.update(frames_per_chunk)
                bar.set_postfix(ret=f"{shown:.2f}", sps=f"{sps:,.0f}")
                if stopped:
                    break
                due = chunk % config.checkpoint_every == 0 and t_host - last_save >= config.checkpoint_min_seconds
                if due or chunk == config.num_chunks or stop.requested:
                    ckpt.save(chunk, state)
                    last_save, saves = time.perf_counter(), saves + 1
                host_seconds += time.perf_counter() - t_host
                if stop.requested and chunk < config.num_chunks:
                    raise RunInterrupted(f"interrupted after chunk {chunk} of {config.num_chunks}; checkpoint "
                                         f"saved; continue with: hyperjax run {experiment} --out {out} --resume")
    finally:
        bar.close()
        log.close()
        ckpt.close()

    frames, returns, _ = read_metrics(out)
    _, eval_returns, _ = read_metrics(out, prefix="eval_return_")
    gone = [members.labels.index(label) for label in diverged]
    train_per_member = final_metric(frames, returns)
    train_per_member[gone] = np.nan
    evaluated = eval_returns.shape[1] == members.size and np.isfinite(eval_returns).any()
    per_member = final_metric(frames, eval_returns) if evaluated else train_per_member
    per_member[gone] = np.nan
    summary = {
        "experiment": experiment,
        "frames": int(frames[-1]),
        "seeds": seeds,
        "lrs": list(members.lrs),
        "inits": list(members.inits),
        **cell_summaries(members, per_member, train_per_member),
        "return_per_member": dict(zip(members.labels, (float(x) for x in per_member), strict=True)),
        "train_return_per_member": dict(zip(members.labels, (float(x) for x in train_per_member), strict=True)),
        "diverged": diverged,
        "metric": ("mean return of the evaluation trials (the policy's mode on fresh tasks)" if evaluated else
                   "mean training trial return (no evaluation ran)") +
                  " over the last 1% of training, at least the last value; mean and s.e. over the seeds that did "
                  "not diverge; train_return_*: the mean sampled training trial return over the same window",
        "env_steps_per_second": int(frames[-1]) * members.size / train_seconds,
        "compile_seconds": compile_seconds,
        "train_seconds": train_seconds,
        "host_seconds": host_seconds,
        "checkpoints_saved": saves,
        "wall_seconds": time.perf_counter() - wall_start,
        "resumed_from_chunk": start_chunk if resume else None,
        "code": code,
        "jax_version": jax.__version__,
        "device": device_name(),
        "devices": len(device_list),
        "cpu_count": os.cpu_count(),
    }
    if stopped:
        summary["stopped"] = stopped
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if evaluated:
        plot_curve(out, experiment, frames, eval_returns, members, ylabel="evaluation trial return")
    else:
        plot_curve(out, experiment, frames, returns, members)
    if stopped:
        raise RunError(stopped)
    return summary
