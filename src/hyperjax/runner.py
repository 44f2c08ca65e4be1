"""The host loop: compile once, run chunks of updates, log, checkpoint, summarise.

A run is a batch of *members* — seeds, crossed with learning rates when sweeping — trained by one jitted,
vmapped call per chunk. `run` validates everything (config, trainer, a memory estimate), takes the run
directory's lock, restores or checks the directory (rundir.py), compiles, and only then writes. Between chunks
it pulls a few scalars per member to the host, calls `progress_fn`, appends a row to `metrics.csv` (and
TensorBoard), and saves a verified checkpoint every `checkpoint_every` chunks (but not within
`checkpoint_min_seconds` of the previous one, so that saving stays a small share of training however short
the chunks), at the end, and at a stop, keeping the newest 3 (fewer where its disk has room for fewer; a run
refuses to start where 2 do not fit). SIGINT or SIGTERM finishes the chunk in flight, saves, and raises
`RunInterrupted`; `--resume` continues from the newest intact checkpoint with identical results. A member
whose loss or parameters go non-finite is recorded as diverged and the others go on; when none is left the
run stops with `TrainingFailed`, keeping the last good checkpoint.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hyperjax import __version__, distributed, rundir
from hyperjax.config import Config
from hyperjax.metrics_log import curve_points, mean_se
from hyperjax.rundir import Members, RunDirError, read_config, read_metrics  # noqa: F401  (analysis.py imports them from here)
from hyperjax.train import CLASS_KEYS, METRIC_KEYS, make_train

EVAL_SERIES = {"eval_returns": "eval_return_sum", "eval_success": "eval_success_sum",  # per chunk: sum / evals
               "eval_train_returns": "eval_train_return_sum", "eval_train_success": "eval_train_success_sum"}
CLASS_SERIES = dict(zip(("eval_success", "eval_train_success"), CLASS_KEYS, strict=True))  # per class of a mixture
RunError = RunDirError  # a run that cannot start or continue; the message is one line for the user


class TrainingFailed(RunError):
    """Every member diverged: the run stopped, its summary says so (CLI exit 3)."""


class RunInterrupted(RuntimeError):
    """SIGINT or SIGTERM: the chunk in flight finished and was checkpointed."""


class PeerLost(RuntimeError):
    """A run over several processes lost one (distributed.py); the last checkpoint is intact. One line."""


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



def chunk_returns(metrics, total: str = "trial_return_sum", count: str = "trials") -> np.ndarray:
    """Mean trial return per member over the chunk (nan where no trial finished); with
    `total="eval_return_sum", count="evals"` the mean evaluation return (nan where none ran)."""
    s, n = np.asarray(metrics[total]), np.asarray(metrics[count])
    n = n.reshape(n.shape + (1,) * (s.ndim - n.ndim))  # a sum per class, (members, classes)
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



def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d.platform)}"


def plot_curve(out: Path, experiment: str, frames: np.ndarray, returns: np.ndarray, members: Members,
               ylabel: str = "trial return") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for init, lr, cell in members.cells():
        x, mean, se = curve_points(frames, returns[:, cell])
        label = " ".join(([init] if init else []) + ([f"lr {lr:g}"] if len(members.lrs) > 1 else []))
        (line,) = ax.plot(x, mean, label=label or f"mean of {members.seeds} seed(s)")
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


def _all_finite(tree) -> jax.Array:
    """Per member: are all parameters finite? (leading axis = members)."""
    leaves = [jnp.all(jnp.isfinite(x).reshape(x.shape[0], -1), axis=1) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves), axis=0)


# --- small pure pieces of the loop -----------------------------------------------------------------


@dataclass
class DivergenceTracker:
    """Which members have gone non-finite, and in which chunk."""

    labels: list[str]
    diverged: dict[str, int] = field(default_factory=dict)

    def update(self, chunk: int, finite: np.ndarray) -> list[str]:
        """Record the members not `finite (members,)` in `chunk`; returns those new to the record."""
        new = [self.labels[i] for i in np.where(~np.asarray(finite))[0] if self.labels[i] not in self.diverged]
        self.diverged.update(dict.fromkeys(new, chunk))
        return new

    @property
    def all_diverged(self) -> bool:
        return len(self.diverged) == len(self.labels)

    def mask(self, values) -> np.ndarray:
        """`values (members,)` with NaN for the diverged members."""
        values = np.array(values, dtype=float)
        values[[self.labels.index(label) for label in self.diverged]] = np.nan
        return values


@dataclass
class SavePolicy:
    """When to checkpoint after a chunk: every `every` chunks but not within `min_seconds` of the last save;
    always after the last chunk and at a stop."""

    every: int
    min_seconds: float
    last_save: float
    saves: int = 0

    def due(self, chunk: int, last_chunk: int, now: float, stopping: bool) -> bool:
        periodic = chunk % self.every == 0 and now - self.last_save >= self.min_seconds
        return periodic or chunk == last_chunk or stopping

    def saved(self, now: float) -> None:
        self.last_save, self.saves = now, self.saves + 1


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


def summarise(frames: np.ndarray, returns: np.ndarray, members: Members, diverged: dict[str, int],
              train_seconds: float, eval_returns: np.ndarray | None = None,
              eval_success: np.ndarray | None = None, train_tasks_success: np.ndarray | None = None,
              window: float = 0.01, class_success: dict[str, np.ndarray] | None = None) -> dict:
    """The paper's metric per member (NaN: diverged): over the last `window` of training (a fraction of its
    frames), the evaluation return where the run evaluated, else the training return; per scheme and learning
    rate, the best rate, throughput; with
    `eval_success`, the fraction of evaluation episodes solved over the same window (`success_*`, of the rate
    `success_lr`), and with `train_tasks_success` (held-out evaluation) the same evaluation's on training tasks
    (`train_tasks_success_*`), which then chooses `success_lr` (the paper's choice of rate on ML10). On a mixture
    of task classes, `class_success` ({`eval_success:<class>` or `eval_train_success:<class>`: (C, members)}) gives
    the same figures per class (`success_per_class`, `train_tasks_success_per_class`: {class: [mean, s.e.]})."""
    mask = DivergenceTracker(members.labels, diverged).mask
    train_per_member = mask(final_metric(frames, returns, window))
    evaluated = eval_returns is not None and eval_returns.size and np.isfinite(eval_returns).any()
    per_member = mask(final_metric(frames, eval_returns, window)) if evaluated else train_per_member
    labels = members.labels
    success = {}
    if evaluated and eval_success is not None:
        per_member_success = mask(final_metric(frames, eval_success, window))
        on_train = None
        if train_tasks_success is not None and train_tasks_success.size:
            on_train = mask(final_metric(frames, train_tasks_success, window))
        # the rate whose success is reported: the best on training tasks where evaluation was held out (the paper's
        # choice on ML10), else the best by the return metric
        cells = [(lr, m) for init, lr, m in members.cells() if init == members.schemes[0]]
        if on_train is not None:
            lr, seeds = max(cells, key=lambda c: np.nan_to_num(mean_se(on_train[c[1]])[0], nan=-np.inf))
        else:
            best_lr = cell_summaries(members, per_member, train_per_member)["best_lr"]
            lr, seeds = next(c for c in cells if c[0] == best_lr)
        success_mean, success_se = mean_se(per_member_success[seeds])
        success = {"success_mean": success_mean, "success_se": success_se, "success_lr": lr,
                   "success_per_member": dict(zip(labels, (float(x) for x in per_member_success), strict=True))}
        if on_train is not None:
            mean, se = mean_se(on_train[seeds])
            success |= {"train_tasks_success_mean": mean, "train_tasks_success_se": se,
                        "train_tasks_success_per_member": dict(zip(labels, (float(x) for x in on_train),
                                                                   strict=True))}
        for series, key in (("eval_success", "success_per_class"), ("eval_train_success",
                                                                     "train_tasks_success_per_class")):
            per_class = {name.split(":", 1)[1]: list(mean_se(mask(final_metric(frames, x, window))[seeds]))
                         for name, x in (class_success or {}).items() if name.split(":", 1)[0] == series}
            if per_class:
                success[key] = per_class
    return {
        **success,
        "frames": int(frames[-1]),
        "seeds": members.seeds,
        "lrs": list(members.lrs),
        "inits": list(members.inits),
        **cell_summaries(members, per_member, train_per_member),
        "return_per_member": dict(zip(labels, (float(x) for x in per_member), strict=True)),
        "train_return_per_member": dict(zip(labels, (float(x) for x in train_per_member), strict=True)),
        "diverged": dict(diverged),
        "metric": ("mean return of the evaluation trials (the policy's mode on fresh tasks)" if evaluated else
                   "mean training trial return (no evaluation ran)") +
                  f" over the last {window * 100:g}% of training, at least the last value; mean and s.e. over the "
                  "seeds that did not diverge; train_return_*: the mean sampled training trial return over the same "
                  "window",
        "metric_window": window,
        "env_steps_per_second": int(frames[-1]) * members.size / train_seconds if train_seconds > 0 else math.nan,
        "train_seconds": train_seconds,
    }


class Progress(NamedTuple):
    """What `progress_fn` receives after each chunk."""

    chunk: int  # chunks done
    num_chunks: int
    frames: int  # per member, so far
    total_frames: int
    mean_return: float  # over members, of this chunk's finished trials (NaN: none finished)
    env_steps_per_second: float
    diverged: tuple[str, ...]  # members that went non-finite in this chunk


class ProgressBar:
    """A tqdm bar on stderr as a `progress_fn`; `note` writes a line above it."""

    def __init__(self, desc: str, total: int, initial: int, enabled: bool = True):
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=initial, unit="frames", disable=not enabled, dynamic_ncols=True,
                        desc=desc, unit_scale=True)
        self.shown = math.nan  # the latest chunk's return in which trials finished

    def __call__(self, p: Progress) -> None:
        self.shown = p.mean_return if math.isfinite(p.mean_return) else self.shown
        self.bar.update(p.frames - self.bar.n)
        self.bar.set_postfix(ret=f"{self.shown:.2f}", sps=f"{p.env_steps_per_second:,.0f}")

    def close(self) -> None:
        self.bar.close()


def _silent(message: str) -> None:
    """The `log_fn` of the processes other than 0 of a run over several processes: process 0 speaks for all."""


def note(message: str) -> None:
    """The default `log_fn`: one line on stderr, above a progress bar if there is one."""
    from tqdm import tqdm

    tqdm.write(message, file=sys.stderr)


class StopSignals:
    """SIGINT and SIGTERM. Before `armed` is set (nothing written yet) they raise KeyboardInterrupt; after,
    the first sets `requested` (its name) for the loop to stop after the chunk in flight, a second raises."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.armed, self.requested, self._previous = False, None, {}

    def __enter__(self) -> StopSignals:
        import threading

        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def _handle(self, signum, frame):
        if not self.armed or self.requested:
            raise KeyboardInterrupt
        self.requested = signal.Signals(signum).name

    def __exit__(self, *exc) -> bool:
        for s, previous in self._previous.items():
            signal.signal(s, previous)
        return False


# --- budget ----------------------------------------------------------------------------------------

MAX_UPDATES = 2**31 - 1  # TrainState.update is int32
KEEP_CHECKPOINTS = 3  # the newest checkpoints a run keeps, where its disk has room


def tree_bytes(tree) -> int:
    return sum(math.prod(x.shape) * np.dtype(x.dtype).itemsize for x in jax.tree.leaves(tree))


def checkpoints_to_keep(out: Path, checkpoint_bytes: int, most: int = KEEP_CHECKPOINTS) -> int:
    """How many checkpoints the run in `out` keeps: `most`, or fewer where the disk holding `out` has room for
    fewer. A save writes the newest before the oldest is removed, so keeping k takes room for k + 1; the
    checkpoints already in `out` count as room (they rotate). RunError where not even 2 fit (one kept intact
    while the next is written). `checkpoint_bytes`: one checkpoint's size at most (orbax compresses, so a
    nearly empty trial buffer takes less)."""
    existing = out / rundir.CHECKPOINTS
    try:
        held = sum(f.stat().st_size for f in existing.rglob("*") if f.is_file()) if existing.is_dir() else 0
    except OSError:  # a path that cannot exist (a name too long): its writes are refused later, in one line
        held = 0
    where = out
    while not os.path.exists(where):
        where = where.parent
    room = shutil.disk_usage(where).free + held
    keep = min(most, room // max(checkpoint_bytes, 1) - 1)
    if keep < 1:
        raise RunError(f"a checkpoint of this run takes up to {checkpoint_bytes / 2**30:,.1f} GiB and the disk of "
                       f"{out} has room for {room / 2**30:,.1f} GiB: two must fit (the newest is written before the "
                       f"oldest is removed); free space there or use fewer --seeds/--lrs")
    return int(keep)


class MemoryEstimate(NamedTuple):
    """Bytes of a run, all members together."""

    checkpoint: int  # the training state: what a checkpoint holds
    state: int  # the state on the device during an update: plus two more copies of the parameters
    rollout: int  # an update's rollout buffers

    @property
    def device(self) -> int:
        return self.state + self.rollout


def memory_estimate(trainer, members: Members) -> MemoryEstimate:
    """The bytes of a run, from one `jax.eval_shape` of `trainer.init` (no compute). On the device: the state plus
    two more copies of the parameters (an update's gradients and new parameters; the state is donated), and a
    rollout of num_steps x num_envs steps of about one env carry each (observation, recurrent state, action,
    reward; not the simulator's state), counted three times (the trajectory, PPO's targets, the minibatch
    activations). An estimate: XLA's buffers can differ."""
    config = trainer.config
    one = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), config.lr)
    per_env = tree_bytes(one.env._replace(trial_state=None)) / config.num_envs  # not the simulator's state
    return MemoryEstimate(checkpoint=members.size * tree_bytes(one),
                          state=members.size * (tree_bytes(one) + 2 * tree_bytes(one.params)),
                          rollout=int(3 * members.size * config.num_steps * config.num_envs * per_env))


def device_memory(devices: list) -> int:
    """Bytes of memory of `devices`: their allocators' limits, or the host's RAM for CPU devices."""
    total = 0
    for d in devices:
        try:
            limit = (d.memory_stats() or {}).get("bytes_limit")
        except Exception:  # backends without memory statistics
            limit = None
        if limit is None:  # CPU devices share the host's memory
            return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        total += int(limit)
    return total


def check_budget(trainer, members: Members, devices: list) -> MemoryEstimate:
    """RunError if the run's update count overflows or its memory estimate exceeds the devices' memory; else the
    estimate."""
    config = trainer.config
    if config.num_chunks * config.chunk_updates > MAX_UPDATES:
        raise RunError(f"frames={config.frames:.3g} makes {config.num_updates:,} updates, more than a run can "
                       f"count ({MAX_UPDATES:,}); ask for fewer frames")
    need = memory_estimate(trainer, members)
    have = device_memory(devices)
    if need.device > have:
        raise RunError(f"{members.size:,} members need about {need.device / 2**30:,.1f} GiB (state "
                       f"{need.state / 2**30:,.1f} GiB + rollouts {need.rollout / 2**30:,.1f} GiB), more than the "
                       f"{have / 2**30:,.1f} GiB of {len(devices)} {devices[0].platform} device(s); use fewer "
                       f"--seeds/--lrs or num_envs")
    return need


# --- the loop --------------------------------------------------------------------------------------


@dataclass
class _Start:
    """What a run starts from (read, nothing written): the state, its chunk, what the directory holds."""

    state: object
    chunk: int
    damaged: list[int]  # newer checkpoints that failed verification, to set aside
    replaces: bool  # `overwrite` of an existing run


def _starting_state(out: Path, experiment: str, trainer, members: Members, rd, overwrite: bool,
                    log_fn: Callable[[str], None], devices: list) -> _Start:
    """Check the directory (fresh start) or find and verify its checkpoint and logs (resume), then build or
    restore the state, laid out on `devices` (parallel.py): reads only."""
    from hyperjax import parallel

    init = parallel.sharded_init(trainer, devices, members.size)
    if rd is None:
        replaces = rundir.check_fresh(out, experiment, overwrite)
        return _Start(init(*members.keys_and_lrs(trainer.config.seed)), 0, [], replaces)
    step, damaged = rd.intact_step()
    rundir.check_metrics_cover(out, step)
    rundir.read_diverged(out, step)  # unreadable: refuse now, before compiling
    state, step = rd.restore(init(*members.keys_and_lrs(trainer.config.seed)), step)
    for line in rd.notes:
        log_fn(line)
    return _Start(state, step, damaged, False)


@dataclass
class _Loop:
    """The state of a run's host loop between chunks."""

    out: Path
    experiment: str
    config: Config
    members: Members
    state: object
    chunk: int
    chunk_fn: Callable
    ckpt: object  # checkpoint.Checkpointer
    log: object  # metrics_log.MetricsLog
    tracker: DivergenceTracker
    policy: SavePolicy
    signals: StopSignals
    progress_fn: Callable[[Progress], None]
    log_fn: Callable[[str], None]
    finite_fn: Callable  # state -> per member, are all parameters finite (replicated on every process)
    train_seconds: float = 0.0
    host_seconds: float = 0.0  # logging + checkpointing between chunks

    def close(self) -> None:
        self.log.close()
        self.ckpt.close()


def _wandb_run(out: Path, experiment: str, config: Config, members: Members, project: str):
    """A Weights & Biases run for `out` (`WANDB_MODE=offline` to log locally), resumed under the id it saved in
    `out/wandb_run_id` where a previous run of this directory logged."""
    import uuid

    import wandb

    id_file = out / "wandb_run_id"
    run_id = id_file.read_text().strip() if id_file.exists() else uuid.uuid4().hex[:12]
    id_file.write_text(run_id)
    return wandb.init(project=project, name=f"{experiment}:{out.name}", id=run_id, resume="allow", dir=str(out),
                      config={"experiment": experiment, "seeds": members.seeds, "lrs": list(members.lrs),
                              "inits": list(members.inits), **config.to_dict()})


def _open(out: Path, experiment: str, config: Config, members: Members, start: _Start, success: bool,
          classes: dict[str, tuple[str, ...]], wandb: str | None = None, keep: int = KEEP_CHECKPOINTS,
          **loop) -> _Loop:
    """The first writes of a run: archive what it replaces, set damaged checkpoints aside, write config.json,
    truncate diverged.json, metrics.csv and TensorBoard to the starting chunk, open the checkpointer."""
    from hyperjax.checkpoint import Checkpointer
    from hyperjax.metrics_log import MetricsLog

    writer = distributed.is_writer()
    diverged = rundir.read_diverged(out, before_chunk=start.chunk)
    if writer:
        _first_writes(out, experiment, config, members, start, diverged, loop["log_fn"])
    log = MetricsLog(out, members.labels, keep_chunks=start.chunk, groups=members.lr_groups(),
                     frames_per_chunk=config.chunk_updates * config.steps_per_update,
                     evaluation=bool(config.eval_every), success=success,
                     train_evaluation=bool(config.eval_every) and config.eval_split == "test", classes=classes,
                     writes=writer,
                     wandb=_wandb_run(out, experiment, config, members, wandb) if wandb and writer else None)
    return _Loop(out, experiment, config, members, chunk=start.chunk,
                 ckpt=Checkpointer(out / rundir.CHECKPOINTS, keep=keep, manifest=writer),
                 log=log, tracker=DivergenceTracker(members.labels, diverged),
                 policy=SavePolicy(config.checkpoint_every, config.checkpoint_min_seconds, time.perf_counter()),
                 train_seconds=log.last_train_seconds, **loop)


def _first_writes(out: Path, experiment: str, config: Config, members: Members, start: _Start,
                  diverged: dict[str, int], log_fn: Callable[[str], None]) -> None:
    """Archive what the run replaces, set damaged checkpoints aside, write config.json (with the process count),
    truncate diverged.json to `diverged`, its entries before the starting chunk."""
    if start.replaces:
        log_fn(f"moved the previous run in {out} to {rundir.archive(out)}")
    if start.damaged:
        log_fn(f"moved damaged checkpoint(s) {', '.join(map(str, start.damaged))} to "
               f"{rundir.set_aside(out, start.damaged)}")
    if not start.chunk:
        rundir.write_config(out, experiment, members, config, processes=distributed.process_count())
    if (out / rundir.DIVERGED).exists():  # a resume drops what the chunks it replays will record again
        rundir.write_diverged(out, diverged)


def _record_divergence(lp: _Loop, new: list[str]) -> str | None:
    """Name and record members that went non-finite in this chunk; the stop message if none is left."""
    if not new:
        return None
    if distributed.is_writer():
        rundir.write_diverged(lp.out, lp.tracker.diverged)
    if not lp.tracker.all_diverged:  # the others go on: vmapped members never mix
        lp.log_fn(f"{', '.join(new)} diverged in chunk {lp.chunk} (non-finite loss or parameters): NaN returns "
                  f"from here on; the other members go on")
        return None
    last = lp.ckpt.latest_step()
    kept = (f"last good checkpoint: chunk {last} in {lp.out / rundir.CHECKPOINTS}" if last is not None
            else "no checkpoint was written before it")
    return (f"non-finite loss or parameters in chunk {lp.chunk} ({', '.join(new)}): every member has diverged; "
            f"stopped; {kept}")


def _run_chunks(lp: _Loop) -> str | None:
    """Train chunk by chunk to the end; returns why training stopped early (every member diverged), or None.
    RunInterrupted after a requested stop, once the chunk in flight is logged and checkpointed."""
    config, size = lp.config, lp.members.size
    frames_per_chunk = config.chunk_updates * config.steps_per_update
    while lp.chunk < config.num_chunks:
        t = time.perf_counter()
        with _peers_watched(lp.chunk):
            lp.state, metrics = lp.chunk_fn(lp.state, lp.chunk)
            metrics, params_finite = jax.device_get((metrics, lp.finite_fn(lp.state)))
        dt = time.perf_counter() - t
        lp.train_seconds += dt
        t_host = time.perf_counter()
        losses_finite = np.all([np.isfinite(np.asarray(metrics[k])) for k in METRIC_KEYS], axis=0)
        new = lp.tracker.update(lp.chunk, losses_finite & params_finite)
        stopped = _record_divergence(lp, new)
        lp.chunk += 1
        frames, sps = lp.chunk * frames_per_chunk, frames_per_chunk * size / dt
        evaluation = {name: lp.tracker.mask(chunk_returns(metrics, total, "evals"))
                      for name, total in EVAL_SERIES.items() if name in lp.log.prefixes}
        for name, classes in lp.log.classes.items():
            per_class = chunk_returns(metrics, CLASS_SERIES[name], "evals")  # (members, classes)
            evaluation |= {f"{name}:{c}": lp.tracker.mask(x) for c, x in zip(classes, per_class.T, strict=True)}
        mean = lp.log.write(chunk=lp.chunk - 1, frames=frames, returns=lp.tracker.mask(chunk_returns(metrics)),
                            metrics=metrics, sps=sps, train_seconds=lp.train_seconds, **evaluation)
        lp.progress_fn(Progress(lp.chunk, config.num_chunks, frames, config.total_frames, mean, sps, tuple(new)))
        if stopped:
            return stopped
        requested = lp.signals.requested is not None
        with _peers_watched(lp.chunk):  # every process saves and stops together
            save, stop = distributed.agree(requested, lp.policy.due(lp.chunk, config.num_chunks, t_host, True),
                                           lp.policy.due(lp.chunk, config.num_chunks, t_host, False))
            if save:
                lp.ckpt.save(lp.chunk, lp.state)
                lp.policy.saved(time.perf_counter())
        lp.host_seconds += time.perf_counter() - t_host
        if stop and lp.chunk < config.num_chunks:
            why = lp.signals.requested or "stop requested by another process of the run"
            raise RunInterrupted(f"{why}: stopped after chunk {lp.chunk} of {config.num_chunks}; "
                                 f"checkpoint saved; continue with: hyperjax run {lp.experiment} --out {lp.out} "
                                 f"--resume")
    return None


@contextlib.contextmanager
def _peers_watched(chunk: int):
    """Around a step in which every process takes part: in a run over several processes, an error that a lost
    peer caused becomes PeerLost, naming it; any other error passes."""
    try:
        yield
    except Exception as error:
        if distributed.process_count() == 1:
            raise
        gone = distributed.missing(chunk)
        if gone == []:  # every process is there: not a lost peer
            raise
        raise PeerLost(f"{distributed.lost_message(chunk, error, gone)}; the last checkpoint is intact") from None


def _finish(lp: _Loop, start: _Start, stopped: str | None, timings: dict, devices: int) -> dict:
    """Write summary.json (with `stopped`: why training ended early) and curve.png from what the loop logged
    (process 0 of a run over several processes); returns the summary."""
    frames, returns = np.asarray(lp.log.frames), np.asarray(lp.log.returns, dtype=float)
    series = {name: np.asarray(values, dtype=float) for name, values in lp.log.series.items()}
    evals = series.get("eval_returns")
    summary = {"experiment": lp.experiment,
               **summarise(frames, returns, lp.members, lp.tracker.diverged, lp.train_seconds, evals,
                           series.get("eval_success"), series.get("eval_train_success"), lp.config.metric_window,
                           {name: x for name, x in series.items() if ":" in name}),
               **timings, "host_seconds": lp.host_seconds, "checkpoints_saved": lp.policy.saves,
               "resumed_from_chunk": start.chunk or None, "jax_version": jax.__version__,
               "device": device_name(), "devices": devices, "processes": distributed.process_count(),
               "cpu_count": os.cpu_count(), **({"stopped": stopped} if stopped else {})}
    if not distributed.is_writer():
        return summary
    rundir.write_json(lp.out / rundir.SUMMARY, summary)
    if summary["metric"].startswith("mean return of the evaluation"):
        plot_curve(lp.out, lp.experiment, frames, evals, lp.members, ylabel="evaluation trial return")
    else:
        plot_curve(lp.out, lp.experiment, frames, returns, lp.members)
    return summary


def _resumable(out: Path, experiment: str):
    """The run in `out` to resume; RunError where it cannot be, e.g. on another number of processes."""
    rd = rundir.load(out, experiment)
    if rd.processes != distributed.process_count():
        raise RunError(f"{out} was trained by {rd.processes} process(es); resume it with {rd.processes}, not "
                       f"{distributed.process_count()}")
    return rd


def run(experiment: str, config: Config, seeds: int, out: Path, *, lrs: list[float] | None = None,
        resume: bool = False, overwrite: bool = False, progress: bool = True, devices: int | None = None,
        progress_fn: Callable[[Progress], None] | None = None, log_fn: Callable[[str], None] = note,
        inits: list[str] | None = None, wandb: str | None = None) -> dict:
    """Train `seeds` seeds (x `lrs`, x initialisation schemes `inits`) of `config`, vmapped, into the run
    directory `out`, on the first `devices` devices (None: all, of every process; parallel.py, distributed.py).
    `resume`: continue the run in `out` with its saved config. `overwrite`: replace the run in `out`, moving it
    to a sibling first (rundir.archive). Everything is checked and compiled before anything is written;
    `progress_fn` is called after each chunk (default: a progress bar, if `progress`), `log_fn` with one-line
    notes. Raises RunError (nothing written if before training), TrainingFailed (every member diverged, summary
    written), RunInterrupted (stopped, checkpoint saved), PeerLost (several processes, one lost)."""
    from hyperjax import parallel

    out, wall_start, code = Path(out), time.perf_counter(), code_version()
    device_list = parallel.pick_devices(devices)
    rd = _resumable(out, experiment) if resume else None
    config = rd.config if rd else config
    if not rd and inits and len(inits) == 1:  # one scheme is the config's own (config.json records it)
        config = config.replace(init=inits[0])
    members = rd.members if rd else Members(seeds, tuple(float(x) for x in (lrs or [config.lr])),
                                            tuple(inits or ()))
    try:
        trainer = make_train(config, members.inits)
    except ValueError as e:  # ConfigError included: a setting the trainer cannot build
        raise RunError(" ".join(str(e).split())) from None
    checkpoint_bytes = check_budget(trainer, members, device_list).checkpoint
    keep = checkpoints_to_keep(out, checkpoint_bytes)
    writer = distributed.is_writer()
    with StopSignals() as signals, rundir.Lock(out) if writer else contextlib.nullcontext():
        try:
            start = _starting_state(out, experiment, trainer, members, rd, overwrite, log_fn, device_list)
            t0 = time.perf_counter()
            state, chunk_fn = parallel.sharded_chunk(trainer, start.state, device_list, members.size)
            compile_seconds = time.perf_counter() - t0
            distributed.barrier("started")  # every process has read the directory before process 0 writes
        except KeyboardInterrupt:
            raise RunInterrupted(f"interrupted before training started; {out} is as it was") from None
        signals.armed = True  # from here a signal stops after the first chunk: never half an archive
        bar = ProgressBar(experiment, config.total_frames, start.chunk * config.chunk_updates
                          * config.steps_per_update, enabled=progress and writer) if progress_fn is None else None
        success = (trainer.eval_trial or trainer.trial).has_success
        per_class = trainer.class_trials()
        classes = {name: per_class[k].class_names for name, k in CLASS_SERIES.items() if k in per_class}
        if keep < KEEP_CHECKPOINTS:
            log_fn(f"keeping the newest {keep} checkpoint(s), not {KEEP_CHECKPOINTS}: the disk of {out} has room for "
                   f"no more (each up to {checkpoint_bytes / 2**30:,.1f} GiB)")
        lp = _open(out, experiment, config, members, start, success, classes, wandb, keep, state=state,
                   chunk_fn=chunk_fn,
                   signals=signals, progress_fn=progress_fn or bar, log_fn=log_fn if writer else _silent,
                   finite_fn=jax.jit(lambda s: _all_finite(s.params), out_shardings=parallel.replicated(device_list)))
        try:
            stopped = _run_chunks(lp)
        except KeyboardInterrupt:
            raise RunInterrupted(f"interrupted during chunk {lp.chunk}; continue from its latest checkpoint with: "
                                 f"hyperjax run {experiment} --out {out} --resume") from None
        except OSError as e:
            raise RunError(f"writing to {out} failed ({' '.join(str(e).split())}); continue from its latest "
                           f"checkpoint with: hyperjax run {experiment} --out {out} --resume") from None
        finally:
            lp.close()
            if bar is not None:
                bar.close()
        summary = _finish(lp, start, stopped, {"compile_seconds": compile_seconds, "wall_seconds": time.perf_counter()
                                      - wall_start, "code": code}, len(device_list))
    if stopped:
        raise TrainingFailed(stopped)
    return summary
