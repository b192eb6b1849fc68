"""The episode GIF, the distribution-shift figures and the palette (pictures.py)."""

import imageio.v3 as iio
import matplotlib.colors
import numpy as np

import main
from provided.runs.checkpoints import load_policy
from env.render import FRAME_SIZE
from provided.evaluation import rollout_batch
from provided.runs.pictures import COLOURS, CRASH, FRAME_STRIDE, VARIANT_COLOUR
from provided.seeds import eval_seeds

TINY = ["--eval-episodes", "2", "--demo-episodes", "2", "--steps", "5", "--no-progress",
        "--threads", "1"]


def test_render_writes_a_gif_of_the_held_out_episode_and_reuses_the_checkpoint(tmp_path, capsys):
    args = ["--render", "bc_reg", "--env", "hard", "--results-dir", str(tmp_path), *TINY]
    assert main.main(args) == 0
    assert "training bc_reg first" in capsys.readouterr().err
    checkpoint = tmp_path / "checkpoints" / "bc_reg_hard_seed0.pt"
    stamp = checkpoint.stat().st_mtime_ns
    assert main.main(args) == 0
    assert "training" not in capsys.readouterr().err and checkpoint.stat().st_mtime_ns == stamp
    frames = iio.imread(tmp_path / "bc_reg_hard.gif")
    policy = load_policy(checkpoint, {}, "cpu")
    length = rollout_batch(policy, "hard", [eval_seeds(0, 1)[0]])[0]
    assert frames.shape == (-(-length // FRAME_STRIDE), FRAME_SIZE, FRAME_SIZE, 3)
    assert len(np.unique(frames[0].reshape(-1, 3), axis=0)) >= 3, "sky, pipes and bird are drawn"


def test_plot_draws_distribution_shift_and_coverage_from_dagger_checkpoints(tmp_path):
    assert main.main(["--method", "dagger", "--rounds", "3", "--episodes-per-round", "2",
                      "--steps-per-round", "5", "--results-dir", str(tmp_path), *TINY]) == 0
    assert main.main(["--plot", "--results-dir", str(tmp_path)]) == 0
    for name in ("distribution_shift_hard.png", "coverage_hard.png"):
        image = iio.imread(tmp_path / name)
        assert image.ndim == 3 and image.shape[1] > image.shape[0], name


def test_plot_names_a_corrupt_checkpoint_and_still_plots_the_rest(tmp_path, capsys):
    assert main.main(["--method", "dagger", "--rounds", "2", "--episodes-per-round", "1",
                      "--steps-per-round", "5", "--results-dir", str(tmp_path), *TINY]) == 0
    (tmp_path / "checkpoints" / "dagger_hard_seed0_round2.pt").write_bytes(b"junk")
    assert main.main(["--plot", "--results-dir", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "dagger_hard_seed0_round2.pt: not a readable checkpoint" in err
    assert (tmp_path / "dagger_curve_hard.png").exists()


def test_every_method_has_its_own_colour_and_none_is_the_crash_red():
    colours = [*COLOURS.values(), VARIANT_COLOUR]
    assert len(set(colours)) == len(colours)
    crash = np.array(matplotlib.colors.to_rgb(CRASH)) * 255
    for colour in colours:
        assert np.linalg.norm(np.array(matplotlib.colors.to_rgb(colour)) * 255 - crash) > 100, colour
