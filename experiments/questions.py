"""The study guide's questions, measured (the staff's bench_questions runs them).

- Q7, the re-plan interval: a trained policy evaluated again re-planning every k steps
  (`evaluate_replanning`), into results files `<method>_replan<k>_<env>.txt`, which --plot
  draws as replan_<env>.png.
- The compounding-error bound (O(T^2 eps) for BC, O(T eps) for DAgger): per-step error and
  distance from the expert's tube against the time step, from a policy's own held-out
  episodes (`compounding`), recorded in compounding_<env>.json and drawn as
  compounding_<env>.png.
- Q11 with a flow learner: what the labels of a DAgger run's rollouts say at the states of
  a double-gap pipe's approach, from the data its checkpoints saved (`label_sides`).

The figures draw only recorded data: --plot never trains or replays.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import dagger  # noqa: E402
from env.flappy import ACTION_MEANING, DOUBLE_GAP_CENTRES, MAX_EPISODE_STEPS  # noqa: E402
from expert import GapTrackingExpert  # noqa: E402
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS  # noqa: E402
from provided.evaluation import evaluate_policy, result_row, rollout_batch  # noqa: E402
from provided.files import write_atomically  # noqa: E402
from experiments.ablations import NearerGapLabeller, replanning  # noqa: E402
from experiments.palette import (EXPERT_STYLE, MARKS, label, legend_outside, round_style,  # noqa: E402
                                 save_figure, style)
from experiments.results import ResultsError, read_results, results_path  # noqa: E402

# Guide Q7's intervals: every step, every other, half the default, the default (EXECUTE_STEPS)
# and once per chunk (ACTION_CHUNK).
REPLAN_INTERVALS = tuple(sorted({1, 2, max(EXECUTE_STEPS // 2, 1), EXECUTE_STEPS, ACTION_CHUNK}))
# The methods of Q7, per env: where re-sampling may switch modes (flow on hard), and where
# acting open-loop lets the unstable air win (drift).
REPLAN_METHODS = {"hard": ("bc_flow",), "drift": ("dagger", "bc_det")}
TIME_BIN = 20          # steps per point of the compounding curves
COMMIT_DIST = GapTrackingExpert().commit_dist
MIDPOINT = 0.5 * sum(DOUBLE_GAP_CENTRES)


def sweep_name(method: str, execute_steps: int) -> str:
    """The results name of `method`'s policies evaluated again re-planning every
    `execute_steps` steps: its run name with that interval (`Run.name`), which at
    EXECUTE_STEPS too says `_replan<k>`, for such a sweep plays other episodes than the
    run's own evaluation and must not overwrite its file."""
    return f"{method}_replan{execute_steps}"


def evaluate_replanning(policy, difficulty: str, seeds, pipe_speed: float, device,
                        execute_steps: int) -> dict:
    """`evaluate_policy` re-planning every `execute_steps` steps (`ablations.replanning`)."""
    with replanning(execute_steps):
        return evaluate_policy(policy, difficulty, seeds, pipe_speed, device)


def replan_curves(results_dir, difficulty: str) -> dict:
    """{method: (intervals, means, lows, highs)} from the results files of the Q7 methods.

    A method's point at an interval is its last round's mean, with the 95% interval over
    seeds (one seed: +- the std over episodes). Methods with no interval but EXECUTE_STEPS
    recorded are left out.
    """
    curves = {}
    for method in REPLAN_METHODS.get(difficulty, ()):
        points = []
        for k in REPLAN_INTERVALS:
            path = results_path(results_dir, sweep_name(method, k), difficulty)
            if not path.exists() and k == EXECUTE_STEPS:  # the run's own evaluation
                path = results_path(results_dir, method, difficulty)
            if not path.exists():
                continue
            try:
                curve = read_results(path).curve()
            except ResultsError:
                continue
            points.append((k, curve["mean"][-1], curve["low"][-1], curve["high"][-1]))
        if len(points) > 1:
            curves[method] = tuple(np.array(column) for column in zip(*points))
    return curves


def plot_replan(results_dir, difficulty: str) -> Path | None:
    """replan_<env>.png: mean episode length against the re-plan interval; None if there
    are no sweep results for this env."""
    curves = replan_curves(results_dir, difficulty)
    if not curves:
        return None
    fig, ax = plt.subplots(figsize=(8.5, 4))
    for method, (intervals, means, lows, highs) in curves.items():
        ax.errorbar(intervals, means, yerr=[means - lows, highs - means], marker="o", capsize=4,
                    **style(method), label=label(method, method))
    ax.axvline(EXECUTE_STEPS, **MARKS, label=f"EXECUTE_STEPS = {EXECUTE_STEPS} (the homework's)")
    ax.axhline(MAX_EPISODE_STEPS, **EXPERT_STYLE, label="expert / episode limit")
    ax.set_xscale("log")
    ax.set_xticks(REPLAN_INTERVALS, [str(k) for k in REPLAN_INTERVALS])
    ax.set_ylim(0, MAX_EPISODE_STEPS * 1.02)  # the expert's line at 1000 stays in view
    ax.set_xlabel("re-plan every k steps (k of the 20 predicted actions executed)")
    ax.set_ylabel("mean episode length\n(95% CI over seeds)")
    ax.set_title(f"Guide Q7: the re-plan interval, {difficulty} mode")
    legend_outside(ax)
    path = Path(results_dir) / f"replan_{difficulty}.png"
    save_figure(fig, path)
    return path


def executed_episodes(policy, difficulty: str, seeds, pipe_speed: float, device):
    """Play one held-out episode per seed, receding-horizon as the evaluator does.

    Returns:
        (states, actions): lists of N arrays, states[i] float32 (T_i, 4), the observation
        before each step, and actions[i] float32 (T_i,), the action executed from it.
    """
    states = [[] for _ in seeds]
    actions = [[] for _ in seeds]

    def record(batch, live, chunks, k):
        obs = batch.obs()
        for row, i in enumerate(live):
            if not batch.done[i]:  # an episode can end inside a chunk
                states[i].append(obs[i])
                actions[i].append(chunks[row, k])

    rollout_batch(policy, difficulty, seeds, pipe_speed, device, on_step=record)
    return ([np.asarray(s, np.float32).reshape(-1, 4) for s in states],
            [np.asarray(a, np.float32) for a in actions])


def expert_along(states: np.ndarray, difficulty: str) -> tuple[np.ndarray, np.ndarray]:
    """What the experts say along one visited episode (their per-episode state kept).

    Returns:
        (det_actions, tube): float64 (T,) each: the DeterministicExpert's action at each
        state (what DAgger's labels are), and the target height of the gap nearer the bird
        (`NearerGapLabeller`), the centre of the expert's nearest tube.
    """
    det = dagger.DeterministicExpert(command=ACTION_MEANING[difficulty])
    near = NearerGapLabeller(command="height")
    det.reset()
    near.reset()
    return (np.array([det.act(s) for s in states]), np.array([near.act(s) for s in states]))


def compounding(policy, difficulty: str, seeds, pipe_speed: float, device) -> dict:
    """Per-step error and distance from the expert's tube against the time step.

    eps(t) is the squared difference between the executed action and the
    DeterministicExpert's action at the visited state; dist(t) is |bird height - the
    nearer gap's smoothed target height|. Both are averaged over the episodes still alive
    at t, in bins of TIME_BIN steps.

    Returns:
        {"t": bin starts, "eps", "dist", "alive": the fraction of episodes alive}, lists.
    """
    states, actions = executed_episodes(policy, difficulty, seeds, pipe_speed, device)
    bins = np.arange(0, MAX_EPISODE_STEPS, TIME_BIN)
    eps_sum, dist_sum, count = (np.zeros(len(bins)) for _ in range(3))
    for ep_states, ep_actions in zip(states, actions):
        det_actions, tube = expert_along(ep_states, difficulty)
        index = np.arange(len(ep_states)) // TIME_BIN
        np.add.at(eps_sum, index, (ep_actions - det_actions) ** 2)
        np.add.at(dist_sum, index, np.abs(ep_states[:, 0] - tube))
        np.add.at(count, index, 1)
    shown = count > 0
    return {"t": bins[shown].tolist(), "eps": (eps_sum[shown] / count[shown]).tolist(),
            "dist": (dist_sum[shown] / count[shown]).tolist(),
            "alive": (count[shown] / (TIME_BIN * len(seeds))).tolist()}


def growth_exponent(curve: dict) -> float | None:
    """The exponent p of the cumulative error, sum of eps up to t ~ t^p, fitted on log-log
    axes over the bins where at least a fifth of the episodes are alive: 1 for a flat
    per-step error (the O(T eps) case), 2 for one growing linearly (O(T^2 eps)). None
    with fewer than three such bins."""
    alive = np.array(curve["alive"]) >= 0.2
    t = np.array(curve["t"], dtype=float)[alive] + TIME_BIN
    cumulative = np.cumsum(np.array(curve["eps"])[alive] * TIME_BIN)
    keep = cumulative > 0
    if keep.sum() < 3:
        return None
    return float(np.polyfit(np.log(t[keep]), np.log(cumulative[keep]), 1)[0])


def compounding_path(results_dir, difficulty: str) -> Path:
    return Path(results_dir) / f"compounding_{difficulty}.json"


def write_compounding(results_dir, difficulty: str, record: dict) -> Path:
    """Record the curves: {"env", "seed", "episodes", "runs": {policy name: curve}}
    (atomically), a policy name being a method's, with " round <r>" for DAgger's rounds."""
    path = compounding_path(results_dir, difficulty)
    write_atomically(path, lambda f: json.dump(record, f, indent=1))
    return path


def plot_compounding(results_dir, difficulty: str) -> Path | None:
    """compounding_<env>.png from compounding_<env>.json; None if it was not recorded.

    Raises:
        ValueError: the record is not readable JSON of the expected shape.
    """
    source = compounding_path(results_dir, difficulty)
    if not source.exists():
        return None
    try:
        record = json.loads(source.read_text())
        curves = record["runs"]
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{source}: not a compounding record ({err}); rerun "
                         f"the staff's bench_questions compounding") from None
    fig, axes = plt.subplots(1, 3, figsize=(18, 4.2))
    last_round = max([int(name.split(" round ")[1]) for name in curves if " round " in name] or [1])
    for name, curve in curves.items():
        method = name.split(" round ")[0]
        dagger_round = int(name.split(" round ")[1]) if " round " in name else None
        line_style = round_style(dagger_round, last_round) if method == "dagger" and dagger_round \
            else style(method)
        text = label(method, method) + (f", round {dagger_round}" if dagger_round else "")
        exponent = growth_exponent(curve)
        if exponent is not None:
            text += f" (p = {exponent:.2f})"
        axes[0].plot(curve["t"], curve["eps"], label=text, **line_style)
        axes[1].plot(curve["t"], curve["dist"], **line_style)
        axes[2].plot(curve["t"], curve["alive"], **line_style)
    axes[0].set_ylabel("eps(t): squared error against\nthe DeterministicExpert's action")
    axes[1].set_ylabel("|height - nearer gap's target|")
    axes[2].set_ylabel("fraction of episodes alive")
    for ax in axes:
        ax.set_xlabel(f"time step t (bins of {TIME_BIN})")
        ax.set_xlim(0, MAX_EPISODE_STEPS)
    legend_outside(axes[-1], handles=axes[0].get_lines(), title="p: cumulative error ~ t^p",
                   title_fontsize="x-small")
    fig.suptitle(f"Compounding errors, {difficulty} mode, {record.get('episodes')} held-out "
                 f"episodes of training seed {record.get('seed')} (means over the episodes "
                 f"alive at t)")
    path = Path(results_dir) / f"compounding_{difficulty}.png"
    save_figure(fig, path)
    return path


def label_sides(states: np.ndarray, labels: np.ndarray) -> dict | None:
    """Which gap the labels head for at committed double-gap states, by the bird's side.

    A height label above the gaps' midpoint heads for the upper gap. "Unreachable" counts
    labels for the other side from a bird already more than half-way to its gap (the
    learner's own mode): labels that the learner's mode cannot follow. Height modes only.

    Args:
        states: float32 (N, 4), the rollouts' states; labels: float32 (N, T) their chunks.

    Returns:
        {"committed", "bird_low", "up_if_high", "up_if_low", "unreachable"} (fractions but
        the counts), or None if no rollout state is committed at a double-gap pipe.
    """
    committed = (states[:, 1] != states[:, 2]) & (states[:, 3] < COMMIT_DIST)
    if not committed.any():
        return None
    # The chunk's first label: its later ones may already be the next pipe's.
    y, up = states[committed, 0], labels[committed, 0] > MIDPOINT
    high, low = y > MIDPOINT, y <= MIDPOINT
    half_way = np.abs(y - MIDPOINT) > 0.5 * (DOUBLE_GAP_CENTRES[0] - MIDPOINT)
    wrong_side = (high & ~up) | (low & up)
    return {"committed": int(committed.sum()), "bird_low": float(low.mean()),
            "up_if_high": float(up[high].mean()) if high.any() else float("nan"),
            "up_if_low": float(up[low].mean()) if low.any() else float("nan"),
            "unreachable": float((wrong_side & half_way).mean())}
