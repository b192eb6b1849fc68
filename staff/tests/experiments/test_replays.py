"""Replays of saved policies: the episode GIF and the distribution-shift figures (replays.py)."""

import imageio.v3 as iio
import numpy as np
import torch
from PIL import Image, ImageSequence

import main
from support import TINY, TINY_DAGGER, figure_faults, has_colour, keep_figures
from env.batch import FlappyBirdBatch
from env.flappy import BIRD_RADIUS, BIRD_X, DEFAULT_PIPE_SPEED, MAX_EPISODE_STEPS
from env.render import FRAME_SIZE
from provided.chunks import ACTION_CHUNK
from provided.evaluation import rollout_batch
from provided.policy import ChunkPolicy
from experiments.checkpoints import load_policy
from experiments.palette import COLOURS, CRASH, round_style
from experiments.replays import (CAPTION_HEIGHT, FRAME_STRIDE, GIF_FPS, HOLD_MS, centre_x,
                                   collision_walls, end_frame, gif_frame, rollout_states)
from provided.seeds import eval_seeds

CAPTION = "DAgger, round 5\nhard mode, held-out env seed 9000000"


class Middle(ChunkPolicy):
    """Aims between the two gaps, so it flies into a double-gap pipe's middle wall."""

    def predict(self, states):
        return torch.full((len(states), ACTION_CHUNK), 0.5)


def dark_pixels(pixels: np.ndarray) -> int:
    """How many pixels are text-dark (the sky, the pipes and the bird are all light)."""
    return int((pixels.max(axis=-1) < 100).sum())


def test_render_writes_a_captioned_gif_of_the_held_out_episode_and_reuses_the_checkpoint(
        tmp_path, capsys):
    args = ["--render", "bc_reg", "--env", "hard", "--results-dir", str(tmp_path), *TINY]
    assert main.main(args) == 0
    assert "training bc_reg first" in capsys.readouterr().err
    checkpoint = tmp_path / "checkpoints" / "bc_reg_hard_seed0.pt"
    stamp = checkpoint.stat().st_mtime_ns
    assert main.main(args) == 0
    assert "training" not in capsys.readouterr().err and checkpoint.stat().st_mtime_ns == stamp
    gif = tmp_path / "bc_reg_hard.gif"
    frames = iio.imread(gif)
    length = rollout_batch(load_policy(checkpoint, {}, "cpu"), "hard", [eval_seeds(0, 1)[0]])[0]
    # Every FRAME_STRIDE-th step from step 0, then the state the episode ended in.
    assert frames.shape == (-(-length // FRAME_STRIDE) + 1, CAPTION_HEIGHT + FRAME_SIZE,
                            FRAME_SIZE, 3)
    assert len(np.unique(frames[0, CAPTION_HEIGHT:].reshape(-1, 3), axis=0)) >= 3, \
        "sky, pipes and bird are drawn"
    assert dark_pixels(frames[0, :CAPTION_HEIGHT]) > 100, "the caption is written"
    assert has_colour(frames[0, :CAPTION_HEIGHT], COLOURS["bc_reg"]), "the method's swatch"
    assert not np.array_equal(frames[0, :CAPTION_HEIGHT], frames[1, :CAPTION_HEIGHT]), \
        "the step counter moves"
    with Image.open(gif) as image:
        durations = [frame.info["duration"] for frame in ImageSequence.Iterator(image)]
    assert durations == [1000 / GIF_FPS] * (len(frames) - 1) + [HOLD_MS], "the end is held"
    assert length < MAX_EPISODE_STEPS, "a BC trained for 5 steps crashes"
    assert has_colour(frames[-1], CRASH), "the crash is marked"
    assert not any(has_colour(frame, CRASH) for frame in frames[:-1])


def test_the_last_frame_rings_a_crash_in_red_and_says_when_the_bird_survived():
    frame = FlappyBirdBatch("hard", [0]).frame(0)
    crashed = end_frame(frame, CAPTION, COLOURS["dagger"], 238, 0.5)
    survived = end_frame(frame, CAPTION, COLOURS["dagger"], MAX_EPISODE_STEPS, 0.5)
    running = gif_frame(frame, CAPTION, COLOURS["dagger"], "step 238")
    assert crashed.shape == survived.shape == (CAPTION_HEIGHT + FRAME_SIZE, FRAME_SIZE, 3)
    assert has_colour(crashed[:CAPTION_HEIGHT], CRASH), "the word crash"
    # The ring goes round the bird, at most twice its radius from its centre, and only there.
    picture = crashed[CAPTION_HEIGHT:].copy()
    reach, centre = int(3 * BIRD_RADIUS * FRAME_SIZE), (FRAME_SIZE // 2, int(BIRD_X * FRAME_SIZE))
    around_bird = np.s_[centre[0] - reach:centre[0] + reach, centre[1] - reach:centre[1] + reach]
    assert has_colour(picture[around_bird], CRASH)
    picture[around_bird] = 0
    assert not has_colour(picture, CRASH)
    assert not has_colour(survived, CRASH) and not has_colour(running, CRASH)
    assert dark_pixels(survived[:CAPTION_HEIGHT]) > dark_pixels(running[:CAPTION_HEIGHT]), \
        "survived all 1000 steps is written after the step"


def test_crash_marks_sit_on_the_walls_widened_by_the_birds_radius():
    states, crashes = rollout_states(Middle(), "hard", eval_seeds(0, 3), DEFAULT_PIPE_SPEED, "cpu")
    assert len(crashes) == 3, "aiming between the gaps crashes every episode"
    rounding = 1e-6  # the states are float32
    for x, y in zip(centre_x(crashes), crashes[:, 0]):
        assert any(x_low - rounding <= x <= x_high and y_low <= y <= y_high
                   for x_low, x_high, y_low, y_high in collision_walls()), (x, y)
    before = centre_x(np.stack([s[-1] for s in states]))
    assert (before < -BIRD_RADIUS - rounding).all(), "the last state before the crash is short of it"


def test_plot_draws_distribution_shift_and_coverage_from_dagger_checkpoints(tmp_path, monkeypatch):
    figures = keep_figures(monkeypatch)
    assert main.main(["--method", "dagger", "--rounds", "3", "--results-dir", str(tmp_path),
                      *TINY_DAGGER]) == 0
    assert main.main(["--plot", "--results-dir", str(tmp_path)]) == 0
    for name in ("distribution_shift_hard.png", "coverage_hard.png"):
        image = iio.imread(tmp_path / name)
        assert image.ndim == 3 and image.shape[1] > image.shape[0], name
        assert not figure_faults(figures[name]), (f"{name}: {figure_faults(figures[name])}: "
                                                  f"experiments/replays.py")
    shift = tmp_path / "distribution_shift_hard.png"
    assert has_colour(shift, COLOURS["dagger"]) and has_colour(shift, round_style(1, 3)["color"])
    legend = [t.get_text() for t in figures["distribution_shift_hard.png"].legends[0].get_texts()]
    assert [r for r in (1, 2, 3) if not any(f"DAgger round {r}" in t for t in legend)] == []
    assert not any(" = " in fig.get_suptitle() for fig in figures.values()), \
        "the legends name the marks: no key in a title"


def test_plot_names_a_corrupt_checkpoint_and_still_plots_the_rest(tmp_path, capsys):
    assert main.main(["--method", "dagger", "--rounds", "2", "--episodes-per-round", "1",
                      "--steps-per-round", "5", "--results-dir", str(tmp_path), *TINY]) == 0
    (tmp_path / "checkpoints" / "dagger_hard_seed0_round2.pt").write_bytes(b"junk")
    assert main.main(["--plot", "--results-dir", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "dagger_hard_seed0_round2.pt: not a readable checkpoint" in err
    assert (tmp_path / "dagger_curve_hard.png").exists()
