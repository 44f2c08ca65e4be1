"""Per-chunk logs: one `metrics.csv` row per chunk, and TensorBoard event files."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from hyperjax.train import METRIC_KEYS


class MetricsLog:
    def __init__(self, out: Path, seeds: int):
        self.seeds = seeds
        self.columns = (["chunk", "frames", "return_mean", "return_se"]
                        + [f"return_seed_{i}" for i in range(seeds)]
                        + list(METRIC_KEYS) + ["trials", "env_steps_per_second", "wall_seconds"])
        path = Path(out) / "metrics.csv"
        new = not path.exists()
        self._file = open(path, "a", newline="")
        self._csv = csv.writer(self._file)
        if new:
            self._csv.writerow(self.columns)
        self._tb = None
        try:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(str(Path(out) / "tensorboard"))
        except ImportError:  # optional: CSV is the record
            pass

    def write(self, *, chunk: int, frames: int, returns: np.ndarray, metrics: dict, sps: float, wall: float):
        finite = returns[np.isfinite(returns)]
        mean = float(finite.mean()) if finite.size else float("nan")
        se = float(finite.std(ddof=1) / np.sqrt(finite.size)) if finite.size > 1 else 0.0
        losses = {k: float(np.mean(metrics[k])) for k in METRIC_KEYS}
        row = [chunk, frames, f"{mean:.6g}", f"{se:.6g}", *(f"{r:.6g}" for r in returns),
               *(f"{losses[k]:.6g}" for k in METRIC_KEYS), int(np.sum(metrics["trials"])), f"{sps:.1f}",
               f"{wall:.2f}"]
        self._csv.writerow(row)
        self._file.flush()
        if self._tb is not None:
            self._tb.add_scalar("return/mean", mean, frames)
            for i, r in enumerate(returns):
                self._tb.add_scalar(f"return/seed_{i}", float(r), frames)
            for k, v in losses.items():
                self._tb.add_scalar(f"loss/{k}", v, frames)
            self._tb.add_scalar("perf/env_steps_per_second", sps, frames)

    def close(self):
        self._file.close()
        if self._tb is not None:
            self._tb.close()
