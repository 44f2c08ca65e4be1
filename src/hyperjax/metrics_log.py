"""Per-chunk logs: one `metrics.csv` row per chunk, and TensorBoard event files."""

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


class MetricsLog:
    """Appends rows to `out/metrics.csv`; `keep_chunks=k` (resume) first drops rows of chunks >= k.

    Losses are logged as the mean over members; `groups` ({name: its members, a slice or index list}, e.g.
    one per learning rate of a sweep) adds the mean over each group's members as columns `<loss>_<name>`."""

    def __init__(self, out: Path, labels: list[str], keep_chunks: int = 0,
                 groups: dict[str, slice | list[int]] | None = None, evaluation: bool = False):
        self.groups = groups or {}
        self.loss_columns = list(METRIC_KEYS) + [f"{k}_{g}" for g in self.groups for k in METRIC_KEYS]
        self.eval_columns = (["eval_return_mean", "eval_return_se"] + [f"eval_return_{x}" for x in labels]
                             if evaluation else [])
        self.columns = (["chunk", "frames", "return_mean", "return_se"] + [f"return_{x}" for x in labels]
                        + self.eval_columns + self.loss_columns + ["trials", "env_steps_per_second", "train_seconds"])
        path = Path(out) / "metrics.csv"
        rows = []
        if keep_chunks and path.exists():
            with open(path, newline="") as f:  # by column name: a file from an older hyperjax may lack some
                rows = [r for r in csv.DictReader(f) if int(r["chunk"]) < keep_chunks]
        self.last_train_seconds = float(rows[-1]["train_seconds"]) if rows else 0.0
        self._file = open(path, "w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(self.columns)
        self._csv.writerows([r.get(c, "nan") for c in self.columns] for r in rows)
        self._file.flush()
        self._tb = None
        try:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(str(Path(out) / "tensorboard"))
        except ImportError:  # optional: the CSV is the record
            pass
        self.labels = labels

    def write(self, *, chunk: int, frames: int, returns: np.ndarray, metrics: dict, sps: float,
              train_seconds: float, eval_returns: np.ndarray | None = None) -> float:
        """Log one chunk; returns its mean evaluation return over members where the log has evaluation
        columns, else its mean training return (NaN if there is none this chunk)."""
        mean, se = (float(x[0]) for x in curve_mean_se(returns[None]))
        evaluation = []
        if self.eval_columns:
            eval_mean, eval_se = (float(x[0]) for x in curve_mean_se(eval_returns[None]))
            evaluation = [f"{eval_mean:.6g}", f"{eval_se:.6g}", *(f"{r:.6g}" for r in eval_returns)]
        # over the members whose losses are finite: a diverged member must not turn every later row into NaN
        losses = {k: mean_se(metrics[k])[0] for k in METRIC_KEYS}
        losses.update({f"{k}_{g}": mean_se(np.asarray(metrics[k])[idx])[0]
                       for g, idx in self.groups.items() for k in METRIC_KEYS})
        self._csv.writerow([chunk, frames, f"{mean:.6g}", f"{se:.6g}", *(f"{r:.6g}" for r in returns), *evaluation,
                            *(f"{losses[c]:.6g}" for c in self.loss_columns), int(np.sum(metrics["trials"])),
                            f"{sps:.1f}", f"{train_seconds:.3f}"])
        self._file.flush()
        if self._tb is not None:  # a chunk in which no trial finished has no return: no point, rather than NaN
            if math.isfinite(mean):
                self._tb.add_scalar("return/mean", mean, frames)
            if self.eval_columns and math.isfinite(eval_mean):
                self._tb.add_scalar("eval_return/mean", eval_mean, frames)
                for label, r in zip(self.labels, eval_returns, strict=True):
                    if math.isfinite(float(r)):
                        self._tb.add_scalar(f"eval_return/{label}", float(r), frames)
            for label, r in zip(self.labels, returns, strict=True):
                if math.isfinite(float(r)):
                    self._tb.add_scalar(f"return/{label}", float(r), frames)
            for k, v in losses.items():
                if math.isfinite(v):
                    self._tb.add_scalar(f"loss/{k}", v, frames)
            self._tb.add_scalar("perf/env_steps_per_second", sps, frames)
        return eval_mean if self.eval_columns else mean

    def close(self):
        self._file.close()
        if self._tb is not None:
            self._tb.close()
