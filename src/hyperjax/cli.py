"""The `hyperjax` command: `list` experiments, `run` one."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        print(f"hyperjax: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(text: str) -> int:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value != int(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return int(value)


def _lr_list(text: str) -> list[float]:
    try:
        lrs = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not lrs or any(lr <= 0 for lr in lrs):
        raise argparse.ArgumentTypeError(f"learning rates must be positive, got {text!r}")
    return lrs


def _name_list(text: str) -> list[str]:
    names = [x.strip() for x in text.split(",") if x.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hyperjax", description="Hypernetworks in meta-RL: train and analyse.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="list experiments, one a line, with a description")
    run = sub.add_parser("run", help="train an experiment")
    run.add_argument("experiment")
    run.add_argument("--seeds", type=_positive_int, default=1, help="seeds, vmapped in one compiled call")
    run.add_argument("--frames", type=_positive_int, default=None,
                     help="env steps per seed (default: the experiment's)")
    run.add_argument("--out", type=Path, default=None, help="run directory (default runs/EXPERIMENT)")
    run.add_argument("--set", dest="overrides", nargs="*", default=[], metavar="KEY=VALUE",
                     help="override config fields, e.g. --set lr=3e-4 num_envs=64")
    run.add_argument("--lrs", type=_lr_list, default=None, metavar="LR,LR,...",
                     help="learning rates to sweep (vmapped, crossed with seeds), e.g. 3e-3,1e-3,3e-4")
    run.add_argument("--inits", type=_name_list, default=None, metavar="SCHEME,SCHEME,...",
                     help="initialisation schemes that share the architecture's parameter layout, trained together "
                          "(crossed with seeds and --lrs), e.g. kaiming,normc,orthogonal,hfi,weight,bias")
    run.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--devices", type=_positive_int, default=None,
                     help="local devices to spread members or envs over (default: all)")
    rep = sub.add_parser("report", help="tables and figures of finished runs beside the paper's")
    rep.add_argument("runs", nargs="?", type=Path, default=Path("runs"), help="folder of run directories")
    rep.add_argument("--out", type=Path, default=Path("results/report"))
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from hyperjax import experiments
    from hyperjax.config import ConfigError, apply_overrides

    if args.command == "list":
        for name, cfg in sorted(experiments.registry().items()):
            print(f"{name:28s} {cfg.description}")
        return 0

    if args.command == "report":
        from hyperjax.report import report

        try:
            path = report(args.runs, args.out)
        except FileNotFoundError as e:
            print(f"hyperjax: error: {e}", file=sys.stderr)
            return 2
        print(f"wrote {path} and figures in {args.out}/")
        return 0

    try:
        config = experiments.get(args.experiment)
        overrides = list(args.overrides)
        if args.frames is not None:
            overrides.append(f"frames={args.frames}")
        if args.resume and (overrides or args.lrs or args.inits or args.seeds != 1):
            raise ConfigError("--resume continues a run with its saved config; drop --set/--frames/--seeds/--lrs/"
                              "--inits")
        config = apply_overrides(config, overrides)
        if args.inits:
            from hyperjax.train import check_inits

            check_inits(config, tuple(args.inits))
    except ConfigError as e:
        print(f"hyperjax: error: {e}", file=sys.stderr)
        return 2

    from hyperjax.runner import RunError, RunInterrupted, run

    out = args.out or Path("runs") / args.experiment
    try:
        summary = run(args.experiment, config, args.seeds, out, lrs=args.lrs, resume=args.resume,
                      progress=not args.quiet, devices=args.devices, inits=args.inits)
    except (RunError, ConfigError) as e:
        print(f"hyperjax: error: {e}", file=sys.stderr)
        return 2
    except RunInterrupted as e:
        print(f"hyperjax: {e}", file=sys.stderr)
        return 130
    lr_note = f" (best lr {summary['best_lr']:g})" if len(summary["lrs"]) > 1 else ""
    if "per_init" in summary:
        result = "return " + ", ".join(f"{init} {c['return_mean']:.2f} ± {c['return_se']:.2f}"
                                       for init, c in summary["per_init"].items())
    elif math.isfinite(summary["return_mean"]):
        result = f"return {summary['return_mean']:.2f} ± {summary['return_se']:.2f}{lr_note}"
    else:
        result = "no return: no member finished a trial"
    print(f"{args.experiment}: {result} over {summary['seeds']} seed(s) after {summary['frames']:,} frames; "
          f"{summary['env_steps_per_second']:,.0f} env-steps/s, compile {summary['compile_seconds']:.1f} s, "
          f"wall {summary['wall_seconds']:.0f} s -> {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
