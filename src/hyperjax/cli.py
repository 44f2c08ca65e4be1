"""The `hyperjax` command: `list` experiments, `config` one, `run` one, `eval` and `render` a trained run,
`report` finished runs."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

MAX_FRAMES = 10**12  # env steps per seed
MAX_SEEDS = 10**7  # larger counts are refused by the memory estimate before that

EXIT_OK, EXIT_USAGE, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130


def _error(message: str, code: int = EXIT_USAGE) -> int:
    print(f"hyperjax: error: {' '.join(str(message).split())}", file=sys.stderr)
    return code


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        print(f"hyperjax: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(limit: int):
    """An argparse type: a positive integer (4e6 accepted) of at most `limit`."""

    def parse(text: str) -> int:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or value != int(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
        if value > limit:
            raise argparse.ArgumentTypeError(f"must be at most {limit:.0e}, got {text!r}")
        return int(value)

    return parse


def _name_list(text: str) -> list[str]:
    names = [x.strip() for x in text.split(",") if x.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def _lr_list(text: str) -> list[float]:
    try:
        lrs = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not lrs or not all(math.isfinite(lr) and lr > 0 for lr in lrs):
        raise argparse.ArgumentTypeError(f"learning rates must be positive and finite, got {text!r}")
    labels = [f"{lr:g}" for lr in lrs]
    if len(set(labels)) < len(labels):
        repeated = sorted({x for x in labels if labels.count(x) > 1})
        raise argparse.ArgumentTypeError(f"learning rate {', '.join(repeated)} given twice in {text!r}")
    return lrs


def build_parser() -> argparse.ArgumentParser:
    from hyperjax import __version__

    parser = _Parser(prog="hyperjax", description="Hypernetworks in meta-RL: train and analyse.")
    parser.add_argument("--version", action="version", version=f"hyperjax {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="list experiments, one a line, with a description")
    run = sub.add_parser("run", help="train an experiment")
    run.add_argument("experiment", nargs="?")
    run.add_argument("--seeds", type=_positive_int(MAX_SEEDS), default=None,
                     help="seeds, vmapped in one compiled call (default 1)")
    run.add_argument("--frames", type=_positive_int(MAX_FRAMES), default=None,
                     help="env steps per seed (default: the experiment's)")
    run.add_argument("--out", type=Path, default=None, help="run directory (default runs/EXPERIMENT)")
    run.add_argument("--set", dest="overrides", nargs="*", default=[], metavar="KEY=VALUE",
                     help="override config fields, e.g. --set lr=3e-4 num_envs=64")
    run.add_argument("--lrs", type=_lr_list, default=None, metavar="LR,LR,...",
                     help="learning rates to sweep (vmapped, crossed with seeds), e.g. 3e-3,1e-3,3e-4")
    run.add_argument("--inits", type=_name_list, default=None, metavar="SCHEME,SCHEME,...",
                     help="initialisation schemes that share the architecture's parameter layout, trained together "
                          "(crossed with seeds and --lrs), e.g. kaiming,normc,orthogonal,hfi,weight,bias")
    run.add_argument("--env", default=None, metavar="NAME|MODULE:FACTORY",
                     help="the task distribution: a registered name or an importable factory (same as --set env=)")
    run.add_argument("--config", type=Path, default=None, metavar="CONFIG_JSON",
                     help="start from a run's config.json (its experiment, seeds and rates unless given here)")
    again = run.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the run in --out from its newest intact checkpoint, with its saved config")
    again.add_argument("--overwrite", action="store_true",
                       help="replace the run in --out, once the new one has compiled; the old one is moved to "
                            "a sibling <out>.replaced-<UTC time>")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--wandb", default=None, metavar="PROJECT",
                     help="also log to Weights & Biases project PROJECT (the wandb extra; WANDB_MODE=offline logs "
                          "locally)")
    run.add_argument("--devices", type=_positive_int(4096), default=None,
                     help="devices to spread members or envs over (default: all; with several processes, all "
                          "processes' devices)")
    many = run.add_argument_group("several processes (README: Several machines; SLURM and Open MPI jobs are "
                                  "detected without these)")
    many.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                      help="process 0's address, where every process of the run joins")
    many.add_argument("--num-processes", type=_positive_int(65536), default=None, metavar="N")
    many.add_argument("--process-id", type=int, default=None, metavar="I", help="this process, 0..N-1")
    many.add_argument("--join-timeout", type=_positive_int(86400), default=300, metavar="SECONDS",
                      help="how long the processes wait for each other to join (default 300)")
    conf = sub.add_parser("config", help="every config field of an experiment: key, type, value, help")
    conf.add_argument("experiment")
    ev = sub.add_parser("eval", help="evaluate a trained run's members on fresh tasks (writes RUN/eval.json)")
    ev.add_argument("run", type=Path)
    ev.add_argument("--tasks", type=_positive_int(2**20), default=16, help="fresh tasks, one whole trial each")
    ev.add_argument("--test", action="store_true", help="the task's held-out test variations (e.g. Meta-World)")
    ev.add_argument("--sample", action="store_true", help="sampled actions instead of the policy's mode")
    ev.add_argument("--seed", type=int, default=0, help="the seed the tasks are drawn from")
    ren = sub.add_parser("render", help="a video of one trial of a trained (or the initial) policy")
    ren.add_argument("run", type=Path)
    ren.add_argument("--out", type=Path, default=None, help="video file (default RUN/trial.mp4, Grid-World .gif)")
    ren.add_argument("--task", type=int, default=0,
                     help="index into the run's task set (analysis.task_set); ML10: the task class")
    ren.add_argument("--member", type=int, default=0)
    ren.add_argument("--sample", action="store_true", help="sampled actions instead of the policy's mode")
    ren.add_argument("--initial", action="store_true", help="the freshly initialised policy of the run's config")
    ren.add_argument("--seed", type=int, default=0)
    rep = sub.add_parser("report", help="tables and figures of finished runs beside the paper's")
    rep.add_argument("runs", nargs="?", type=Path, default=Path("runs"), help="folder of run directories")
    rep.add_argument("--out", type=Path, default=None, help="where the tables and figures go (default: RUNS/report)")
    return parser


def _experiment(args) -> str:
    """The experiment named by `args` (an experiment name given after `--set` is taken from its values);
    ConfigError with the closest names for an unknown one."""
    import difflib

    from hyperjax import experiments
    from hyperjax.config import ConfigError

    names = sorted(experiments.registry())
    if args.experiment is None:
        stray = [x for x in args.overrides if "=" not in x]
        if not stray:
            raise ConfigError("the run command needs an experiment name (see: hyperjax list)")
        args.experiment = stray[0]
        args.overrides.remove(stray[0])
    if args.experiment.partition("+")[0] not in names:  # `experiment+preset`: experiments.get checks the preset
        close = difflib.get_close_matches(args.experiment, names, n=3)
        hint = f"did you mean {' or '.join(close)}?" if close else f"valid experiments: {', '.join(names)}"
        raise ConfigError(f"unknown experiment {args.experiment!r}; {hint}")
    return args.experiment


def _report(args) -> int:
    from hyperjax.report import ReportError, report

    args.out = args.out or args.runs / "report"  # beside the runs it reports: two folders' reports never collide
    try:
        path = report(args.runs, args.out)
    except ReportError as e:
        return _error(e)
    except OSError as e:
        return _error(f"cannot write the report to {args.out}: {e.strerror or e}")
    print(f"wrote {path} and figures in {args.out}/")
    return EXIT_OK


def _train(args, config) -> int:
    from hyperjax import distributed
    from hyperjax.config import ConfigError
    from hyperjax.runner import PeerLost, RunError, RunInterrupted, TrainingFailed, run

    out = args.out or Path("runs") / args.experiment
    try:
        summary = run(args.experiment, config, args.seeds, out, lrs=args.lrs, resume=args.resume,
                      overwrite=args.overwrite, progress=not args.quiet, devices=args.devices, inits=args.inits,
                      wandb=args.wandb)
    except TrainingFailed as e:
        return _error(e, EXIT_FAILED)
    except (RunError, ConfigError) as e:
        return _error(e)
    except RunInterrupted as e:
        print(f"hyperjax: {e}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except PeerLost as e:
        print(f"hyperjax: {e}", file=sys.stderr)
        distributed.exit_now(distributed.EXIT_LOST)
    except OSError as e:
        return _error(f"{out}: {e.strerror or e}")
    if not distributed.is_writer():  # process 0 reports the run
        return EXIT_OK
    lr_note = f" (best lr {summary['best_lr']:g})" if len(summary["lrs"]) > 1 else ""
    if "per_init" in summary:
        result = "return " + ", ".join(f"{init} {c['return_mean']:.2f} ± {c['return_se']:.2f}"
                                       for init, c in summary["per_init"].items())
    elif math.isfinite(summary["return_mean"]):
        result = f"return {summary['return_mean']:.2f} ± {summary['return_se']:.2f}{lr_note}"
    else:
        result = "no return: no member finished a trial"
    scheme = f" ({summary['inits'][0]})" if len(summary.get("inits") or []) == 1 else ""  # one --inits scheme
    print(f"{args.experiment}{scheme}: {result} over {summary['seeds']} seed(s) after {summary['frames']:,} frames; "
          f"{summary['env_steps_per_second']:,.0f} env-steps/s, compile {summary['compile_seconds']:.1f} s, "
          f"wall {summary['wall_seconds']:.0f} s -> {out}/")
    return EXIT_OK


def _config(args) -> int:
    from hyperjax import experiments
    from hyperjax.config import ConfigError, describe

    try:
        config = experiments.get(args.experiment)
    except ConfigError as e:
        return _error(e)
    rows = describe(config)
    width = max(len(r["key"]) for r in rows)
    print(f"{args.experiment}: {config.description}")
    for r in rows:
        changed = "" if r["value"] == r["default"] else f"  (default {r['default']!r})"
        print(f"  {r['key']:{width}s}  {r['type']:5s}  {r['value']!r:>14}  {r['help']}{changed}")
    print("set any of them with --set KEY=VALUE (flat, e.g. lr=3e-4, or dotted, e.g. ppo.lr=3e-4)")
    return EXIT_OK


def _load(path: Path):
    from hyperjax.analysis import AnalysisError, load_run

    try:
        return load_run(path)
    except AnalysisError as e:
        raise SystemExit(_error(e)) from None


def _eval(args) -> int:
    from hyperjax.playback import PlaybackError, eval_table, evaluate_run, write_eval

    run = _load(args.run)
    try:
        result = evaluate_run(run, tasks=args.tasks, greedy=not args.sample, seed=args.seed, test=args.test)
    except PlaybackError as e:
        return _error(e)
    print(eval_table(result))
    try:
        print(f"wrote {write_eval(result, run.path / 'eval.json')}")
    except OSError as e:
        return _error(f"cannot write {run.path / 'eval.json'}: {e.strerror or e}")
    return EXIT_OK


def _render(args) -> int:
    from hyperjax import render  # before mujoco is imported: it chooses the offscreen OpenGL backend
    from hyperjax.playback import PlaybackError, render_run

    run = _load(args.run)
    out = args.out or run.path / ("trial.gif" if run.config.env == "grid_world" else "trial.mp4")
    try:
        path, frames, trial_return = render_run(run, out, member=args.member, task=args.task,
                                                greedy=not args.sample, seed=args.seed, initial=args.initial)
    except (PlaybackError, render.RenderError) as e:
        return _error(e)
    print(f"wrote {path}: {frames} frames, one trial, return {trial_return:.2f}")
    return EXIT_OK


def _run_config(args):
    """The config, and the run's experiment, seeds, rates and schemes, that `run` trains: the experiment's, or
    a saved config.json's (`--config`), with --env, --frames and --set applied."""
    from hyperjax import experiments
    from hyperjax.config import ConfigError, apply_overrides, from_dict

    saved = {}
    if args.config is not None:
        from hyperjax.rundir import RunDirError, read_json

        try:
            saved = read_json(args.config)
        except RunDirError as e:
            raise ConfigError(str(e)) from None
        args.experiment = args.experiment or saved.get("experiment")
        config = from_dict(saved)
    else:
        config = experiments.get(_experiment(args))
    overrides = list(args.overrides)
    if args.env is not None:
        overrides.append(f"env={args.env}")
    if args.frames is not None:
        overrides.append(f"frames={args.frames}")
    if args.resume and (overrides or args.lrs or args.inits or args.config or args.seeds is not None):
        raise ConfigError("--resume continues a run with its saved config; drop --set/--env/--frames/--seeds/"
                          "--lrs/--inits/--config")
    args.seeds = args.seeds or int(saved.get("seeds", 1))
    args.lrs = args.lrs or saved.get("lrs") or None
    args.inits = args.inits or saved.get("inits") or None
    if args.inits:
        from hyperjax.train import check_inits

        check_inits(config, tuple(args.inits))
    return apply_overrides(config, overrides)


def _cpu_hint(args, config) -> None:
    """One line where an MJX experiment at a GPU-sized budget is about to run on a CPU."""
    import jax

    if jax.default_backend() == "cpu" and config.env != "grid_world" and ":" not in config.env \
            and config.frames > 10**6 and not args.resume:
        print(f"hyperjax: note: {args.experiment} is sized for a GPU ({config.frames:.2g} frames per seed, "
              f"{config.num_envs} envs); on this CPU a check that runs in minutes is: hyperjax run "
              f"{args.experiment} --frames {8 * config.steps_per_update}", file=sys.stderr)


def _distributed(args, argv: list[str] | None) -> int | None:
    """For a run over several processes: supervise this process's training as a child (the exit code), or,
    as that child, join the others and go on (None); None for a single-process run."""
    import os
    import tempfile

    from hyperjax import distributed

    try:
        cluster = distributed.cluster(args.coordinator, args.num_processes, args.process_id)
    except distributed.DistributedError as e:
        return _error(e)
    if cluster is None:
        return None
    if os.environ.get(distributed.CHILD_ENV) != "1":
        name = f"hyperjax_{os.getpid()}_process{cluster.process_id if cluster.process_id is not None else 'x'}.log"
        argv = sys.argv[1:] if argv is None else argv
        return distributed.supervise(argv, cluster, os.path.join(tempfile.gettempdir(), name), args.join_timeout)
    distributed.join(cluster, args.join_timeout)
    return None


def main(argv: list[str] | None = None) -> int:
    """The `hyperjax` command. Exit codes: 0 finished; 2 bad input or refused (nothing touched); 3 training
    failed (every member diverged); 4 a peer process of a run over several processes was lost; 130 interrupted
    by SIGINT or SIGTERM (stderr names the resume command)."""
    args = build_parser().parse_args(argv)
    from hyperjax import experiments
    from hyperjax.config import ConfigError

    commands = {"report": _report, "config": _config, "eval": _eval, "render": _render}
    if args.command == "list":
        for name, cfg in sorted(experiments.registry().items()):
            print(f"{name:28s} {cfg.description}")
        print(f"presets (EXPERIMENT+PRESET): {', '.join(sorted(experiments.presets()))}")
        return EXIT_OK
    if args.command in commands:
        try:
            return commands[args.command](args)
        except SystemExit as e:
            return int(e.code)
    code = _distributed(args, argv)
    if code is not None:
        return code
    try:
        config = _run_config(args)
    except ConfigError as e:
        return _error(e)
    if not args.experiment:
        return _error("the run command needs an experiment name (see: hyperjax list)")
    if args.wandb:
        import importlib.util

        if importlib.util.find_spec("wandb") is None:
            return _error("--wandb needs the wandb package: pip install -e '.[wandb]'")
    _cpu_hint(args, config)
    return _train(args, config)


if __name__ == "__main__":
    sys.exit(main())
