"""The `hyperjax` command: `list` experiments, `run` one."""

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
    run.add_argument("--seeds", type=_positive_int(MAX_SEEDS), default=1, help="seeds, vmapped in one compiled call")
    run.add_argument("--frames", type=_positive_int(MAX_FRAMES), default=None,
                     help="env steps per seed (default: the experiment's)")
    run.add_argument("--out", type=Path, default=None, help="run directory (default runs/EXPERIMENT)")
    run.add_argument("--set", dest="overrides", nargs="*", default=[], metavar="KEY=VALUE",
                     help="override config fields, e.g. --set lr=3e-4 num_envs=64")
    run.add_argument("--lrs", type=_lr_list, default=None, metavar="LR,LR,...",
                     help="learning rates to sweep (vmapped, crossed with seeds), e.g. 3e-3,1e-3,3e-4")
    again = run.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the run in --out from its newest intact checkpoint, with its saved config")
    again.add_argument("--overwrite", action="store_true",
                       help="replace the run in --out, once the new one has compiled; the old one is moved to "
                            "a sibling <out>.replaced-<UTC time>")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--devices", type=_positive_int(4096), default=None,
                     help="local devices to spread members or envs over (default: all)")
    rep = sub.add_parser("report", help="tables and figures of finished runs beside the paper's")
    rep.add_argument("runs", nargs="?", type=Path, default=Path("runs"), help="folder of run directories")
    rep.add_argument("--out", type=Path, default=Path("results/report"))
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
    if args.experiment not in names:
        close = difflib.get_close_matches(args.experiment, names, n=3)
        hint = f"did you mean {' or '.join(close)}?" if close else f"valid experiments: {', '.join(names)}"
        raise ConfigError(f"unknown experiment {args.experiment!r}; {hint}")
    return args.experiment


def _report(args) -> int:
    from hyperjax.report import ReportError, report

    try:
        path = report(args.runs, args.out)
    except ReportError as e:
        return _error(e)
    except OSError as e:
        return _error(f"cannot write the report to {args.out}: {e.strerror or e}")
    print(f"wrote {path} and figures in {args.out}/")
    return EXIT_OK


def _train(args, config) -> int:
    from hyperjax.config import ConfigError
    from hyperjax.runner import RunError, RunInterrupted, TrainingFailed, run

    out = args.out or Path("runs") / args.experiment
    try:
        summary = run(args.experiment, config, args.seeds, out, lrs=args.lrs, resume=args.resume,
                      overwrite=args.overwrite, progress=not args.quiet, devices=args.devices)
    except TrainingFailed as e:
        return _error(e, EXIT_FAILED)
    except (RunError, ConfigError) as e:
        return _error(e)
    except RunInterrupted as e:
        print(f"hyperjax: {e}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as e:
        return _error(f"{out}: {e.strerror or e}")
    lr_note = f" (best lr {summary['best_lr']:g})" if len(summary["lrs"]) > 1 else ""
    result = (f"return {summary['return_mean']:.2f} ± {summary['return_se']:.2f}{lr_note}"
              if math.isfinite(summary["return_mean"]) else "no return: no member finished a trial")
    print(f"{args.experiment}: {result} over {summary['seeds']} seed(s) after {summary['frames']:,} frames; "
          f"{summary['env_steps_per_second']:,.0f} env-steps/s, compile {summary['compile_seconds']:.1f} s, "
          f"wall {summary['wall_seconds']:.0f} s -> {out}/")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """The `hyperjax` command. Exit codes: 0 finished; 2 bad input or refused (nothing touched); 3 training
    failed (every member diverged); 130 interrupted by SIGINT or SIGTERM (stderr names the resume command)."""
    args = build_parser().parse_args(argv)
    from hyperjax import experiments
    from hyperjax.config import ConfigError, apply_overrides

    if args.command == "list":
        for name, cfg in sorted(experiments.registry().items()):
            print(f"{name:28s} {cfg.description}")
        return EXIT_OK
    if args.command == "report":
        return _report(args)
    try:
        config = experiments.get(_experiment(args))
        overrides = list(args.overrides)
        if args.frames is not None:
            overrides.append(f"frames={args.frames}")
        if args.resume and (overrides or args.lrs or args.seeds != 1):
            raise ConfigError("--resume continues a run with its saved config; drop --set/--frames/--seeds/--lrs")
        config = apply_overrides(config, overrides)
    except ConfigError as e:
        return _error(e)
    return _train(args, config)


if __name__ == "__main__":
    sys.exit(main())
