"""Per-chunk logs: one `metrics.csv` row per chunk, TensorBoard event files, and optionally Weights & Biases."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from hyperjax.train import METRIC_KEYS


def mean_se(x) -> tuple[float, float]:
    """Mean and s.e. over the finite values (NaN: members that diverged); NaN if there are none."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return math.nan, math.nan
    se = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else 0.0
    return float(np.mean(x)), se


def curve_mean_se(returns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-chunk mean and s.e. over members of `returns (C, S)`, ignoring NaN (chunks in which a member finished
    no trial: the first chunks of long MuJoCo trials); NaN where no member has a value, s.e. 0 with one."""
    finite = np.isfinite(returns)
    n = finite.sum(axis=1)
    filled = np.where(finite, returns, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, filled.sum(axis=1) / n, np.nan)
        var = np.where(finite, (returns - mean[:, None]) ** 2, 0.0).sum(axis=1) / (n - 1)
        se = np.where(n > 1, np.sqrt(var / n), 0.0)
    return mean, se


def curve_points(frames: np.ndarray, returns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frames, mean, s.e.) of the chunks in which some member finished a trial: the points a curve joins.
    With trials longer than a chunk and every env in step (Cheetah-Dir: 400-step trials, no early termination) most
    chunks have none, and a line through their NaNs would not be drawn at all."""
    mean, se = curve_mean_se(returns)
    keep = np.isfinite(mean)
    return np.asarray(frames)[keep], mean[keep], se[keep]


def finite_mean(x) -> float:
    """Mean over the finite values (a diverged member must not turn every later row into NaN)."""
    return mean_se(x)[0]


def total(x) -> float:
    return float(np.nansum(np.asarray(x, dtype=float)))


# Each logged chunk metric and how it aggregates over members; a metric the chunk lacks is logged as NaN.
AGGREGATES = {**{k: finite_mean for k in METRIC_KEYS}, "trials": total, "evals": total}


class MetricsLog:
    """Appends rows to `out/metrics.csv`; `keep_chunks=k` (resume) first drops rows of chunks >= k.

    Each metric of `AGGREGATES` is logged as its aggregate over members; `groups` ({name: its members, a slice
    or index list}, e.g. one per learning rate of a sweep) adds each one's aggregate over the group's members
    as columns `<metric>_<name>`. With `evaluation`, the evaluation return per member and its mean and s.e.
    (`eval_return_*`) follow the training return's columns, and with `success` too the fraction of evaluation
    episodes solved (`eval_success_*`); with `train_evaluation` (held-out evaluation tasks) the same evaluation
    on training tasks (`eval_train_return_*`, `eval_train_success_*`). `classes` ({"eval_success" or
    "eval_train_success": class names}, for a mixture of task classes) adds that series per class, as
    `eval_success_<class>_*` (series `eval_success:<class>`). `frames (C,)` and `series[name] (C, members)` for
    each of `returns`, `eval_returns`, `eval_success`, ... hold every logged row, kept and new. TensorBoard events
    of chunks >= `keep_chunks` are purged (tensorboard's purge_step). With `writes=False` (the processes other
    than 0 of a run over several processes) the rows are kept in memory only."""

    def __init__(self, out: Path, labels: list[str], keep_chunks: int = 0,
                 groups: dict[str, slice | list[int]] | None = None, frames_per_chunk: int = 1,
                 evaluation: bool = False, success: bool = False, train_evaluation: bool = False,
                 classes: dict[str, tuple[str, ...]] | None = None, wandb=None, writes: bool = True):
        self.groups = groups or {}
        self.labels = labels
        self.evaluation = evaluation
        # the per-member series: column prefix of each (`<prefix>_mean`, `_se`, `_<member label>`)
        self.prefixes = {"returns": "return", **({"eval_returns": "eval_return"} if evaluation else {}),
                         **({"eval_success": "eval_success"} if evaluation and success else {}),
                         **({"eval_train_returns": "eval_train_return"} if train_evaluation else {}),
                         **({"eval_train_success": "eval_train_success"} if train_evaluation and success else {})}
        self.classes = {name: tuple(names) for name, names in (classes or {}).items() if name in self.prefixes}
        self.prefixes |= {f"{name}:{c}": f"{self.prefixes[name]}_{c}" for name, names in self.classes.items()
                          for c in names}
        self.metric_columns = list(AGGREGATES) + [f"{k}_{g}" for g in self.groups for k in AGGREGATES]
        per_member = [f"{p}_{x}" for p in self.prefixes.values() for x in ("mean", "se", *labels)]
        self.columns = ["chunk", "frames", *per_member, *self.metric_columns, "env_steps_per_second", "train_seconds"]
        path = Path(out) / "metrics.csv"
        rows = []
        if keep_chunks and path.exists():
            with open(path, newline="") as f:  # by column name: a file from an older hyperjax may lack some
                rows = [r for r in csv.DictReader(f) if int(r["chunk"]) < keep_chunks]
        self.last_train_seconds = float(rows[-1]["train_seconds"]) if rows else 0.0
        self.frames = [int(r["frames"]) for r in rows]
        self.series = {name: [[float(r.get(f"{p}_{x}", "nan")) for x in labels] for r in rows]
                       for name, p in self.prefixes.items()}
        self._file = self._csv = self._tb = None
        self._wandb = wandb  # a wandb Run, or None
        if not writes:
            return
        self._file = open(path, "w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(self.columns)
        self._csv.writerows([r.get(c, "nan") for c in self.columns] for r in rows)
        self._file.flush()
        try:
            from tensorboardX import SummaryWriter

            purge = {"purge_step": keep_chunks * frames_per_chunk + 1} if keep_chunks else {}
            self._tb = SummaryWriter(str(Path(out) / "tensorboard"), **purge)
        except ImportError:  # optional: the CSV is the record
            pass

    def aggregates(self, metrics: dict) -> dict[str, float]:
        """{column: value} of every metric column for one chunk's per-member `metrics`."""
        nan = np.full(len(self.labels), np.nan)
        values = {k: agg(metrics.get(k, nan)) for k, agg in AGGREGATES.items()}
        values.update({f"{k}_{g}": agg(np.asarray(metrics.get(k, nan))[idx])
                       for g, idx in self.groups.items() for k, agg in AGGREGATES.items()})
        return values

    @property
    def returns(self) -> list:
        return self.series["returns"]

    def write(self, *, chunk: int, frames: int, returns: np.ndarray, metrics: dict, sps: float,
              train_seconds: float, **evaluation: np.ndarray) -> float:
        """Log one chunk (`evaluation`: `eval_returns=`, `eval_success=`, ... per member where the log has them);
        returns its mean over members of the evaluation return where the log has it, else of the training
        return (NaN where there is none this chunk)."""
        given = {"returns": returns, **evaluation}
        series = [(name, prefix, np.asarray(given[name], dtype=float)) for name, prefix in self.prefixes.items()]
        cells, means = [], {}
        for _, name, r in series:
            mean, se = (float(x[0]) for x in curve_mean_se(r[None]))
            means[name] = mean
            cells += [f"{mean:.6g}", f"{se:.6g}", *(f"{x:.6g}" for x in r)]
        values = self.aggregates(metrics)
        if self._csv is not None:
            self._csv.writerow([chunk, frames, *cells, *(f"{values[c]:.6g}" for c in self.metric_columns),
                                f"{sps:.1f}", f"{train_seconds:.3f}"])
            self._file.flush()
        self.frames.append(int(frames))
        for name, _, r in series:
            self.series[name].append([float(x) for x in r])
        if self._tb is not None:  # a chunk in which no trial finished has no return: no point, rather than NaN
            for _, name, r in series:
                if math.isfinite(means[name]):
                    self._tb.add_scalar(f"{name}/mean", means[name], frames)
                for label, x in zip(self.labels, r, strict=True):
                    if math.isfinite(float(x)):
                        self._tb.add_scalar(f"{name}/{label}", float(x), frames)
            for k, v in values.items():
                if math.isfinite(v):
                    self._tb.add_scalar(f"loss/{k}", v, frames)
            self._tb.add_scalar("perf/env_steps_per_second", sps, frames)
        if self._wandb is not None:  # the same scalars, finite ones only
            scalars = {f"{name}/mean": means[name] for _, name, _ in series}
            scalars |= {f"loss/{k}": v for k, v in values.items()} | {"perf/env_steps_per_second": sps}
            self._wandb.log({k: v for k, v in scalars.items() if math.isfinite(v)} | {"frames": frames, "chunk": chunk})
        return means["eval_return" if self.evaluation else "return"]

    def close(self):
        if self._file is not None:
            self._file.close()
        if self._tb is not None:
            self._tb.close()
        if self._wandb is not None:
            self._wandb.finish()
