"""Turn finished runs into the paper's tables and figures, ours beside the paper's.

    hyperjax report [RUNS_DIR] [--out DIR]   (default DIR: RUNS_DIR/report)

reads every run directory under RUNS_DIR (a folder with `summary.json`, `metrics.csv` and
`config.json`), names each by experiment (`<env>_<method>`), and writes

* `table1.md` / `table1.png`: mean ± s.e. over seeds of the paper's metric (last 1% of
  training), ours beside the paper's Table 1 (of a method's learning rates, the best by that metric);
  in each column the best method and every method
  not significantly different from it (two-tailed t-test, p = 0.05, scipy) are bold; seeds that
  diverged (non-finite loss or parameters) are counted in the cell and left out of mean and test;
* `curves.png`: learning curves, one panel per environment, mean with a 68% band (± s.e.);
* `scaling.png`: return vs base size and vs total parameters, where runs of several base sizes
  exist;
* `table2.md`: Meta-World's meta-test success beside the paper's, where such runs exist (of a method's
  learning rates, the best on the training tasks, as the paper chose on ML10), and ML10's success per
  test and training class;
* `claims.md`: the paper's claims held or not on these runs, with p-values (claims.py).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats

from hyperjax.metrics_log import curve_points, mean_se

# Table 1 of the paper (mean, s.e. over 5 seeds); SPEC section 5.
PAPER_TABLE1 = {
    "standard": {"grid": (35.5, 0.4), "cheetah_dir": (2104, 87), "walker": (1828, 38), "ant_dir": (1167, 16),
                 "humanoid_dir": (1842, 233)},
    "kaiming": {"grid": (32.1, 1.2), "cheetah_dir": (378, 169), "walker": (331, 37), "ant_dir": (253, 86),
                "humanoid_dir": (266, 23)},
    "normc": {"grid": (32.2, 0.5), "cheetah_dir": (356, 134), "walker": (357, 60), "ant_dir": (264, 106),
              "humanoid_dir": (249, 18)},
    "orthogonal": {"grid": (34.9, 0.5), "cheetah_dir": (1379, 310), "walker": (1687, 98), "ant_dir": (1127, 93),
                   "humanoid_dir": (1126, 76)},
    "hfi": {"grid": (36.8, 0.2), "cheetah_dir": (2218, 80), "walker": (1618, 130), "ant_dir": (1370, 9),
            "humanoid_dir": (1323, 57)},
    "weight": {"grid": (36.1, 0.5), "cheetah_dir": (2066, 119), "walker": (1748, 57), "ant_dir": (1346, 7),
               "humanoid_dir": (1048, 21)},
    "bias": {"grid": (36.7, 0.2), "cheetah_dir": (2300, 32), "walker": (1994, 67), "ant_dir": (1328, 23),
             "humanoid_dir": (1678, 162)},
}
METHOD_NAMES = {"standard": "Standard", "kaiming": "HN Kaiming", "normc": "HN Normc", "orthogonal": "HN Orthogonal",
                "hfi": "HN HFI", "weight": "HN Weight-HyperInit", "bias": "HN Bias-HyperInit",
                "film_normc": "FiLM Normc", "film_bias": "FiLM Bias-HyperInit", "weight_bias": "HN Weight+Bias",
                "rl2_standard": "RL2 Standard", "rl2_hfi": "RL2 HN HFI", "rl2_bias": "RL2 HN Bias-HyperInit"}
ENVS = ("grid", "cheetah_dir", "walker", "ant_dir", "humanoid_dir")
# Table 2 of the paper: Meta-World meta-test success % (mean, s.e.; ML1 Pick-Place 10 seeds, ML10 3 seeds, VariBAD
# and RL2); SPEC section 5
PAPER_TABLE2 = {"ml1_pick_place": {"standard": (4.4, 2.4), "film_normc": (5.5, 4.8), "film_bias": (34.2, 15.9),
                                   "hfi": (25.5, 14.5), "bias": (42.9, 16.3)},
                "ml10": {"standard": (10.2, 3.0), "hfi": (28.4, 6.0), "bias": (23.9, 6.2), "rl2_standard": (7.2, 5.0),
                         "rl2_hfi": (7.1, 2.4), "rl2_bias": (14.2, 7.2)}}
TABLE2_TITLES = {"ml1_pick_place": "ML1 Pick-Place", "ml10": "ML10"}
ENV_TITLES = {"grid": "Grid-World", "cheetah_dir": "Cheetah-Dir", "walker": "Walker", "ant_dir": "Ant-Dir",
              "humanoid_dir": "Humanoid-Dir"}


@dataclass
class Run:
    path: Path
    experiment: str
    env: str
    method: str
    config: dict
    summary: dict
    frames: np.ndarray  # (C,)
    returns: np.ndarray  # (C, seeds): the evaluation returns where the run evaluated, else the training returns
    per_seed: np.ndarray  # (seeds,) the metric per seed; NaN for a seed that diverged
    success: np.ndarray | None = None  # (seeds,) fraction of evaluation episodes solved, where the task has it
    train_success: np.ndarray | None = None  # (seeds,) the same on training tasks, where evaluation was held out
    lr: float | None = None  # the policy learning rate of these seeds
    rates: int = 1  # learning rates its table cell chose among (`pick`)

    def cell(self, bold: bool) -> str:
        """`mean ± s.e.` over the seeds that did not diverge, saying how many did."""
        per_seed = self.per_seed
        n, alive = len(per_seed), int(np.isfinite(per_seed).sum())
        if not alive:
            return f"diverged ({n}/{n} seeds)"
        return _fmt(*mean_se(per_seed), bold) + (f" ({n - alive}/{n} diverged)" if alive < n else "")


# the size study's pair at (about) equal total parameters: the XXL standard policy has as many as the XL hypernetwork
EQUAL_PARAMETERS = (("bias", "XL"), ("standard", "XXL"))


def split_name(experiment: str) -> tuple[str, str] | None:
    """'cheetah_dir_film_bias' -> ('cheetah_dir', 'film_bias'); a size-study name
    'size_walker_bias_XL_h16' -> ('walker', 'bias_h16') (its base size is in its config); None if no known
    env prefix."""
    if experiment.startswith("size_"):
        parts = split_name(experiment[len("size_"):])
        if parts is None:
            return None
        env, rest = parts
        method, _, tail = rest.partition("_")  # <arch>_<size>[_h<width>]
        width = tail.partition("_")[2]
        return env, method + (f"_{width}" if width else "")
    for env in sorted((*ENVS, *PAPER_TABLE2), key=len, reverse=True):
        if experiment.startswith(env + "_"):
            return env, experiment[len(env) + 1:]
    return None


class ReportError(RuntimeError):
    """A report that cannot be made; the message is one line for the user."""


def load_run(d: Path) -> list[Run]:
    """The finished run in directory `d`, one `Run` per method and learning rate: a run of several
    initialisation schemes (`--inits`) or rates (`--lrs`) gives one per (scheme, rate). Its metric and curves
    are the evaluation returns where it evaluated (the paper's metric), else the training returns. [] for an
    experiment outside the tables' naming; RunDirError (one line) if its files are unreadable."""
    from hyperjax.rundir import RunDirError, read_config, read_json, read_metrics

    summary = read_json(d / "summary.json")
    try:
        parts = split_name(summary["experiment"])
        if parts is None:
            return []
        per_member = {str(k): float(x) for k, x in summary["return_per_member"].items()}
        lrs = [float(x) for x in summary.get("lrs") or []] or [None]
        float(summary["frames"])
    except (AttributeError, KeyError, TypeError, ValueError):
        raise RunDirError(f"{d / 'summary.json'} is not a run summary (missing or ill-typed fields)") from None
    frames, returns, labels = read_metrics(d, prefix="eval_return_")
    if not returns.shape[1]:
        frames, returns, labels = read_metrics(d)
    if set(labels) != set(per_member):
        raise RunDirError(f"{d}: metrics.csv's members ({', '.join(labels)}) are not summary.json's")
    config, inits = read_config(d), summary.get("inits") or []
    success, on_train = summary.get("success_per_member"), summary.get("train_tasks_success_per_member")

    def per_seed(values, mine):
        return np.asarray([values[labels[i]] for i in mine], float) if values else None

    runs = []
    for init in inits if len(inits) > 1 else [None]:
        for lr in lrs:
            cell = "_".join(([init] if init else []) + ([f"lr{lr:g}"] if len(lrs) > 1 else []))  # Members.cell_name
            mine = [i for i, label in enumerate(labels) if label.startswith(f"{cell}_seed_" if cell else "seed_")]
            scheme = init or (inits[0] if inits else None)  # a one-scheme run's members are seed_<i> alone
            method = parts[1] if scheme is None else {"film": f"film_{scheme}", "standard": f"standard_{scheme}"}.get(
                config.get("architecture"), scheme)
            rate = lr if lr is not None else config.get("lr")
            runs.append(Run(d, f"{parts[0]}_{method}", parts[0], method, dict(config, init=scheme or config.get("init"),
                            lr=rate), summary, frames, returns[:, mine],
                            np.asarray([per_member[labels[i]] for i in mine]), per_seed(success, mine),
                            per_seed(on_train, mine), rate))
    return runs


def load_runs(root: Path, warn=None) -> list[Run]:
    """Every finished run under `root` with a Table 1 name; a run whose files are unreadable is skipped, with
    a one-line `warn` (default: stderr)."""
    from hyperjax.rundir import RunDirError

    warn = warn or (lambda message: print(f"hyperjax: warning: {message}", file=sys.stderr))
    runs = []
    for summary_file in sorted(Path(root).rglob("summary.json")):
        try:
            run = load_run(summary_file.parent)
        except (RunDirError, FileNotFoundError) as e:
            warn(f"skipped {summary_file.parent}: {e}")
            continue
        runs += run
    return runs


def bold_set(samples: dict[str, np.ndarray], p: float = 0.05) -> set[str]:
    """The best method by mean, and every method a two-tailed t-test cannot tell apart from it (over the seeds
    that did not diverge; a method whose every seed diverged is never bold)."""
    samples = {k: x[np.isfinite(x)] for k, x in samples.items() if np.isfinite(x).any()}  # diverged seeds: none
    if not samples:
        return set()
    best = max(samples, key=lambda k: np.mean(samples[k]))
    keep = {best}
    for k, x in samples.items():
        if k == best:
            continue
        if len(x) < 2 or len(samples[best]) < 2:
            continue  # no variance estimate: cannot claim a tie
        if stats.ttest_ind(samples[best], x).pvalue >= p:
            keep.add(k)
    return keep


def _mean(x: np.ndarray | None) -> float:
    x = np.asarray(x if x is not None else [], float)
    return float(np.mean(x[np.isfinite(x)])) if np.isfinite(x).any() else -np.inf


def pick(runs: list[Run], key, score) -> dict:
    """{key(run): run} with one run per key: of a key's learning rates the one that scores best (`score(run)`,
    higher is better), of runs at one rate the last read; its `rates` says how many rates competed."""
    by_rate: dict = {}
    for r in runs:
        by_rate.setdefault(key(r), {})[r.lr] = r
    return {k: replace(max(rates.values(), key=score), rates=len(rates)) for k, rates in by_rate.items()}


def _lr_note(run: Run) -> str:
    return f" (lr {run.lr:g})" if run.rates > 1 else ""


def _fmt(mean: float, se: float, bold: bool = False) -> str:
    digits = 1 if abs(mean) < 100 else 0
    s = f"{mean:.{digits}f} ± {se:.{digits}f}"
    return f"**{s}**" if bold else s


def _registered_size(run: Run) -> str | None:
    from hyperjax import experiments
    from hyperjax.config import ConfigError

    try:
        return experiments.get(run.experiment).base_size
    except ConfigError:  # an experiment no longer registered
        return None


def table1(runs: list[Run]) -> tuple[str, list[str], list[str], dict]:
    """Markdown of Table 1 (ours | paper per env); returns (markdown, methods, envs, cells).

    Where an experiment ran at several base sizes (the scaling study), its cell is the run at the
    experiment's own base size."""
    envs = [e for e in ENVS if any(r.env == e for r in runs)]
    methods = [m for m in METHOD_NAMES if any(r.method == m for r in runs)]
    registered = {(r.method, r.env) for r in runs if r.config.get("base_size") == _registered_size(r)}
    cells: dict[tuple[str, str], Run] = pick(
        [r for r in runs if (r.method, r.env) not in registered or r.config.get("base_size") == _registered_size(r)],
        lambda r: (r.method, r.env), lambda r: _mean(r.per_seed))
    bolds = {e: bold_set({m: cells[(m, e)].per_seed for m in methods if (m, e) in cells}) for e in envs}
    header = "| method | " + " | ".join(f"{ENV_TITLES[e]} (ours) | {ENV_TITLES[e]} (paper)" for e in envs) + " |"
    lines = [header, "|---|" + "---|---|" * len(envs)]
    for m in methods:
        row = [METHOD_NAMES[m]]
        for e in envs:
            r = cells.get((m, e))
            row.append(r.cell(m in bolds[e]) + _lr_note(r) if r else "")
            paper = PAPER_TABLE1.get(m, {}).get(e)
            row.append(_fmt(*paper) if paper else "")
        lines.append("| " + " | ".join(row) + " |")
    notes = []
    for e in envs:
        rs = [cells[(m, e)] for m in methods if (m, e) in cells]
        stopped = [r for r in rs if "stopped" in r.summary]  # every seed diverged: the run ended early
        frames = sorted({int(r.summary["frames"]) for r in rs if r not in stopped} or
                        {int(r.summary["frames"]) for r in rs})
        seeds = sorted({len(r.per_seed) for r in rs})
        devices = sorted({r.summary.get("device", "?") for r in rs})
        ended = "".join(f"; {METHOD_NAMES[r.method]} stopped after {int(r.summary['frames']):,} frames "
                        "(every seed diverged)" for r in stopped)
        notes.append(f"* {ENV_TITLES[e]}: {', '.join(f'{f:,}' for f in frames)} frames, "
                     f"{'/'.join(map(str, seeds))} seeds, on {', '.join(devices)}{ended}.")
    md = "\n".join(lines) + "\n\nMean ± s.e. over seeds of the mean evaluation trial return (the policy's mode on " \
        "fresh tasks; the training return for runs without evaluation) over the last 1% of training " \
        "(over the seeds that did not diverge: a non-finite loss or parameters ends a seed). " \
        "Bold: best, or not significantly different from the best (two-tailed t-test, p = 0.05). Where a method " \
        "ran at several learning rates, its cell is the best rate's by this metric (the rate in brackets).\n\n" + \
        "\n".join(notes) + "\n"
    return md, methods, envs, cells


def plot_table(md_rows: list[list[str]], out: Path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2 + 1.7 * len(md_rows[0]), 0.5 + 0.4 * len(md_rows)))
    ax.axis("off")
    cells = [[c.replace("**", "") for c in row] for row in md_rows[1:]]
    table = ax.table(cellText=cells, colLabels=md_rows[0], loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    for i, row in enumerate(md_rows[1:], start=1):
        for j, c in enumerate(row):
            if c.startswith("**"):
                table[i, j].set_text_props(fontweight="bold")
    fig.tight_layout()
    fig.savefig(out, dpi=150)
    plt.close(fig)


def curves_figure(runs: list[Run], envs: list[str]):
    """Learning curves, a panel per env; a method keeps one colour in every panel and one legend entry."""
    import matplotlib.pyplot as plt

    order = {m: i for i, m in enumerate(METHOD_NAMES)}
    methods = sorted({r.method for r in runs}, key=lambda m: order.get(m, len(order)))
    cmap = plt.get_cmap("tab10" if len(methods) <= 10 else "tab20")
    colour = {m: cmap(i) for i, m in enumerate(methods)}
    fig, axes = plt.subplots(1, len(envs), figsize=(4.5 * len(envs), 3.6), squeeze=False)
    handles = {}
    for ax, e in zip(axes[0], envs, strict=True):
        for r in sorted((r for r in runs if r.env == e), key=lambda r: methods.index(r.method)):
            x, mean, se = curve_points(r.frames, r.returns)
            if not len(x):  # no trial finished (e.g. every seed diverged at once): nothing to draw
                continue
            label = METHOD_NAMES.get(r.method, r.method)
            (handles[label],) = ax.plot(x, mean, color=colour[r.method], label=label)
            if r.returns.shape[1] > 1:
                ax.fill_between(x, mean - se, mean + se, alpha=0.2, color=colour[r.method])
        ax.set_title(ENV_TITLES[e])
        ax.set_xlabel("frames")
        ax.set_ylabel("trial return")
        ax.grid(alpha=0.3)
    if handles:
        axes[0][-1].legend(handles.values(), handles.keys(), fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def plot_curves(runs: list[Run], envs: list[str], out: Path) -> None:
    import matplotlib.pyplot as plt

    fig = curves_figure(runs, envs)
    fig.savefig(out, dpi=130)
    plt.close(fig)


def scaling_points(runs: list[Run]) -> dict[str, dict[str, list[tuple[str, int, float, float]]]]:
    """{env: {method: [(base size, total policy parameters, mean, s.e.), ...]}} for every (env, method)
    that ran at two or more base sizes, ordered by size."""
    from hyperjax.agent import latent_size
    from hyperjax.config import BASE_SIZE_NAMES, EncoderConfig, from_dict
    from hyperjax.networks.counts import parameter_counts
    from hyperjax.train import make_trial

    groups: dict[tuple[str, str], dict[str, Run]] = {}
    for r in runs:
        groups.setdefault((r.env, r.method), {})[r.config.get("base_size")] = r
    points: dict[str, dict[str, list]] = {}
    for (env, method), by_size in groups.items():
        if len(by_size) < 2:
            continue
        rows = []
        for size in sorted(by_size, key=BASE_SIZE_NAMES.index):
            r = by_size[size]
            config = from_dict(r.config)
            trial = make_trial(config)
            total = parameter_counts(config, trial.obs_dim, trial.action_dim, discrete=trial.discrete,
                                     latent_input_dim=latent_size(EncoderConfig.of(config)))["total"]
            rows.append((size, total, *mean_se(r.per_seed)))
        points.setdefault(env, {})[method] = rows
    return points


def plot_scaling(points: dict, out: Path) -> None:
    """Return vs base size and vs total policy parameters, a row of two panels per environment."""
    import matplotlib.pyplot as plt

    from hyperjax.config import BASE_SIZE_NAMES

    fig, axes = plt.subplots(len(points), 2, figsize=(9, 3.4 * len(points)), squeeze=False)
    for (ax_size, ax_params), (env, by_method) in zip(axes, points.items(), strict=True):
        for method, rows in by_method.items():
            sizes, totals, means, ses = zip(*rows, strict=True)
            label = METHOD_NAMES.get(method, method)
            x = [BASE_SIZE_NAMES.index(s) for s in sizes]
            ax_size.errorbar(x, means, yerr=ses, marker="o", capsize=3, label=label)
            ax_params.errorbar(totals, means, yerr=ses, marker="o", capsize=3, label=label)
        ax_size.set_xticks(range(len(BASE_SIZE_NAMES)), BASE_SIZE_NAMES)
        ax_size.set_xlabel("base network size")
        ax_params.set_xscale("log")
        ax_params.set_xlabel("total policy parameters")
        for ax in (ax_size, ax_params):
            ax.set_title(ENV_TITLES[env])
            ax.set_ylabel("return (last 1%)")
            ax.grid(alpha=0.3)
        ax_params.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)


def table2_cells(runs: list[Run]) -> dict[tuple[str, str], Run]:
    """{(method, env): run} of the Meta-World runs; of several learning rates, the one with the best
    train-task success (the paper's choice on ML10), or test success where a rate has no train-task figure."""
    return pick([r for r in runs if r.success is not None and r.env in PAPER_TABLE2], lambda r: (r.method, r.env),
                lambda r: _mean(r.train_success if r.train_success is not None else r.success))


def table2(cells: dict[tuple[str, str], Run]) -> str | None:
    """Markdown of Table 2 (meta-test success %, ours | paper) for the Meta-World runs (`table2_cells`); None if
    there are none."""
    envs = [e for e in PAPER_TABLE2 if any(env == e for _, env in cells)]
    if not envs:
        return None
    methods = [m for m in METHOD_NAMES if any((m, e) in cells for e in envs)]
    lines = ["| method | " + " | ".join(f"{TABLE2_TITLES[e]} (ours) | {TABLE2_TITLES[e]} (paper)" for e in envs) + " |",
             "|---|" + "---|---|" * len(envs)]
    bolds = {e: bold_set({m: 100 * cells[(m, e)].success for m in methods if (m, e) in cells}) for e in envs}
    for m in methods:
        row = [METHOD_NAMES[m]]
        for e in envs:
            r = cells.get((m, e))
            row.append(_fmt(*mean_se(100 * r.success), m in bolds[e]) + _lr_note(r) if r else "")
            paper = PAPER_TABLE2[e].get(m)
            row.append(_fmt(*paper) if paper else "")
        lines.append("| " + " | ".join(row) + " |")
    window = {e: sorted({float(r.summary.get("metric_window", 0.01)) for (_, env), r in cells.items() if env == e})
              for e in envs}
    windows = ", ".join(f"{TABLE2_TITLES[e]} {100 * w:g}%" for e in envs for w in window[e])
    return "\n".join(lines) + ("\n\nMeta-test success %: mean ± s.e. over seeds of the fraction of evaluation "
                               "episodes (10 per trial, held-out test tasks) in which the task was solved at some "
                               f"step, over the last part of training ({windows}). Bold: best, or not significantly "
                               "different from the best (two-tailed t-test, p = 0.05). Where a method ran at several "
                               "learning rates, its cell is the rate (in brackets) with the best success on the "
                               "training tasks, as the paper chose.\n")


def class_tables(cells: dict[tuple[str, str], Run]) -> str:
    """Markdown of ML10's success % per task class, one table for the held-out test classes and one for the
    training classes, of the runs in Table 2's ML10 column whose summaries have them (`success_per_class`,
    `train_tasks_success_per_class`: each run's rate of its Table 2 cell); "" if none has."""
    parts = []
    for key, what in (("success_per_class", "held-out test classes"),
                      ("train_tasks_success_per_class", "training classes")):
        rows = {m: cells[(m, "ml10")].summary.get(key) for m in METHOD_NAMES if (m, "ml10") in cells}
        rows = {m: per_class for m, per_class in rows.items() if per_class}
        if not rows:
            continue
        classes = list(dict.fromkeys(c for per_class in rows.values() for c in per_class))
        lines = [f"\n## ML10 success % per class: {what}\n", "| method | " + " | ".join(classes) + " |",
                 "|---|" + "---|" * len(classes)]
        for m, per_class in rows.items():
            row = [_fmt(100 * per_class[c][0], 100 * per_class[c][1]) if c in per_class else "" for c in classes]
            lines.append("| " + " | ".join([METHOD_NAMES[m], *row]) + " |")
        parts.append("\n".join(lines) + "\n")
    if parts:
        parts.append("\nMean ± s.e. over seeds, over the same part of training as the table above.\n")
    return "".join(parts)


def write_claims(out: Path, samples: dict) -> None:
    """`claims.md`: the paper's claims judged on `samples` ({table: {(method, env): per-seed metric}}), where
    some claim's two methods ran."""
    from hyperjax import claims

    results = claims.verdicts(samples)
    if results:
        (out / "claims.md").write_text("# The paper's claims on these runs\n\n" + claims.markdown(
            results, METHOD_NAMES, {**ENV_TITLES, **TABLE2_TITLES}))


def report(root: Path, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    root, out = Path(root), Path(out)
    if not root.is_dir():
        raise ReportError(f"{root} is not a folder of run directories")
    if out.exists() and not out.is_dir():
        raise ReportError(f"--out {out} is a file, not a folder")
    if not any(root.rglob("summary.json")):
        raise ReportError(f"no finished runs (summary.json) under {root}")
    runs = load_runs(root)
    meta_world = table2_cells(runs)
    md2 = table2(meta_world)
    success = {key: 100 * r.success for key, r in meta_world.items()}
    if md2:
        out.mkdir(parents=True, exist_ok=True)
        (out / "table2.md").write_text("# Table 2: Meta-World, ours beside the paper\n\n" + md2
                                       + class_tables(meta_world))
    runs = [r for r in runs if r.env in ENVS]
    if not runs and md2:
        write_claims(out, {2: success})
        return out / "table2.md"
    if not any(r.method in METHOD_NAMES for r in runs):
        raise ReportError(f"no Table 1 experiments (<env>_<method>, one learning rate) among the finished runs "
                          f"under {root}")
    out.mkdir(parents=True, exist_ok=True)
    md, methods, envs, cells = table1(runs)
    (out / "table1.md").write_text("# Table 1: ours beside the paper\n\n" + md)
    size_runs = [r for r in runs if str(r.summary.get("experiment", "")).startswith("size_")]
    sizes = {(r.method, f"{ENV_TITLES[r.env]}, base {r.config.get('base_size')}"): r.per_seed for r in size_runs}
    equal_params = {(r.method, f"{ENV_TITLES[r.env]}, HN at XL against Standard at XXL"): r.per_seed
                    for r in size_runs if (r.method, r.config.get("base_size")) in EQUAL_PARAMETERS}
    write_claims(out, {1: {key: r.per_seed for key, r in cells.items()}, 2: success, 3: sizes, 4: equal_params})
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in md.split("\n\n")[0].splitlines()]
    plot_table([rows[0]] + rows[2:], out / "table1.png")
    plot_curves(list(cells.values()), envs, out / "curves.png")
    points = scaling_points(runs)
    if points:
        plot_scaling(points, out / "scaling.png")
    return out / "table1.md"
