"""Replays of the saved policies: an episode as a GIF, and where they fly near a pipe.

    python main.py --render dagger --env hard    # results/dagger_hard.gif
    python main.py --plot                        # also distribution_shift_<env>.png and
                                                 # coverage_<env>.png from DAgger's checkpoints

Both read the checkpoints in results/checkpoints/ (and play their policies again) instead
of retraining; results_plots.py draws the results files. Colours: palette.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no window
import imageio.v3 as iio  # noqa: E402
import matplotlib.colors  # noqa: E402
import matplotlib.lines  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
# Pillow draws the GIF's caption: text needs a font, and numpy has none.
from PIL import Image, ImageDraw, ImageFont  # noqa: E402

from provided.files import write_atomically  # noqa: E402
from experiments.checkpoints import (checkpoint_config, checkpoint_path, data_path,  # noqa: E402
                                       load_checkpoint, load_data, load_policy, saved_rounds,
                                       saved_seeds)
from experiments.palette import (COLOURS, CRASH, EXPERT, EXPERT_STYLE, LABELS, colour,  # noqa: E402
                                 label, round_style, save_figure, style)
from provided.chunks import EXECUTE_STEPS  # noqa: E402
from env.flappy import (ACTION_MEANING, BIRD_RADIUS, BIRD_X, DOUBLE_GAP_CENTRES,  # noqa: E402
                        GAP_HALF_HEIGHT, MAX_EPISODE_STEPS, PIPE_SPACING, PIPE_WIDTH)
from env.render import FRAME_SIZE  # noqa: E402
from provided.evaluation import rollout_batch  # noqa: E402
from expert import Expert, collect_expert_data  # noqa: E402
from provided.settings import DAGGER_METHODS, Run  # noqa: E402
from provided.seeds import eval_seeds  # noqa: E402

GIF_FPS = 50
FRAME_STRIDE = 2  # keep every 2nd step: half the file, still smooth at GIF_FPS
HOLD_MS = 1000    # how long the last frame stays up: time to see how the episode ended
FONT = ImageFont.load_default(size=11)
LINE_HEIGHT = 14  # pixels per caption line
CAPTION_HEIGHT = 3 * LINE_HEIGHT + 4  # the run, the episode, the step; above the frame
TEXT = "black"
# Where the pipe figures look, as the bird's centre relative to the pipe's left edge: the
# approach, and the pipe as far as the bird's centre can hit it.
NEAR_X = (-0.3, PIPE_WIDTH + BIRD_RADIUS + 0.02)


def final_checkpoint(checkpoint_dir, run: Run) -> Path:
    """The checkpoint of the policy `run` ends with (DAgger: its last round)."""
    dagger_round = run.settings.rounds if run.method in DAGGER_METHODS else None
    return checkpoint_path(checkpoint_dir, run.name, run.difficulty, run.seed, dagger_round)


def render_episode(run: Run, results_dir, train=None, progress: bool = False) -> Path:
    """Write results/<run name>_<env>.gif: the first held-out episode of the run's policy.

    Each frame shows the pipes with both gaps, the bird, and as white dots the part of the
    current chunk still to be executed before the next re-plan, under a caption naming the
    run, the episode and the step. The last frame is held for HOLD_MS and says how the
    episode ended: a crash is ringed in red.

    Args:
        run: the run whose checkpoint is replayed, on its env, pipe speed and device.
        train: called as train() when the checkpoint does not exist yet; it must create it.

    Returns:
        The GIF's path.
    """
    results_dir = Path(results_dir)
    path = final_checkpoint(results_dir / "checkpoints", run)
    if not path.exists():
        if train is None:
            raise FileNotFoundError(path)
        print(f"no checkpoint {path.name} yet: training {run.method} first", file=sys.stderr)
        train()
    policy = load_policy(path, checkpoint_config(run), run.device)
    episode_seed = eval_seeds(run.seed, 1)[0]
    frames, length = _episode_frames(policy, run.difficulty, episode_seed, run.pipe_speed,
                                     run.device, _caption(run, episode_seed), colour(run.name),
                                     progress)
    durations = [1000 / GIF_FPS] * (len(frames) - 1) + [HOLD_MS]
    gif = results_dir / f"{run.name}_{run.difficulty}.gif"
    write_atomically(gif, lambda f: iio.imwrite(f, np.stack(frames), extension=".gif",
                                                duration=durations, loop=0), binary=True)
    print(f"{run.method} {run.difficulty}: held-out episode {episode_seed} lasted {length} "
          f"steps ({len(frames)} frames)")
    return gif


def _caption(run: Run, episode_seed: int) -> str:
    """The GIF's two caption lines: the run (DAgger: its final round), and the episode."""
    caption = label(run.name, run.method)
    if run.method in DAGGER_METHODS:
        caption += f", round {run.settings.rounds}"
    return f"{caption}\n{run.difficulty} mode, held-out env seed {episode_seed}"


def _episode_frames(policy, difficulty: str, episode_seed: int, pipe_speed: float, device,
                    caption: str, swatch: str, progress: bool) -> tuple[list[np.ndarray], int]:
    """Play one episode: its captioned frames (every FRAME_STRIDE-th step, then the end)
    and its length."""
    frames, batch = [], None

    def on_step(stepped, live, chunks, k):
        nonlocal batch
        batch = stepped  # rollout_batch steps this one object: after it returns, the end
        if batch.steps[0] % FRAME_STRIDE == 0:
            frame = batch.frame(0, plan=chunks[0, k:EXECUTE_STEPS])
            frames.append(gif_frame(frame, caption, swatch, f"step {batch.steps[0]}"))

    length = int(rollout_batch(policy, difficulty, [episode_seed], pipe_speed, device,
                               progress=progress, on_step=on_step)[0])
    frames.append(end_frame(batch.frame(0), caption, swatch, length, float(batch.bird_y[0])))
    return frames, length


def gif_frame(frame: np.ndarray, caption: str, swatch: str, status: str) -> np.ndarray:
    """One frame of the GIF under a white strip: the method's colour, the caption, the status.

    Args:
        frame: uint8 (FRAME_SIZE, FRAME_SIZE, 3), as FlappyBirdBatch.frame draws it.
        caption: two lines: the run, and the episode.
        swatch: the method's colour ("#RRGGBB"), drawn before its name.
        status: the third line, e.g. "step 120".

    Returns:
        uint8 (CAPTION_HEIGHT + FRAME_SIZE, FRAME_SIZE, 3).
    """
    return np.asarray(_captioned(Image.fromarray(frame), caption, swatch, status)[0])


def end_frame(frame: np.ndarray, caption: str, swatch: str, length: int, bird_y: float) -> np.ndarray:
    """The GIF's last frame, as `gif_frame` but saying how the episode ended.

    Args:
        frame: uint8 (FRAME_SIZE, FRAME_SIZE, 3), the state the episode ended in.
        caption, swatch: as for `gif_frame`.
        length: the episode's length; under MAX_EPISODE_STEPS it ended in a crash, which
            is ringed in CRASH red at the bird and named in the status line.
        bird_y: the bird's height at the end.

    Returns:
        uint8 (CAPTION_HEIGHT + FRAME_SIZE, FRAME_SIZE, 3).
    """
    if length >= MAX_EPISODE_STEPS:
        return gif_frame(frame, caption, swatch,
                         f"step {length}: survived all {MAX_EPISODE_STEPS} steps")
    picture = Image.fromarray(frame)
    x, y, radius = BIRD_X * FRAME_SIZE, (1 - bird_y) * FRAME_SIZE, 2 * BIRD_RADIUS * FRAME_SIZE
    ImageDraw.Draw(picture).ellipse((x - radius, y - radius, x + radius, y + radius),
                                    outline=CRASH, width=3)
    status = f"step {length}: "
    image, draw = _captioned(picture, caption, swatch, status)
    draw.text((4 + draw.textlength(status, font=FONT), 2 + 2 * LINE_HEIGHT), "crash",
              fill=CRASH, font=FONT)
    return np.asarray(image)


def _captioned(picture: Image.Image, caption: str, swatch: str, status: str):
    """`picture` under the caption strip; (the PIL image, an ImageDraw on it)."""
    image = Image.new("RGB", (FRAME_SIZE, CAPTION_HEIGHT + FRAME_SIZE), "white")
    image.paste(picture, (0, CAPTION_HEIGHT))
    draw = ImageDraw.Draw(image)
    draw.rectangle((4, 4, LINE_HEIGHT, LINE_HEIGHT), fill=swatch)
    for row, line in enumerate([*caption.split("\n"), status]):
        # The first line starts after the swatch.
        draw.text((LINE_HEIGHT + 4 if row == 0 else 4, 2 + row * LINE_HEIGHT), line,
                  fill=TEXT, font=FONT)
    return image, draw


def _dagger_rounds(checkpoint_dir, difficulty: str):
    """The lowest seed with DAgger checkpoints, its rounds' paths and its saved config."""
    seeds = saved_seeds(checkpoint_dir, "dagger", difficulty)
    if not seeds:
        return None
    paths = saved_rounds(checkpoint_dir, "dagger", difficulty, seeds[0])
    config = load_checkpoint(paths[-1], {"run": "dagger", "env": difficulty})["config"]
    return seeds[0], paths, config


def centre_x(states: np.ndarray) -> np.ndarray:
    """The bird's centre relative to its next pipe's left edge, float32 (N,), from states (N, 4)."""
    return -states[:, 3] * PIPE_SPACING


def collision_walls() -> list[tuple[float, float, float, float]]:
    """Where the bird's centre hits a double-gap pipe: boxes (x_low, x_high, y_low, y_high).

    x as in `centre_x`. The bird is a disc of BIRD_RADIUS, so its centre hits a wall
    BIRD_RADIUS before the wall itself: each wall is widened by it and each gap narrowed by
    it, as in env.flappy.pipe_collision.
    """
    upper, lower = DOUBLE_GAP_CENTRES
    clearance = GAP_HALF_HEIGHT - BIRD_RADIUS
    x_low, x_high = -BIRD_RADIUS, PIPE_WIDTH + BIRD_RADIUS
    return [(x_low, x_high, upper + clearance, 1.0),
            (x_low, x_high, lower + clearance, upper - clearance),
            (x_low, x_high, 0.0, lower - clearance)]


def rollout_states(policy, difficulty: str, seeds, pipe_speed: float, device):
    """One episode per seed, recorded for the pipe figures.

    Returns:
        states: list of float32 arrays (length_i, 4), the state before each step.
        crashes: float32 (C, 4), the state each crashed episode ended in, the bird inside
            the wall: the states before each step stop one step short of it.
    """
    batch = None

    def keep(stepped, live, chunks, k):
        nonlocal batch
        batch = stepped  # rollout_batch steps this one object: after it returns, the end

    lengths, states = rollout_batch(policy, difficulty, seeds, pipe_speed, device,
                                    record_states=True, on_step=keep)
    return states, batch.obs()[lengths < MAX_EPISODE_STEPS]


def _near_double_pipe(states: np.ndarray) -> np.ndarray:
    """Mask of states whose next pipe has two gaps and is close: where the choice happens."""
    x = centre_x(states)
    return (states[:, 1] != states[:, 2]) & (x > NEAR_X[0]) & (x < NEAR_X[1])


def _draw_double_pipe(ax) -> None:
    for x_low, x_high, y_low, y_high in collision_walls():
        ax.fill_between([x_low, x_high], y_low, y_high, color="dimgrey", alpha=0.5, linewidth=0,
                        label="pipe walls, widened by\nthe bird's radius" if y_low == 0.0 else None)
    ax.set_xlim(*NEAR_X)
    ax.set_ylim(0, 1)
    ax.set_xlabel("bird's centre relative to the pipe")


def _trajectories(ax, episodes, line_style: dict, alpha: float, name: str) -> None:
    """Draw each episode's approach to double-gap pipes as lines, in `line_style` (colour
    and line style, as palette.style gives them)."""
    first = True
    for states in episodes:
        x = centre_x(states)
        near = _near_double_pipe(states)
        # Split where a new pipe comes into view (x jumps back) or the bird is elsewhere.
        breaks = np.flatnonzero(np.diff(x) < 0) + 1
        for segment in np.split(np.arange(len(states)), breaks):
            segment = segment[near[segment]]
            if len(segment) < 2:
                continue
            ax.plot(x[segment], states[segment, 0], **line_style, alpha=alpha, linewidth=1,
                    label=name if first else None)
            first = False


def _crashes(ax, crashes: np.ndarray, earlier: bool = False) -> None:
    """Mark where each crash near a double-gap pipe happened: a red x, or for round 1's
    crashes drawn behind a later round's (`earlier`), a faded hollow red circle."""
    near = crashes[_near_double_pipe(crashes)]
    mark = dict(marker="o", markerfacecolor="none", alpha=0.5, markersize=5) if earlier \
        else dict(marker="x")
    ax.plot(centre_x(near), near[:, 0], color=CRASH, linestyle="none",
            label=CRASHES[earlier], **mark)


# The legend's names of the crash marks, the panel's own (False) and round 1's behind them.
CRASHES = {False: "a crash of the panel's policy", True: "round 1's crashes, behind a later round's"}


def _legend(fig) -> None:
    """One legend for every panel, under them: each line and mark once, lines opaque and
    thick so that each shows its colour and dash pattern as every other figure does."""
    handles = {}
    for ax in fig.axes:
        for handle, name in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(name, handle)
    # The paths first, then the walls and the crash marks.
    handles = dict(sorted(handles.items(), key=lambda item: not _is_path(item[1])))
    legend = fig.legend(handles.values(), handles.keys(), loc="outside lower center",
                        ncols=min(len(handles), 4), fontsize="small", handlelength=5)
    for line in legend.get_lines():
        line.set_alpha(1)
        line.set_linewidth(2)


def plot_distribution_shift(results_dir, difficulty: str, episodes: int = 20, device="cpu") -> list[Path]:
    """distribution_shift_<env>.png and coverage_<env>.png from DAgger's checkpoints.

    The first panel also shows `bc_det`'s policy of the same seed when its checkpoint exists.

    Returns:
        The paths written (none if there are no DAgger checkpoints for this env).
    """
    checkpoint_dir = Path(results_dir) / "checkpoints"
    found = _dagger_rounds(checkpoint_dir, difficulty)
    if found is None:
        return []
    seed, paths, config = found
    flown = replay_near_pipes(checkpoint_dir, difficulty, seed, paths, config, episodes, device)
    written = [Path(results_dir) / f"distribution_shift_{difficulty}.png"]
    _plot_shift(flown, difficulty, seed, episodes, written[0])
    data = data_path(checkpoint_dir, "dagger", difficulty, seed)
    if data.exists():
        states, _ = load_data(data, config["round"])
        # The aggregate is demos, then each round's rollouts, in order; rows say where each ends.
        ends = [int(row["n_samples"]) for row in config["rows"]]
        if ends[-1] == len(states):
            written.append(Path(results_dir) / f"coverage_{difficulty}.png")
            _plot_coverage(states, ends, difficulty, seed, written[-1])
    return written


def replay_near_pipes(checkpoint_dir, difficulty: str, seed: int, paths: list[Path], config: dict,
                      episodes: int, device) -> dict:
    """The episodes the distribution-shift figure draws, on `episodes` held-out seeds.

    Args:
        paths: DAgger's round checkpoints of training seed `seed`, rounds 1, 2, ...
        config: the last round's checkpoint config (its pipe speed is every replay's).

    Returns:
        {"expert": its states per episode, "rounds": (states, crashes) per DAgger round as
        `rollout_states` gives them, "bc_det": the same for bc_det's policy of the seed,
        or None where it was not trained}.
    """
    seeds = eval_seeds(seed, episodes)
    command = ACTION_MEANING[difficulty]
    expert = [collect_expert_data(difficulty, 1, s, expert=Expert(seed=s, command=command))[0]
              for s in seeds]

    def replay(path, run: str):
        policy = load_policy(path, {"run": run, "env": difficulty, "seed": seed}, device)
        return rollout_states(policy, difficulty, seeds, config["pipe_speed"], device)

    # BC on the deterministic expert's demos, if it was run with the same seed: in drift mode
    # it is the run that shows distribution shift alone (its labels have one mode).
    bc_det = checkpoint_path(checkpoint_dir, "bc_det", difficulty, seed)
    return {"expert": expert, "rounds": [replay(path, "dagger") for path in paths],
            "bc_det": replay(bc_det, "bc_det") if bc_det.exists() else None}


def _is_path(handle) -> bool:
    """Whether a legend handle is a drawn line (not a mark or the walls)."""
    return isinstance(handle, matplotlib.lines.Line2D) and handle.get_linestyle() != "None"


def _plot_shift(flown: dict, difficulty: str, seed: int, episodes: int, path: Path) -> None:
    """Panel 0: the expert and BC (DAgger's round 1); then one panel per later DAgger round
    over round 1's states. Each round in its own colour and style (palette.round_style)."""
    rounds = flown["rounds"]
    fig, axes = plt.subplots(1, len(rounds), figsize=(3 * len(rounds), 4.2), sharey=True,
                             layout="constrained")  # the legend under the panels
    axes = np.atleast_1d(axes)
    bc_states, bc_crashes = rounds[0]
    first = {"line_style": round_style(1, len(rounds)), "name": "DAgger round 1 (BC)"}
    _draw_double_pipe(axes[0])
    _trajectories(axes[0], bc_states, alpha=1, **first)
    if flown["bc_det"] is not None:
        _trajectories(axes[0], flown["bc_det"][0], style("bc_det"), 0.6, LABELS["bc_det"])
        _crashes(axes[0], flown["bc_det"][1])
    _trajectories(axes[0], flown["expert"], EXPERT_STYLE, 0.4, "expert (random gap)")
    _crashes(axes[0], bc_crashes)
    axes[0].set_title("expert vs BC (round 1)")
    axes[0].set_ylabel("bird height")
    for dagger_round, (ax, (states, crashes)) in enumerate(zip(axes[1:], rounds[1:]), start=2):
        _draw_double_pipe(ax)
        _trajectories(ax, bc_states, alpha=0.3, **first)
        _crashes(ax, bc_crashes, earlier=True)
        _trajectories(ax, states, round_style(dagger_round, len(rounds)), 0.6,
                      f"DAgger round {dagger_round}")
        _crashes(ax, crashes)
        ax.set_title(f"DAgger round {dagger_round}")
    _legend(fig)
    fig.suptitle(f"Where the policies fly near double-gap pipes, {difficulty} mode, {episodes} "
                 f"held-out episodes (seed {seed})")
    save_figure(fig, path, tight=False)


def _plot_coverage(states, ends, difficulty, seed, path) -> None:
    """One 2-D histogram per part of the aggregate (the demos, then each round's rollouts),
    all on one count scale, the expert's in its black and the rounds' in DAgger's colour."""
    fig, axes = plt.subplots(1, len(ends), figsize=(3 * len(ends) + 1, 3.4), sharey=True,
                             layout="constrained")
    axes = np.atleast_1d(axes)
    bins = [np.linspace(*NEAR_X, 40), np.linspace(0, 1, 40)]
    near = []
    for k in range(len(ends)):
        new = states[(ends[k - 1] if k else 0):ends[k]]
        near.append(new[_near_double_pipe(new)])
    counts = [np.histogram2d(centre_x(n), n[:, 0], bins=bins)[0].max() for n in near if len(n)]
    norm = matplotlib.colors.LogNorm(1, max([2.0, *counts]))  # a few bins hold most states
    shades = {}  # colour: the image drawn in its shades, for the colourbar
    for k, (ax, new) in enumerate(zip(axes, near)):
        who = EXPERT if k == 0 else COLOURS["dagger"]
        cmap = matplotlib.colors.LinearSegmentedColormap.from_list(who, ["#FFFFFF", who])
        *_, shades[who] = ax.hist2d(centre_x(new), new[:, 0], bins=bins, cmap=cmap, norm=norm,
                                    cmin=1)
        _draw_double_pipe(ax)
        ax.set_title("expert demos" if k == 0 else f"round {k}'s rollouts", fontsize="medium")
        ax.text(0.02, 0.97, f"{len(new)} states", transform=ax.transAxes, va="top",
                fontsize="small")
    axes[0].set_ylabel("bird height")
    for who, image in shades.items():
        bar = fig.colorbar(image, ax=list(axes), pad=0.01, fraction=0.02)
        bar.set_label("states per bin, " + ("expert" if who == EXPERT else "DAgger"),
                      fontsize="small")
    fig.suptitle(f"States added to the DAgger data set near double-gap pipes ({difficulty}, "
                 f"seed {seed}); round r's rollouts are trained on in round r + 1\n"
                 f"grey: the pipe's walls, widened by the bird's radius (where its centre "
                 f"hits them)")
    save_figure(fig, path, tight=False)
