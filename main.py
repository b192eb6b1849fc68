"""flappy-dagger: train and evaluate an imitation-learning method, or plot the results.

    python main.py --method dagger --env hard
    python main.py --plot

This file only parses arguments and calls library functions (methods.py, results.py,
plots.py), so everything it does can be imported and tested.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import gymnasium
import numpy
import torch

from env.flappy import DEFAULT_PIPE_SPEED, DIFFICULTIES
from methods import COMMON, DEFAULTS, METHODS, run_method, settings_for
from results import results_path, write_results
from seeds import check_budget, seed_everything, seed_ranges

DEFAULT_RESULTS_DIR = Path(__file__).resolve().parent / "results"


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer")
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0 (env seeds must not be negative)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {value}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show defaults, except the None/False ones whose help text already explains them."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def method_defaults(setting: str) -> str:
    """Help text listing each method's default for `setting`, read from methods.DEFAULTS."""
    if setting in COMMON:
        return f"default: {COMMON[setting]}"
    return "default: " + ", ".join(f"{DEFAULTS[m][setting]} {m}" for m in METHODS
                                   if setting in DEFAULTS[m])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Imitation learning on Flappy Bird: BC regression (bc_reg), flow matching "
                    "(bc_flow) and DAgger (dagger). Writes results/<method>_<env>.txt.",
        formatter_class=HelpFormatter)
    parser.add_argument("--method", choices=METHODS,
                        help="method to train and evaluate (required unless --plot)")
    parser.add_argument("--env", choices=DIFFICULTIES, default="hard",
                        help="easy: single-gap pipes; hard: single- and double-gap pipes alternate")
    parser.add_argument("--plot", action="store_true",
                        help="plot whatever results exist in --results-dir instead of training")
    parser.add_argument("--seed", type=nonnegative_int, default=0,
                        help="training seed; demo, rollout and evaluation env seeds derive from it")
    parser.add_argument("--rounds", type=positive_int, default=None,
                        help=f"DAgger rounds; round 1 is BC on demonstrations ({method_defaults('rounds')})")
    parser.add_argument("--episodes-per-round", type=positive_int, default=None,
                        help=f"DAgger policy rollouts relabelled per round ({method_defaults('episodes_per_round')})")
    parser.add_argument("--demo-episodes", type=positive_int, default=None,
                        help=f"expert demonstration episodes ({method_defaults('demo_episodes')})")
    parser.add_argument("--steps", type=positive_int, default=None,
                        help=f"optimiser steps of training, for DAgger of round 1 ({method_defaults('steps')})")
    parser.add_argument("--steps-per-round", type=positive_int, default=None,
                        help=f"DAgger optimiser steps after each aggregation ({method_defaults('steps_per_round')})")
    parser.add_argument("--eval-episodes", type=positive_int, default=None,
                        help=f"held-out evaluation episodes per evaluated policy ({method_defaults('eval_episodes')})")
    parser.add_argument("--pipe-speed", type=positive_float, default=DEFAULT_PIPE_SPEED,
                        help="pipe speed in screen units per step")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="cpu",
                        help="where to train and evaluate; auto picks cuda when available")
    parser.add_argument("--threads", type=positive_int, default=1,
                        help="torch CPU threads (results are reproducible for a fixed value)")
    parser.add_argument("--results-dir", type=Path, default=DEFAULT_RESULTS_DIR,
                        help="folder for results files and plots")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.plot:
        from plots import make_plots  # lazy: matplotlib is only needed here

        return make_plots(args.results_dir)
    if args.method is None:
        parser.error("choose a --method (bc_reg, bc_flow or dagger), or pass --plot")

    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device is available here; use --device cpu")
    use_cuda = args.device == "cuda" or (args.device == "auto" and torch.cuda.is_available())
    device = torch.device("cuda" if use_cuda else "cpu")
    settings = settings_for(args.method, {
        "rounds": args.rounds, "episodes_per_round": args.episodes_per_round,
        "demo_episodes": args.demo_episodes, "steps": args.steps,
        "steps_per_round": args.steps_per_round,
        "eval_episodes": args.eval_episodes})
    try:
        check_budget(settings["demo_episodes"], settings.get("episodes_per_round", 0),
                     settings["eval_episodes"], settings.get("rounds", 1))
    except ValueError as err:
        parser.error(str(err))
    pipe_speed = args.pipe_speed
    seed_everything(args.seed, args.threads)
    path = results_path(args.results_dir, args.method, args.env)
    meta = {"method": args.method, "env": args.env, "seed": args.seed,
            "settings": json.dumps(settings, sort_keys=True), "pipe_speed": pipe_speed,
            "device": str(device), "threads": args.threads,
            **seed_ranges(args.seed, settings["demo_episodes"], settings["eval_episodes"],
                          settings.get("rounds", 1), settings.get("episodes_per_round", 0)),
            "versions": f"python={platform.python_version()} torch={torch.__version__} "
                        f"numpy={numpy.__version__} gymnasium={gymnasium.__version__}"}
    rows, start = [], time.perf_counter()

    def on_row(row: dict) -> None:
        # Rewrite the whole file after every evaluation: an interrupted DAgger run keeps
        # a valid file with the rounds it finished.
        rows.append(row)
        write_results(path, {**meta, "wall_time_s": f"{time.perf_counter() - start:.2f}"}, rows)
        print(f"{args.method} {args.env} round {row['round']}: mean episode length "
              f"{row['mean']:.1f} +- {row['std']:.1f} over {row['n_episodes']} episodes")

    try:
        run_method(args.method, args.env, args.seed, settings, device, pipe_speed, on_row,
                   progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"interrupted; {path} keeps the {len(rows)} finished evaluation(s)", file=sys.stderr)
        return 130
    print(f"wrote {path} ({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
