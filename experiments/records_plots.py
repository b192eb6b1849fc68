"""`python main.py --plot`: the figures of what each run records beside its rows
(results.RECORDS): did the loss go down (training_<env>.png), and when do the episodes die
(survival_<env>.png).

Both read the results files only; a file written before the records existed is left out.
Every training seed's curve is drawn, in its method's colour and line style, DAgger's rounds
in theirs (palette.py).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from env.flappy import (DEFAULT_PIPE_SPEED, MAX_EPISODE_STEPS, SURVIVED,  # noqa: E402
                        double_gap_arrivals)
from experiments.palette import (EXPERT_STYLE, MARKS, label, legend_outside,  # noqa: E402
                                 round_style, save_figure, style)
from provided.settings import DAGGER_METHODS  # noqa: E402

# Why DAgger's loss jumps where a round starts, in the legend of the lines that mark it.
ROUND_STARTS = ("a DAgger round starts: its rollouts' new states\njoin the data, with labels "
                "the policy has\nnot fit yet, so its loss jumps")


def loss_curve(res, seed: int) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """One seed's training loss, its trainings one after another (DAgger: round 1, then each
    retraining).

    Returns:
        steps: int64 (K,), the optimiser step of each point, counted over all trainings.
        loss: float64 (K,), the mean minibatch loss of each block of steps.
        starts: the step each retraining after the first starts at (DAgger's round boundaries).
    """
    steps, losses, starts, done = [], [], [], 0
    for dagger_round in res.rounds(seed):
        block_ends, loss = res.record("loss_steps", seed, dagger_round), res.record("loss", seed, dagger_round)
        if block_ends is None or not len(block_ends):
            continue
        if done:
            starts.append(done)
        steps.append(done + block_ends)
        losses.append(loss)
        done += int(block_ends[-1])
    if not steps:
        return np.zeros(0, np.int64), np.zeros(0), []
    return np.concatenate(steps).astype(np.int64), np.concatenate(losses), starts


def still_flying(lengths: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The fraction of episodes still flying after each step t = 0..MAX_EPISODE_STEPS.

    Args:
        lengths: float64 (N,), the episodes' lengths.
        ends: float64 (N,), how each ended (env.flappy.ENDS); a SURVIVED episode never falls.

    Returns:
        float64 (MAX_EPISODE_STEPS + 1,); entry t is the fraction not crashed in steps 1..t.
    """
    crashed_at = np.where(ends == SURVIVED, np.inf, lengths)  # (N,)
    t = np.arange(MAX_EPISODE_STEPS + 1)
    return (crashed_at[None, :] > t[:, None]).mean(axis=1)


def episodes(res, dagger_round: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Every seed's held-out episodes of one round, (lengths, ends) float64 (N,), or None
    if the file has no records of them."""
    found = [(res.record("lengths", s, dagger_round), res.record("ends", s, dagger_round))
             for s in res.seeds()]
    found = [(lengths, ends) for lengths, ends in found if lengths is not None and ends is not None]
    if not found:
        return None
    return np.concatenate([f[0] for f in found]), np.concatenate([f[1] for f in found])


def _recorded(found: dict, run_names: dict, difficulty: str, name: str) -> list:
    """(run name, method, Results) of the run names ({run name: method}) on `difficulty`
    whose file has record `name`."""
    return [(run_name, method, found[(run_name, difficulty)]) for run_name, method in run_names.items()
            if (run_name, difficulty) in found and found[(run_name, difficulty)].records
            and any(key[0] == name for key in found[(run_name, difficulty)].records)]


def plot_training(found: dict, run_names: dict, difficulty: str, path: Path) -> bool:
    """training_<env>.png: each run's loss against the optimiser step, every seed; the
    bc_loss runs (an MSE) on the left, flow matching (another loss) on the right."""
    recorded = _recorded(found, run_names, difficulty, "loss")
    if not recorded:
        return False
    panels = {"bc_loss (MSE of the chunk)": [r for r in recorded if r[1] != "bc_flow"],
              "flow_matching_loss": [r for r in recorded if r[1] == "bc_flow"]}
    panels = {title: group for title, group in panels.items() if group}
    fig, axes = plt.subplots(1, len(panels), figsize=(8 * len(panels), 4), squeeze=False,
                             layout="constrained")  # each panel as wide as its legend lets it
    for ax, (title, group) in zip(axes[0], panels.items()):
        marked = []  # where the homework's DAgger's rounds start, in its first seed
        for run_name, method, res in group:
            for k, seed in enumerate(res.seeds()):
                steps, loss, starts = loss_curve(res, seed)
                ax.plot(steps, loss, **style(run_name), linewidth=1.5,
                        label=label(run_name, method) if k == 0 else None)
                if run_name == "dagger" and not marked:
                    marked = starts
        _mark_rounds(ax, marked)
        ax.set_yscale("log")
        ax.set_xlabel("optimiser step" + ("\n(DAgger: round 1's training, then each round's "
                                          "retraining)" if marked else ""), fontsize="small")
        ax.set_ylabel(f"{title}\nmean over each block of steps")
        legend_outside(ax)
    fig.suptitle(f"Training loss, {difficulty} mode (every training seed)")
    save_figure(fig, path, tight=False)
    return True


def _mark_rounds(ax, starts: list[int]) -> None:
    """A line of grey dots (MARKS) and "round k" where each DAgger round after the first starts."""
    for dagger_round, start in enumerate(starts, start=2):
        ax.axvline(start, **MARKS, label=ROUND_STARTS if dagger_round == 2 else None)
        ax.text(start, 1, f" round {dagger_round}", transform=ax.get_xaxis_transform(),
                va="top", fontsize="x-small", color=MARKS["color"])


def plot_survival(found: dict, run_names: dict, difficulty: str, path: Path) -> bool:
    """survival_<env>.png: the fraction of held-out episodes still flying at each step, per
    run (the homework's DAgger: every round; the other DAgger methods: their last), with the
    steps at which double-gap pipes reach the bird marked and as the x-axis' ticks."""
    recorded = _recorded(found, run_names, difficulty, "lengths")
    if not recorded:
        return False
    fig, ax = plt.subplots(figsize=(10, 4.5))
    t = np.arange(MAX_EPISODE_STEPS + 1)
    ax.axhline(1, **EXPERT_STYLE, linewidth=1.5, label="expert: every episode survives")
    for run_name, method, res in recorded:
        rounds = sorted({int(r) for r in res.column("round")})
        for dagger_round in rounds:
            flown = episodes(res, dagger_round)
            last = dagger_round == rounds[-1]
            if flown is None or not (last or run_name == "dagger"):
                continue  # the other DAgger methods: their last round only
            name = label(run_name, method)
            if method in DAGGER_METHODS:
                name += f" round {dagger_round}" + (" (BC)" if dagger_round == 1 else "")
            ax.step(t, still_flying(*flown), where="post", linewidth=2 if last else 1.5,
                    **(round_style(dagger_round, rounds[-1]) if run_name == "dagger"
                       else style(run_name)), label=f"{name} ({len(flown[0])} episodes)")
    arrivals = double_gap_arrivals(difficulty, float(recorded[0][2].meta.get(
        "pipe_speed", DEFAULT_PIPE_SPEED)))
    for step in arrivals:
        ax.axvline(step, **MARKS, label="a double-gap pipe reaches the bird"
                   if step == arrivals[0] else None)
    ax.set_xticks([0, *arrivals, MAX_EPISODE_STEPS])
    ax.set_xlim(0, MAX_EPISODE_STEPS)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("step")
    ax.set_ylabel("fraction of held-out episodes\nstill flying")
    legend_outside(ax)
    ax.set_title(f"When the episodes die, {difficulty} mode")
    save_figure(fig, path)
    return True
