"""`python main.py --plot`: the figures of the results files: compare the methods, draw the
DAgger learning curve and the ablations; the training loss and survival figures of their
records (records_plots.py); from the checkpoints, the replays' figures (replays.py); and
the study guide's questions as bench_questions recorded them (questions.py:
replan_<env>.png, compounding_<env>.png).

With several training seeds in a results file, error bars and bands are 95% confidence
intervals over seeds; with one seed they are the standard deviation over episodes; both
clipped to the lengths an episode can have (experiments/results.py). Each method has the
colour and line style palette.py gives it, in every figure; legends sit outside the data.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.checkpoints import CheckpointError  # noqa: E402
from env.flappy import DIFFICULTIES, MAX_EPISODE_STEPS  # noqa: E402
from provided.settings import (ABLATIONS, BASELINES, FLOW_ABLATIONS, Run,  # noqa: E402
                               from_json, settings_for)
from experiments.palette import (EXPERT_STYLE, colour, label, legend_outside,  # noqa: E402
                                 save_figure, style)
from experiments.questions import plot_compounding, plot_replan  # noqa: E402
from experiments.records_plots import plot_survival, plot_training  # noqa: E402
from experiments.replays import plot_distribution_shift  # noqa: E402
from experiments.results import ResultsError, read_results, results_path  # noqa: E402

# The name of every run `--ablations --with-flow` makes: its method.
ABLATION_RUN_NAMES = {Run(method, settings_for(method, extra)).name: method
                      for method, extra in ABLATIONS + FLOW_ABLATIONS}
CLIPPED = f"clipped at {MAX_EPISODE_STEPS}, the longest an episode can last"


def load_available(results_dir) -> dict:
    """Read every known results file that exists; name the corrupt ones.

    Returns:
        {(run name, env): Results} for the files that could be read.
    """
    found = {}
    for run_name in ABLATION_RUN_NAMES:
        for difficulty in DIFFICULTIES:
            path = results_path(results_dir, run_name, difficulty)
            if not path.exists():
                continue
            try:
                found[(run_name, difficulty)] = read_results(path)
            except ResultsError as err:
                print(f"skipping: {err}", file=sys.stderr)
    return found


def final(res) -> tuple[float, float, float, int]:
    """(mean, error-bar low, error-bar high, number of seeds) of the last round."""
    curve = res.curve()
    return curve["mean"][-1], curve["low"][-1], curve["high"][-1], len(res.seeds())


def _bars(ax, found: dict, run_names, difficulty: str) -> bool:
    names, means, errors, colours, seed_counts = [], [], [], [], set()
    for run_name in run_names:
        res = found.get((run_name, difficulty))
        if res is None:
            continue
        mean, low, high, n_seeds = final(res)
        seed_counts.add(n_seeds > 1)
        rounds = int(res.column("round").max())
        names.append(label(run_name, ABLATION_RUN_NAMES[run_name])
                     + (f"\n(round {rounds})" if rounds > 1 else ""))
        means.append(mean)
        errors.append((mean - low, high - mean))
        colours.append(colour(run_name))
    if not names:
        return False
    bars = ax.bar(names, means, yerr=np.array(errors).T, capsize=6, color=colours)
    # The value inside each bar: the axis ends at the possible 1000, so there is no room
    # above a bar that reaches it.
    ax.bar_label(bars, fmt="%.0f", label_type="center", fontsize="small", color="white",
                 fontweight="bold")
    ax.axhline(MAX_EPISODE_STEPS, **EXPERT_STYLE, label=f"expert: survives all {MAX_EPISODE_STEPS} steps")
    ax.set_ylim(0, MAX_EPISODE_STEPS)
    ax.spines["top"].set_visible(False)  # the expert's dashed line is the top
    kinds = {frozenset({True}): "95% CI over seeds", frozenset({False}): "± std over episodes"}
    ax.set_ylabel("mean episode length\n(bars: " + kinds.get(
        frozenset(seed_counts), "95% CI over seeds; ± std if one seed") + f",\n{CLIPPED})",
        fontsize="small")
    # Above the axes: inside, it would sit on the bars that reach 1000.
    ax.legend(loc="lower left", bbox_to_anchor=(0, 1.0), fontsize="small", frameon=False)
    ax.tick_params(axis="x", labelsize="small")
    return True


def plot_comparison(found: dict, difficulty: str, path: Path) -> bool:
    """Bar chart of each baseline method's final mean episode length on `difficulty`."""
    fig, ax = plt.subplots(figsize=(6, 4.4))
    if not _bars(ax, found, BASELINES, difficulty):
        plt.close(fig)
        return False
    fig.suptitle(f"Methods on {difficulty} mode (held-out seeds)")
    save_figure(fig, path)
    return True


def band_name(res) -> str:
    return "95% CI over seeds" if len(res.seeds()) > 1 else "± std over episodes"


def _curve(ax, res, run_name: str, name: str, band_label: bool = True) -> np.ndarray:
    curve, line_style = res.curve(), style(run_name)
    ax.plot(curve["round"], curve["mean"], marker="o", **line_style, label=name)
    ax.fill_between(curve["round"], curve["low"], curve["high"], color=line_style["color"],
                    alpha=0.2, label=f"{name}: {band_name(res)},\n{CLIPPED}" if band_label else None)
    return curve["round"]


def plot_dagger_curve(found: dict, difficulty: str, path: Path) -> bool:
    """DAgger's mean episode length per round, with the BC-regression baseline."""
    res = found.get(("dagger", difficulty))
    if res is None:
        return False
    fig, ax = plt.subplots(figsize=(9, 4))
    rounds = _curve(ax, res, "dagger", "DAgger")
    bc = found.get(("bc_reg", difficulty))
    if bc is not None:
        ax.axhline(final(bc)[0], **style("bc_reg"),
                   label=f"BC regression: the bc_reg run\n({_trained_on(bc)}), not round 1")
    _finish_curve(ax, rounds, f"DAgger on {difficulty} mode")
    legend_outside(ax)
    save_figure(fig, path)
    return True


def _trained_on(res) -> str:
    """What a BC run was trained on, from its settings: "50 demonstrations, 1500 steps"."""
    try:
        settings = from_json(res.meta["method"], res.meta["settings"])
    except (KeyError, ValueError):
        return "its own settings"
    return f"{settings.demo_episodes} demonstrations, {settings.steps} steps"


def _finish_curve(ax, rounds, title: str) -> None:
    ax.axhline(MAX_EPISODE_STEPS, **EXPERT_STYLE, label="expert / episode limit")
    ax.set_xticks(rounds)
    ax.set_ylim(0, MAX_EPISODE_STEPS * 1.02)  # the expert's line at 1000 stays in view
    ax.set_xlabel("DAgger round (1 = BC on expert demonstrations)")
    ax.set_ylabel("mean episode length")
    ax.set_title(title)


def plot_ablations_figure(found: dict, difficulty: str, path: Path) -> bool:
    """Every run's final result (left) and the DAgger methods' curves (right)."""
    if not any((run_name, difficulty) in found for run_name in ABLATION_RUN_NAMES
               if run_name not in BASELINES):
        return False
    fig, (bars, curves) = plt.subplots(1, 2, figsize=(16, 4.5), width_ratios=(3, 2))
    _bars(bars, found, ABLATION_RUN_NAMES, difficulty)
    bars.set_title(f"Ablations on {difficulty} mode (held-out seeds)", pad=24)
    bars.tick_params(axis="x", labelrotation=30)
    rounds, bands = [1], ""
    for run_name in ABLATION_RUN_NAMES:
        res = found.get((run_name, difficulty))
        if res is not None and res.column("round").max() > 1:
            drawn = _curve(curves, res, run_name, label(run_name, ABLATION_RUN_NAMES[run_name]),
                           band_label=False)
            rounds = drawn if len(drawn) > len(rounds) else rounds  # ticks for the longest
            bands = band_name(res)
    _finish_curve(curves, rounds, f"DAgger methods per round\n(bands: {bands})")  # one line overran the figure
    legend_outside(curves)
    save_figure(fig, path)
    return True


def plot_ablations(results_dir, difficulty: str) -> Path | None:
    """ablations_<env>.png from whatever ablation results exist; None if there are none."""
    path = Path(results_dir) / f"ablations_{difficulty}.png"
    return path if plot_ablations_figure(load_available(results_dir), difficulty, path) else None


def make_plots(results_dir) -> int:
    """Write every plot the available results allow. Returns a process exit code."""
    results_dir = Path(results_dir)
    found = load_available(results_dir)
    if not found:
        print(f"no results in {results_dir}; run e.g. `python main.py --method dagger --env hard` first")
        return 1
    written = []
    for difficulty in ("hard", "easy", "drift"):
        for name, plot in (("comparison", plot_comparison), ("dagger_curve", plot_dagger_curve),
                           ("ablations", plot_ablations_figure)):
            path = results_dir / f"{name}_{difficulty}.png"
            if plot(found, difficulty, path):
                written.append(str(path))
        for name, plot in (("training", plot_training), ("survival", plot_survival)):
            path = results_dir / f"{name}_{difficulty}.png"
            if plot(found, ABLATION_RUN_NAMES, difficulty, path):
                written.append(str(path))
        if ("dagger", difficulty) in found:
            try:
                written += [str(p) for p in plot_distribution_shift(results_dir, difficulty)]
            except CheckpointError as err:
                print(f"skipping the distribution-shift figure: {err}", file=sys.stderr)
        written += [str(p) for p in [plot_replan(results_dir, difficulty)] if p]
        try:
            written += [str(p) for p in [plot_compounding(results_dir, difficulty)] if p]
        except ValueError as err:
            print(f"skipping the compounding figure: {err}", file=sys.stderr)
    print("wrote " + ", ".join(written))
    return 0
