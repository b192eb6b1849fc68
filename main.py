"""flappy-dagger: train and evaluate an imitation-learning method, or plot the results.

    python main.py --method dagger --env hard
    python main.py --method dagger --env hard --seeds 0 1 2 3 4
    python main.py --ablations --env hard --seeds 0 1 2 3 4
    python main.py --ablations --env drift --seeds 0 1 2 3 4
    python main.py --ablations --with-flow --env hard --seeds 0 1 2
    python main.py --method bc_flow --env hard --execute-steps 1
    python main.py --render dagger --env hard
    python main.py --plot

This file only parses and checks the arguments; experiments/jobs.py carries out what they
ask for, so everything it does can be imported and tested. The options of the settings
(--steps, --rounds, ...) and their help come from the settings' fields
(provided/settings.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

# Only what the argument parser needs is imported up front: --help and argument errors
# must answer at once, and `import torch` alone takes seconds. Running imports it later.
from env.flappy import DEFAULT_PIPE_SPEED, DIFFICULTIES
from provided import ROOT
from provided.seeds import DEFAULT_THREADS, check_budget
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS
from provided.settings import (ABLATIONS, DAGGER_METHODS, FLOW_ABLATIONS, FLOW_DAGGERS,
                               METHODS, SETTINGS_CLASSES, Run, defaults, settings_for)

DEFAULT_RESULTS_DIR = ROOT / "results"


def bounded(kind: type, low: float, high: float = math.inf, *, low_open: bool = False):
    """An argparse type: a finite `kind` (int or float) between `low` and `high`
    (`low` itself excluded with low_open), or a one-line error that says so."""
    what = "an integer" if kind is int else "a number"
    limits = (f"greater than {low:g}" if low_open else f"at least {low:g}") if high == math.inf \
        else f"between {low:g} and {high:g}"

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
        if not math.isfinite(value) or not (low < value if low_open else low <= value) \
                or value > high:
            raise argparse.ArgumentTypeError(f"must be {limits}, got {text}")
        return value

    parse.__name__ = kind.__name__  # what argparse calls the type in its own messages
    return parse


COUNT = bounded(int, 1)                    # workers, threads
SEED = bounded(int, 0, 2 ** 32 - 1)        # a training seed: what numpy accepts
SPEED = bounded(float, 0, low_open=True)   # screen units per step
REPLAN = bounded(int, 1, ACTION_CHUNK)     # steps of a chunk executed before re-planning


def settings_options() -> dict:
    """The settings fields main.py offers as options, by name: the first declaration of
    each that has a help text (provided.settings.option), in the order of the fields."""
    options = {}
    for cls in SETTINGS_CLASSES:
        for field in dataclasses.fields(cls):
            if "help" in field.metadata:
                options.setdefault(field.name, field)
    return options


SETTINGS_OPTIONS = settings_options()


def has_option(method: str, name: str) -> bool:
    """Whether `method` has option --<name>: a field of its settings (--resume: DAgger's)."""
    if name == "resume":
        return method in DAGGER_METHODS
    return name in {f.name for f in dataclasses.fields(defaults(method))}


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show defaults, except the None/False ones whose help text already explains them."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


# How the help names a set of methods; any other set is listed by name.
GROUPS = {"every method": METHODS, "the DAgger methods": tuple(DAGGER_METHODS),
          "the flow DAgger methods": FLOW_DAGGERS}
DEFAULT_ENV = "hard"  # --env's default, whose settings --help gives first


def who(methods) -> str:
    """A set of methods in words: the GROUPS name it has, or the methods' names."""
    named = [name for name, group in GROUPS.items() if set(group) == set(methods)]
    return named[0] if named else ", ".join(m for m in METHODS if m in methods)


def method_defaults(setting: str) -> str:
    """Help text giving every method's default for `setting` on DEFAULT_ENV, then each other
    env's where it differs (provided/settings.py's `defaults`): "default: 5 for the DAgger
    methods. On --env drift: 10 for dagger_flow_near"."""
    owners = [m for m in METHODS if has_option(m, setting)]
    usual = {m: getattr(defaults(m, DEFAULT_ENV), setting) for m in owners}
    text = "default: " + _by_value(usual)
    for difficulty in DIFFICULTIES:
        changed = {m: getattr(defaults(m, difficulty), setting) for m in owners}
        changed = {m: value for m, value in changed.items() if value != usual[m]}
        if changed:
            text += f". On --env {difficulty}: {_by_value(changed)}"
    return text


def _by_value(values: dict) -> str:
    """{method: value} as "1500 for bc_reg, bc_det; 700 for bc_flow", in METHODS' order."""
    by_value = {}
    for method, value in values.items():
        by_value.setdefault(value, []).append(method)
    return "; ".join(f"{_shown(value)} for {who(methods)}" for value, methods in by_value.items())


def _shown(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def add_settings_options(parser: argparse.ArgumentParser) -> None:
    """One option per settings field that has a help text: --demo-episodes, --steps, ..."""
    for name, field in SETTINGS_OPTIONS.items():
        meta = field.metadata
        kind = {"type": bounded(type(field.default), meta["low"], meta["high"])}
        if meta["choices"] is not None:
            kind = {"choices": meta["choices"]}
        parser.add_argument(f"--{name.replace('_', '-')}", default=None, **kind,
                            help=f"{meta['help']} ({method_defaults(name)})")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Imitation learning on Flappy Bird: BC regression (bc_reg), flow matching "
                    "(bc_flow) and DAgger (dagger), and the ablations bc_det (BC on the "
                    "deterministic expert), dagger_stochastic (DAgger relabelled by the random "
                    "expert), dagger_noagg (DAgger without aggregation) and DAgger with a flow "
                    "learner relabelled by the random expert (dagger_flow), the deterministic "
                    "one (dagger_flow_det) or the gap nearer the bird (dagger_flow_near). Writes "
                    "results/<method>_<env>.txt and checkpoints in results/checkpoints/.",
        formatter_class=HelpFormatter)
    task = parser.add_mutually_exclusive_group()
    task.add_argument("--method", choices=METHODS, help="method to train and evaluate")
    task.add_argument("--ablations", action="store_true",
                      help="run every method, and DAgger with --beta 0.5 --beta-schedule linear, "
                           "then plot them together (ablations_<env>.png); the DAgger "
                           "methods with a flow learner only with --with-flow")
    task.add_argument("--render", choices=METHODS, metavar="METHOD",
                      help="write results/<method>_<env>.gif of one held-out episode, reusing the "
                           "checkpoint of --seed if there is one (else it trains first)")
    task.add_argument("--plot", action="store_true",
                      help="plot whatever results (and checkpoints) exist in --results-dir")
    parser.add_argument("--with-flow", action="store_true",
                        help="--ablations: also run DAgger with a flow learner (dagger_flow, "
                             "dagger_flow_det, dagger_flow_near), which costs many times "
                             "more than the other methods")
    parser.add_argument("--execute-steps", type=REPLAN, default=EXECUTE_STEPS,
                        help="re-plan every this many steps: execute this many actions of "
                             "each predicted chunk, in DAgger's rollouts and in evaluation; "
                             "another value than the default files the run as "
                             "<method>_replan<k>")
    parser.add_argument("--env", choices=DIFFICULTIES, default=DEFAULT_ENV,
                        help="easy: single-gap pipes; hard: single- and double-gap pipes alternate; "
                             "drift: hard's pipes, but the action commands a vertical speed in "
                             "unstable air, so the policy must correct its own drift")
    parser.add_argument("--seed", type=SEED, default=0,
                        help="training seed; demo, rollout and evaluation env seeds derive from it")
    parser.add_argument("--seeds", type=SEED, nargs="+", metavar="SEED",
                        help="several training seeds: per-seed rows plus their mean and a 95%% "
                             "t-interval, in one results file (overrides --seed)")
    parser.add_argument("--workers", type=COUNT, default=None,
                        help="processes for --seeds (default: one per seed, at most one per "
                             "core); each runs with --threads torch threads")
    add_settings_options(parser)
    parser.add_argument("--resume", action="store_true",
                        help="DAgger methods: continue an interrupted run from its last saved "
                             "round (same settings and seed)")
    parser.add_argument("--pipe-speed", type=SPEED, default=DEFAULT_PIPE_SPEED,
                        help="pipe speed in screen units per step")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="cpu",
                        help="where to train and evaluate; auto picks cuda when available")
    parser.add_argument("--threads", type=COUNT, default=None,
                        help=f"torch CPU threads per run, also per worker with --seeds (default: "
                             f"{DEFAULT_THREADS}; results are reproducible for a fixed value)")
    parser.add_argument("--results-dir", type=Path, default=DEFAULT_RESULTS_DIR,
                        help="folder for results files, plots and checkpoints")
    parser.add_argument("--no-progress", action="store_true",
                        help="hide the progress bars (they show only on a terminal anyway)")
    parser.add_argument("--no-health", action="store_true",
                        help="skip the health checks printed after each run")
    return parser


def checked_methods(parser: argparse.ArgumentParser, args) -> list[tuple[str, object]]:
    """The (method, settings) pairs the arguments ask for, one per run; parser.error (exit
    2) if they do not fit together."""
    if not (args.method or args.ablations or args.render):
        parser.error("choose a --method, --ablations, --render METHOD or --plot")
    if args.results_dir.exists() and not args.results_dir.is_dir():
        parser.error(f"--results-dir {args.results_dir} is a file, not a folder")
    method = args.method or args.render
    if method:
        for name in (*SETTINGS_OPTIONS, "resume"):
            given = getattr(args, name) is not None and getattr(args, name) is not False
            if given and not has_option(method, name):  # 0 is given (0 == False, not is)
                owners = [m for m in METHODS if has_option(m, name)]
                parser.error(f"--{name.replace('_', '-')} applies to {who(owners)} only, not {method}")
    if args.beta_schedule not in (None, "none") and not args.beta:
        parser.error("--beta-schedule needs --beta > 0")
    if args.with_flow and not args.ablations:
        parser.error("--with-flow applies to --ablations only; run a flow DAgger with "
                     "--method dagger_flow (or dagger_flow_det, dagger_flow_near)")
    if args.render and args.execute_steps != EXECUTE_STEPS:
        parser.error(f"--render replays with the default --execute-steps {EXECUTE_STEPS}; "
                     f"leave it out")
    overrides = {name: getattr(args, name) for name in SETTINGS_OPTIONS}
    wanted = ABLATIONS + (FLOW_ABLATIONS if args.with_flow else []) if args.ablations \
        else [(method, {})]
    methods = [(m, settings_for(m, {**overrides, **extra}, args.env)) for m, extra in wanted]
    for _, settings in methods:
        try:
            check_budget(settings.demo_episodes, getattr(settings, "episodes_per_round", 0),
                         settings.eval_episodes, getattr(settings, "rounds", 1))
        except ValueError as err:
            parser.error(str(err))
    return methods


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.plot:
        from experiments.results_plots import make_plots  # lazy: matplotlib is only needed here

        return make_plots(args.results_dir)
    methods = checked_methods(parser, args)
    import torch  # the arguments are fine: now the slow imports

    from experiments.jobs import Request, execute

    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device is available here; use --device cpu")
    use_cuda = args.device == "cuda" or (args.device == "auto" and torch.cuda.is_available())
    # Each run's seed is one of `seeds`: the pool sets it.
    runs = [Run(method, settings, args.env, args.pipe_speed, execute_steps=args.execute_steps,
                device="cuda" if use_cuda else "cpu") for method, settings in methods]
    seeds = sorted(set(args.seeds)) if args.seeds else [args.seed]
    return execute(Request(
        runs=runs, seeds=seeds[:1] if args.render else seeds, results_dir=args.results_dir,
        workers=args.workers, threads=args.threads or DEFAULT_THREADS, resume=args.resume,
        render=bool(args.render), ablations=args.ablations,
        progress=not args.no_progress and sys.stderr.isatty(), health=not args.no_health))


if __name__ == "__main__":
    sys.exit(main())
