"""flappy-dagger: train and evaluate an imitation-learning method, or plot the results.

    python main.py --method dagger --env hard
    python main.py --method dagger --env hard --seeds 0 1 2 3 4
    python main.py --ablations --env hard --seeds 0 1 2 3 4
    python main.py --ablations --env drift --seeds 0 1 2 3 4
    python main.py --render dagger --env hard
    python main.py --plot

This file only parses arguments and calls library functions (provided.methods, .experiments,
.plots, .pictures), so everything it does can be imported and tested.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# Only what the argument parser needs is imported up front: --help and argument errors
# must answer at once, and `import torch` alone takes seconds. Training imports it later.
from env.flappy import DEFAULT_PIPE_SPEED, DIFFICULTIES
from provided.mixing import BETA_SCHEDULES
from provided.seeds import DEFAULT_THREADS, check_budget
from provided.settings import (ABLATIONS, COMMON, DAGGER_VARIANTS, ENV_DAGGER_DEFAULTS, METHODS,
                               SettingsError, defaults, settings_for)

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


def seed_int(text: str) -> int:
    """argparse type: a training seed, an integer in [0, 2**32 - 1] (what numpy accepts)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer")
    if not 0 <= value < 2 ** 32:
        raise argparse.ArgumentTypeError(f"must be between 0 and 2**32 - 1, got {value}")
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


def probability(text: str) -> float:
    """argparse type: a float in [0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number")
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text}")
    return value


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show defaults, except the None/False ones whose help text already explains them."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def method_defaults(setting: str) -> str:
    """Help text listing each method's default for `setting`, read from settings.defaults()."""
    if setting in COMMON:
        return f"default: {COMMON[setting]}"
    by_value = {}
    for method in METHODS:
        if setting in defaults()[method]:
            by_value.setdefault(defaults()[method][setting], []).append(method)
    text = "default: " + "; ".join(f"{value} for {', '.join(methods)}"
                                   for value, methods in by_value.items())
    for difficulty, changed in ENV_DAGGER_DEFAULTS.items():
        if setting in changed:
            text += f"; {changed[setting]} for the DAgger methods on --env {difficulty}"
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Imitation learning on Flappy Bird: BC regression (bc_reg), flow matching "
                    "(bc_flow) and DAgger (dagger), and the ablations bc_det (BC on the "
                    "deterministic expert), dagger_stochastic (DAgger relabelled by the random "
                    "expert) and dagger_noagg (DAgger without aggregation). Writes "
                    "results/<method>_<env>.txt and checkpoints in results/checkpoints/.",
        formatter_class=HelpFormatter)
    task = parser.add_mutually_exclusive_group()
    task.add_argument("--method", choices=METHODS, help="method to train and evaluate")
    task.add_argument("--ablations", action="store_true",
                      help="run every method, and DAgger with --beta 0.5 --beta-schedule linear, "
                           "then plot them together (ablations_<env>.png)")
    task.add_argument("--render", choices=METHODS, metavar="METHOD",
                      help="write results/<method>_<env>.gif of one held-out episode, reusing the "
                           "checkpoint of --seed if there is one (else it trains first)")
    task.add_argument("--plot", action="store_true",
                      help="plot whatever results (and checkpoints) exist in --results-dir")
    parser.add_argument("--env", choices=DIFFICULTIES, default="hard",
                        help="easy: single-gap pipes; hard: single- and double-gap pipes alternate; "
                             "drift: hard's pipes, but the action commands a vertical speed in "
                             "unstable air, so the policy must correct its own drift")
    parser.add_argument("--seed", type=seed_int, default=0,
                        help="training seed; demo, rollout and evaluation env seeds derive from it")
    parser.add_argument("--seeds", type=seed_int, nargs="+", metavar="SEED",
                        help="several training seeds: per-seed rows plus their mean and a 95%% "
                             "t-interval, in one results file (overrides --seed)")
    parser.add_argument("--workers", type=positive_int, default=None,
                        help="processes for --seeds (default: one per seed, at most one per "
                             "core); each runs with --threads torch threads")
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
    parser.add_argument("--beta", type=probability, default=None,
                        help="DAgger methods: the expert's action is executed instead of the "
                             "policy's with probability beta at each rollout step (default: 0)")
    parser.add_argument("--beta-schedule", choices=BETA_SCHEDULES, default=None,
                        help="none: beta every round; linear: down towards 0 over the rounds; "
                             "exponential: beta, beta^2, ... (default: none)")
    parser.add_argument("--resume", action="store_true",
                        help="DAgger methods: continue an interrupted run from its last saved "
                             "round (same settings and seed)")
    parser.add_argument("--eval-episodes", type=positive_int, default=None,
                        help=f"held-out evaluation episodes per evaluated policy ({method_defaults('eval_episodes')})")
    parser.add_argument("--pipe-speed", type=positive_float, default=DEFAULT_PIPE_SPEED,
                        help="pipe speed in screen units per step")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="cpu",
                        help="where to train and evaluate; auto picks cuda when available")
    parser.add_argument("--threads", type=positive_int, default=None,
                        help=f"torch CPU threads per run, also per worker with --seeds (default: "
                             f"{DEFAULT_THREADS}; results are reproducible for a fixed value)")
    parser.add_argument("--results-dir", type=Path, default=DEFAULT_RESULTS_DIR,
                        help="folder for results files, plots and checkpoints")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    return parser


def main(argv=None) -> int:
    try:
        parser = build_parser()
    except SettingsError as err:  # a student file that does not parse
        print(f"error: {err}", file=sys.stderr)
        return 1
    args = parser.parse_args(argv)
    if args.plot:
        from provided.plots import make_plots  # lazy: matplotlib is only needed here

        return make_plots(args.results_dir)
    if not (args.method or args.ablations or args.render):
        parser.error("choose a --method, --ablations, --render METHOD or --plot")
    if args.results_dir.exists() and not args.results_dir.is_dir():
        parser.error(f"--results-dir {args.results_dir} is a file, not a folder")
    seeds = sorted(set(args.seeds)) if args.seeds else [args.seed]
    if args.render:
        seeds = seeds[:1]  # one episode of one policy
    overrides = {"rounds": args.rounds, "episodes_per_round": args.episodes_per_round,
                 "demo_episodes": args.demo_episodes, "steps": args.steps,
                 "steps_per_round": args.steps_per_round, "beta": args.beta,
                 "beta_schedule": args.beta_schedule, "eval_episodes": args.eval_episodes}
    method = args.method or args.render
    dagger_only = {"--beta": args.beta is not None, "--beta-schedule": args.beta_schedule is not None,
                   "--resume": args.resume, "--rounds": args.rounds is not None,
                   "--episodes-per-round": args.episodes_per_round is not None,
                   "--steps-per-round": args.steps_per_round is not None}
    if method and method not in DAGGER_VARIANTS:
        for flag in (flag for flag, given in dagger_only.items() if given):
            parser.error(f"{flag} applies to the DAgger methods only, not {method}")
    if args.beta_schedule not in (None, "none") and not args.beta:
        parser.error("--beta-schedule needs --beta > 0")
    runs = ABLATIONS if args.ablations else [(method, {})]
    jobs = [(method, settings_for(method, {**overrides, **extra}, args.env))
            for method, extra in runs]
    for method, settings in jobs:
        try:
            check_budget(settings["demo_episodes"], settings.get("episodes_per_round", 0),
                         settings["eval_episodes"], settings.get("rounds", 1))
        except ValueError as err:
            parser.error(str(err))
    import torch  # the arguments are fine: now the slow imports

    from provided.checkpoints import CheckpointError
    from provided.experiments import ResultsRecorder, default_workers, run_seeds

    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device is available here; use --device cpu")
    use_cuda = args.device == "cuda" or (args.device == "auto" and torch.cuda.is_available())
    device = torch.device("cuda" if use_cuda else "cpu")
    workers = args.workers or default_workers(len(seeds))
    # One thread per run, in the pool too: float results depend on the thread count on some
    # CPUs, and a seed must give the same row in the pool as alone (benchmarks/bench_units).
    threads = args.threads or DEFAULT_THREADS
    checkpoint_dir = args.results_dir / "checkpoints"
    try:
        for method, settings in jobs:
            recorder = ResultsRecorder(args.results_dir, method, args.env, seeds, settings,
                                       args.pipe_speed, device, threads)

            def train(method=method, settings=settings, recorder=recorder):
                run_seeds(method, args.env, seeds, settings, device, args.pipe_speed, recorder,
                          workers, threads, checkpoint_dir, args.resume,
                          progress=not args.no_progress and workers == 1)
                print(f"wrote {recorder.path} ({recorder.elapsed():.1f} s)")

            try:
                if args.render:
                    from provided.pictures import render_episode  # lazy: imageio is only needed here

                    gif = render_episode(method, args.env, seeds[0], settings, device,
                                         args.pipe_speed, args.results_dir, train,
                                         progress=not args.no_progress)
                    print(f"wrote {gif}")
                else:
                    train()
            except KeyboardInterrupt:
                if recorder.rows:
                    print(f"interrupted; {recorder.path} keeps the {len(recorder.rows)} finished "
                          f"evaluation(s)", file=sys.stderr)
                else:
                    print(f"interrupted before the first evaluation; {recorder.path} is unchanged",
                          file=sys.stderr)
                return 130
    except CheckpointError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except NotImplementedError as err:  # a student blank not filled in yet
        print(f"error: not implemented yet: {err}; the autograder file of that problem "
              f"(e.g. python -m pytest tests/test_bc.py) checks it", file=sys.stderr)
        return 1
    if args.ablations:
        from provided.plots import plot_ablations

        print(f"wrote {plot_ablations(args.results_dir, args.env)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
