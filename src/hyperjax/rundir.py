"""The run directory: its files, its lock, and how a run in it is checked, restored and replaced.

    config.json    experiment, seeds, learning rates and every Config field (written once training starts)
    metrics.csv    one row per chunk (metrics_log.MetricsLog)
    diverged.json  {member label: chunk in which its loss or parameters went non-finite}
    summary.json   the paper's metric per member and per learning rate, timings, code and device
    curve.png      the learning curve
    tensorboard/   the same scalars as TensorBoard events
    checkpoints/   orbax checkpoints of the whole state with checksum manifests (checkpoint.py)
    lock           while a process owns the directory: {"pid", "host", "started"}

Nothing here deletes a run: `archive` moves an old run's files to a timestamped sibling, `set_aside` moves
damaged checkpoints to `corrupted_checkpoints/`. JSON files are replaced atomically. Every error is a
`RunDirError` whose message is one line for the user.
"""

from __future__ import annotations

import csv
import json
import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

CONFIG, METRICS, SUMMARY, DIVERGED = "config.json", "metrics.csv", "summary.json", "diverged.json"
CURVE, TENSORBOARD, CHECKPOINTS, LOCK = "curve.png", "tensorboard", "checkpoints", "lock"
CORRUPTED = "corrupted_checkpoints"


class RunDirError(RuntimeError):
    """A run directory that cannot be used as asked; the message is one line for the user."""


@dataclass(frozen=True)
class Members:
    """The vmapped axis of a run: every (initialisation scheme, learning rate, seed), in that order (scheme
    major). A seed draws the same key under every scheme and rate."""

    seeds: int
    lrs: tuple[float, ...]
    inits: tuple[str, ...] = ()  # () or one scheme: the config's own

    def __post_init__(self):
        if len(set(self.lrs)) != len(self.lrs):
            raise RunDirError(f"learning rates {', '.join(f'{lr:g}' for lr in self.lrs)} repeat a value; "
                              f"give each rate once")
        if len(set(self.inits)) != len(self.inits):
            raise RunDirError(f"init schemes {', '.join(self.inits)} repeat a value; give each scheme once")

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

    def cell_name(self, init: str | None, lr: float) -> str:
        """'bias_lr0.0001', 'lr0.0001', 'bias' or '' for a cell of this run."""
        return "_".join(([init] if init else []) + ([f"lr{lr:g}"] if len(self.lrs) > 1 else []))

    @property
    def labels(self) -> list[str]:
        return [f"{self.cell_name(init, lr)}_seed_{s}".lstrip("_") for init, lr, _ in self.cells()
                for s in range(self.seeds)]

    def by_lr(self) -> list[tuple[float, slice]]:
        """(learning rate, the slice of its members) per rate, for a run of one scheme."""
        return [(lr, members) for _, lr, members in self.cells()]

    def lr_groups(self) -> dict[str, slice]:
        """{cell name: its members} for MetricsLog's per-cell columns; {} for one scheme at one rate."""
        cells = self.cells()
        return {self.cell_name(init, lr): m for init, lr, m in cells} if len(cells) > 1 else {}

    def keys_and_lrs(self, base_seed: int):
        """(keys, learning rates, scheme indices) per member, for `jax.vmap(trainer.init)`."""
        keys = jax.random.split(jax.random.PRNGKey(base_seed), self.seeds)  # shared across schemes and rates
        cells = self.cells()
        keys = jnp.concatenate([keys] * len(cells))
        lrs = jnp.repeat(jnp.asarray([lr for _, lr, _ in cells], jnp.float32), self.seeds)
        schemes = jnp.repeat(jnp.arange(len(self.schemes), dtype=jnp.int32), self.seeds * len(self.lrs))
        return keys, lrs, schemes


# --- files ---------------------------------------------------------------------------------------


def write_json(path: Path, obj) -> None:
    """Write `obj` as JSON to `path` atomically (a temporary file renamed over it)."""
    tmp = Path(path).with_name(Path(path).name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True))
    os.replace(tmp, path)


def read_json(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise
    except (ValueError, OSError) as e:
        raise RunDirError(f"{path} is unreadable ({type(e).__name__}: {' '.join(str(e).split())[:100]})") from None


def read_config(out: Path) -> dict:
    try:
        saved = read_json(Path(out) / CONFIG)
    except FileNotFoundError:
        raise RunDirError(f"{out} is not a run directory (no {CONFIG})") from None
    if not isinstance(saved, dict):
        raise RunDirError(f"{Path(out) / CONFIG} is unreadable (not a JSON object)")
    return saved


def write_config(out: Path, experiment: str, members: Members, config, processes: int = 1) -> None:
    write_json(Path(out) / CONFIG, {"experiment": experiment, "seeds": members.seeds, "lrs": list(members.lrs),
                                    "inits": list(members.inits), "processes": processes, **config.to_dict()})


def read_diverged(out: Path, before_chunk: int) -> dict[str, int]:
    """{member label: chunk in which it went non-finite} of a run, for the chunks before `before_chunk`."""
    path = Path(out) / DIVERGED
    if not before_chunk or not path.exists():
        return {}
    saved = read_json(path)
    try:
        return {str(k): int(c) for k, c in saved.items() if int(c) < before_chunk}
    except (AttributeError, TypeError, ValueError):
        raise RunDirError(f"{path} is unreadable (expected {{member label: chunk}})") from None


def write_diverged(out: Path, diverged: dict[str, int]) -> None:
    write_json(Path(out) / DIVERGED, diverged)


def _metric_rows(out: Path) -> list[dict]:
    path = Path(out) / METRICS
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except FileNotFoundError:
        raise RunDirError(f"{out} has no {METRICS}") from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise RunDirError(f"{path} is unreadable ({type(e).__name__})") from None
    if rows and not {"chunk", "frames"} <= set(rows[0]):
        raise RunDirError(f"{path} is unreadable (no chunk and frames columns)")
    return rows


def read_metrics(out: Path, prefix: str = "return_") -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(frames (C,), returns (C, members), member labels) from a run's metrics.csv: the training returns, or
    with `prefix="eval_return_"` the evaluation returns (an empty (C, 0) where the run has none)."""
    rows = _metric_rows(out)
    if not rows:
        raise RunDirError(f"{Path(out) / METRICS} has no rows")
    cols = [k for k in rows[0] if k.startswith(prefix) and k not in (f"{prefix}mean", f"{prefix}se")]
    try:
        frames = np.asarray([int(r["frames"]) for r in rows])
        returns = np.asarray([[float(r[c]) for c in cols] for r in rows]).reshape(len(rows), len(cols))
    except (TypeError, ValueError):
        raise RunDirError(f"{Path(out) / METRICS} is unreadable (a row that is not numbers)") from None
    return frames, returns, [c[len(prefix):] for c in cols]


def check_metrics_cover(out: Path, chunks: int) -> None:
    """RunDirError unless metrics.csv holds a row for each of chunks 0 .. `chunks` - 1, in order."""
    rows = _metric_rows(out) if chunks else []
    try:
        logged = [int(r["chunk"]) for r in rows]
    except (TypeError, ValueError):
        raise RunDirError(f"{Path(out) / METRICS} is unreadable (a chunk that is not a number)") from None
    if logged[:chunks] != list(range(chunks)):
        missing = next(c for c in range(chunks) if c >= len(logged) or logged[c] != c)
        raise RunDirError(f"{Path(out) / METRICS} lacks chunk {missing} of the {chunks} before the latest "
                          f"checkpoint; resuming would lose their metrics (start over with --overwrite)")


# --- the lock ------------------------------------------------------------------------------------


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


class Lock:
    """Exclusive ownership of run directory `out` (created if missing, removed again on exit if it was
    created and is empty): a `lock` file holding the owner's pid and host. A lock whose owner was on this
    host and is no longer running is stale and taken over; any other refuses with RunDirError."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self.path = self.out / LOCK
        self.created: list[Path] = []

    def __enter__(self) -> Lock:
        try:
            missing = [p for p in [self.out, *self.out.parents] if not p.exists()]
            self.out.mkdir(parents=True, exist_ok=True)
            self.created = missing
            self._take()
        except OSError as e:
            self._remove_created()
            raise RunDirError(f"cannot write to {self.out}: {e.strerror or e}") from None
        except BaseException:
            self._remove_created()
            raise
        return self

    def _take(self) -> None:
        owner = {"pid": os.getpid(), "host": socket.gethostname(),
                 "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                self._refuse_or_clear_stale()
                continue
            with os.fdopen(fd, "w") as f:
                json.dump(owner, f)
            return
        raise RunDirError(f"{self.out} is being taken by another process; try again")

    def _refuse_or_clear_stale(self) -> None:
        try:
            held = json.loads(self.path.read_text())
            pid, host = int(held["pid"]), str(held["host"])
        except FileNotFoundError:
            return  # released meanwhile
        except (ValueError, KeyError, TypeError, OSError):
            raise RunDirError(f"{self.out} has an unreadable {LOCK} file; if no run uses it, delete "
                              f"{self.path}") from None
        if host == socket.gethostname() and not _alive(pid):
            self.path.unlink(missing_ok=True)  # stale: its owner died without releasing it
            return
        raise RunDirError(f"{self.out} is in use by another run (pid {pid} on {host}, since "
                          f"{held.get('started', '?')}); wait for it, or use another --out")

    def _remove_created(self) -> None:
        for p in self.created:  # innermost first
            try:
                p.rmdir()
            except OSError:
                break

    def __exit__(self, *exc) -> bool:
        self.path.unlink(missing_ok=True)
        self._remove_created()
        return False


# --- starting, replacing -------------------------------------------------------------------------


def entries(out: Path) -> list[Path]:
    """What `out` holds besides its lock ([] if it does not exist)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunDirError(f"--out {out} is a file, not a directory")
    return sorted(p for p in out.iterdir() if p.name != LOCK) if out.exists() else []


def check_fresh(out: Path, experiment: str, overwrite: bool) -> bool:
    """May a new run start in `out`? True if it holds a run that `overwrite` allows replacing, False if it
    is empty or missing; RunDirError if it holds a run (and not `overwrite`) or anything else."""
    found = entries(out)
    if not found:
        return False
    if not (Path(out) / CONFIG).exists():
        raise RunDirError(f"{out} is not empty and holds no run; choose another --out")
    previous = read_config(out).get("experiment")
    if not overwrite:
        raise RunDirError(f"{out} already holds a run of {previous!r}; continue it with: hyperjax run {previous} "
                          f"--out {out} --resume, or start over with --overwrite (the old run is kept beside it)")
    return True


def archive(out: Path) -> Path:
    """Move everything in `out` but its lock to a new sibling `<name>.replaced-<UTC time>`; returns it."""
    out = Path(out)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    dest = out.with_name(f"{out.name}.replaced-{stamp}")
    n = 1
    while dest.exists():
        n += 1
        dest = out.with_name(f"{out.name}.replaced-{stamp}-{n}")
    dest.mkdir()
    for p in entries(out):
        os.replace(p, dest / p.name)
    return dest


def set_aside(out: Path, steps: list[int]) -> Path:
    """Move checkpoint folders `steps` of `out` into `out/corrupted_checkpoints/`; returns that folder."""
    dest = Path(out) / CORRUPTED
    dest.mkdir(exist_ok=True)
    for step in steps:
        name, n = str(step), 1
        while (dest / name).exists():
            n += 1
            name = f"{step}-{n}"
        os.replace(Path(out) / CHECKPOINTS / str(step), dest / name)
    return dest


# --- a run, loaded -------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunDir:
    """A run directory's saved configuration; `restore` reads its newest intact checkpoint."""

    path: Path
    experiment: str
    config: object  # hyperjax.config.Config
    members: Members
    processes: int = 1  # the processes that trained it (distributed.py); a resume needs as many
    notes: list[str] = field(default_factory=list, compare=False)  # fallbacks taken by `intact_step`

    @property
    def checkpoints(self) -> Path:
        return self.path / CHECKPOINTS

    def intact_step(self, step: int | None = None) -> tuple[int, list[int]]:
        """(the newest intact checkpoint step, at most `step` if given; the newer ones that are damaged).
        A checkpoint without checksums counts as intact; falling back past damaged ones, or using an unverified
        one, adds a line to `notes`. RunDirError if there is none or none is intact."""
        from hyperjax.checkpoint import UNVERIFIED, Checkpointer

        if not self.checkpoints.is_dir():
            raise RunDirError(f"no checkpoint to resume in {self.checkpoints}")
        ckpt = Checkpointer(self.checkpoints)
        try:
            steps = [s for s in reversed(ckpt.steps()) if step is None or s <= step]
            if step is not None and step not in steps:
                raise RunDirError(f"no checkpoint at step {step} in {self.checkpoints}; available: "
                                  f"{', '.join(map(str, sorted(ckpt.steps()))) or 'none'}")
            if not steps:
                raise RunDirError(f"no checkpoint to resume in {self.checkpoints}")
            damaged, reasons = [], []
            for s in steps:
                why = ckpt.verify(s)
                if why == UNVERIFIED:
                    self.notes.append(f"checkpoint {s} in {self.checkpoints}: {why}; restoring it unverified")
                    why = None
                if why is None:
                    if damaged:
                        self.notes.append(f"checkpoint {damaged[0]} in {self.checkpoints} is damaged "
                                          f"({reasons[0]}); using checkpoint {s}, the newest intact one")
                    return s, damaged
                damaged.append(s)
                reasons.append(why)
        finally:
            ckpt.close()
        raise RunDirError(f"no intact checkpoint in {self.checkpoints}: checkpoint {damaged[0]}: {reasons[0]}"
                          + (f"; {len(damaged) - 1} older one(s) damaged too" if len(damaged) > 1 else ""))

    def template(self):
        """The state's shapes (ShapeDtypeStructs), as `trainer.init` makes them for these members, on this
        process's first device (whatever devices and processes trained it)."""
        from hyperjax.train import make_train

        trainer = make_train(self.config, self.members.inits)
        shapes = jax.eval_shape(jax.vmap(trainer.init), *self.members.keys_and_lrs(self.config.seed))
        one = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        return jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=one), shapes)

    def restore(self, like=None, step: int | None = None):
        """(state shaped like `like` (default: `template()`), its chunk) from the newest intact checkpoint
        (at most `step`). RunDirError, one line, where none is intact or the checkpoint does not fit."""
        from hyperjax.checkpoint import Checkpointer, LayoutError

        like = self.template() if like is None else like
        step, _ = self.intact_step(step)
        ckpt = Checkpointer(self.checkpoints)
        where = f"checkpoint {step} in {self.checkpoints}"
        try:
            ckpt.check_layout(like, step)
            mismatch = ckpt.mismatched_shape(like, step)
            if mismatch:
                raise RunDirError(f"{where} does not match {self.path / CONFIG} (a config/checkpoint shape "
                                  f"mismatch, not damage): {mismatch}")
            state = ckpt.restore(like, step)
        except LayoutError as e:
            raise RunDirError(f"{e}; it cannot be restored by this version") from None
        except (RunDirError, KeyboardInterrupt):
            raise
        except Exception as e:  # orbax raises many kinds; the files passed their checksums
            raise RunDirError(f"{where} cannot be restored with {self.path / CONFIG} "
                              f"({type(e).__name__}: {' '.join(str(e).split())[:100]})") from None
        finally:
            ckpt.close()
        return state, step


def load(out: Path, experiment: str | None = None) -> RunDir:
    """The run in `out` (its config.json), checked against `experiment` if given; RunDirError otherwise."""
    from hyperjax.config import ConfigError, from_dict

    out = Path(out)
    if not out.exists():
        raise RunDirError(f"{out} is not a run directory (it does not exist)")
    entries(out)
    saved = read_config(out)
    if experiment is not None and saved.get("experiment") != experiment:
        raise RunDirError(f"{out} holds a run of experiment {saved.get('experiment')!r}, not {experiment!r}")
    try:
        config = from_dict(saved).validate()
        members = Members(int(saved["seeds"]), tuple(float(x) for x in saved["lrs"]),
                          tuple(str(x) for x in saved.get("inits") or ()))
        processes = int(saved.get("processes", 1))
    except (ConfigError, KeyError, TypeError, ValueError) as e:
        raise RunDirError(f"{out / CONFIG} is not a run config this hyperjax can use: "
                          f"{' '.join(str(e).split())[:120]}") from None
    return RunDir(out, str(saved.get("experiment", "?")), config, members, processes)
