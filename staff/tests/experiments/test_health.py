"""Health checks after a run (experiments/health.py): never a bug for a healthy run, and
the right blank named for the known mistakes."""


import numpy as np
import pytest

from support import TINY_DAGGER, run_cli
from experiments.knobs import changed_since_recorded
from provided.measured_bands import MEASURED
from provided.bands import BANDS
from experiments.health import check_results
from experiments.results import with_episode_ci, write_results
from provided.chunks import ACTION_CHUNK
from provided.settings import settings_for, to_json
from grader.trusted.assignment import copy_project


@pytest.fixture(autouse=True)
def bands_measured_under_todays_knobs(monkeypatch):
    # The checks against the bands are under test here, not the record: health reads a
    # record made under today's knobs (after a knob's change the real one is stale, and
    # health rightly gives no verdict from it).
    import experiments.health
    from experiments.knobs import conditions

    today = conditions()
    monkeypatch.setattr(experiments.health, "stale_band",
                        lambda band: [] if band is None else changed_since_recorded(band, today))


def results_file(tmp_path, method, difficulty, means_by_seed, sizes=None, settings=None):
    """A results file as a run with these per-seed means (rounds) would write it."""
    rows = []
    for seed, means in enumerate(means_by_seed):
        means = means if isinstance(means, list) else [means]
        counts = sizes or [19620 + 6000 * r for r in range(len(means))]
        rows += [with_episode_ci({"round": r + 1, "mean": m, "std": 10.0, "n_episodes": 100,
                                  "n_samples": n}, seed)
                 for r, (m, n) in enumerate(zip(means, counts))]
    path = tmp_path / f"{method}_{difficulty}.txt"
    write_results(path, {"method": method, "env": difficulty, "seed": "0",
                         "settings": to_json(settings or settings_for(method, {}, difficulty))},
                  rows)
    return path


def health(tmp_path, *args, **kwargs) -> list[str]:
    return check_results(results_file(tmp_path, *args, **kwargs), tmp_path / "checkpoints")


@pytest.mark.parametrize("band", BANDS, ids=lambda band: band.name)
def test_no_measured_healthy_run_is_called_a_bug(tmp_path, band):
    # The figures bench_bands recorded with the default settings, on every instruction set.
    if changed_since_recorded(band):
        pytest.skip(f"{band.name}: provided/measured_bands.py was not measured under today's "
                    f"constants (staff/tests/provided/test_bands.py says which)")
    for isa in band.isas:
        lines = health(tmp_path, band.method, band.env, MEASURED[(isa, band.name)])
        assert lines and not [line for line in lines if "likely bug" in line], (isa, lines)


def test_a_broken_bc_loss_is_named_on_easy_and_a_broken_flow_on_hard(tmp_path):
    assert any("likely bug" in line and "bc_loss" in line
               for line in health(tmp_path, "bc_reg", "easy", [310]))
    flow = health(tmp_path, "bc_flow", "hard", [240])
    assert any("likely bug" in line and "flow_matching_loss" in line and "euler_sample" in line
               for line in flow)


def test_a_dagger_round_without_new_pairs_names_rollout_and_relabel(tmp_path):
    lines = health(tmp_path, "dagger", "hard", [[240, 240, 240, 240, 240]],
                   sizes=[19620, 19620, 19620, 19620, 19620])
    assert any(line.startswith("health: likely bug: no new pairs in round 2: "
                               "rollout_and_relabel returned nothing") for line in lines)


def test_dagger_stuck_below_500_names_the_deterministic_expert(tmp_path):
    lines = health(tmp_path, "dagger", "hard", [[240, 250, 238, 260, 245]])
    assert any("likely bug" in line and "DeterministicExpert.act" in line for line in lines)


def test_a_dagger_dip_beyond_the_bands_max_drop_is_named_with_the_readmes_figure(tmp_path):
    from provided.bands import band_of

    drop = band_of("dagger", "hard").max_drop  # the README's "no round more than ... below"
    top = 1000 - 50
    within = health(tmp_path, "dagger", "hard", [[300, top, top - drop + 10, 1000, 1000]])
    beyond = health(tmp_path, "dagger", "hard", [[300, top, top - drop - 10, 1000, 1000]])
    assert not [line for line in within if "more than the expected" in line], within
    assert any(f"round 3 fell by {drop + 10:.0f}, more than the expected at most {drop:g}" in line
               for line in beyond), beyond
    assert not [line for line in beyond if "likely bug" in line], "a dip is not a bug"


def test_other_settings_get_no_verdict_from_the_expected_figures(tmp_path):
    settings = settings_for("bc_reg", {"steps": 5}, "easy")
    lines = health(tmp_path, "bc_reg", "easy", [310], settings=settings)
    assert lines and not any("likely bug" in line for line in lines)
    assert "not apply" in lines[0]


def test_a_knob_changed_since_the_bands_were_measured_gets_no_verdict_from_them(tmp_path,
                                                                              monkeypatch):
    import env.flappy
    from experiments.knobs import home
    from provided.bands import band_of

    # Under other constants a reference run may leave a band (the experts committing 1.5x
    # earlier put DAgger's round 1 at 714 on seed 1): the band cannot judge it.
    monkeypatch.setattr(env.flappy, "GUST_STD", env.flappy.GUST_STD * 2)
    high = band_of("dagger", "hard").first[1]
    for method, difficulty, means in (("bc_reg", "easy", [310]),
                                      ("dagger", "hard", [[high + 50, 240, 240, 240, 240]])):
        lines = health(tmp_path, method, difficulty, means)
        assert lines[0].startswith(f"health: the bands were measured under other constants "
                                   f"(GUST_STD ({home('GUST_STD')}): ") and (
            f"re-measure them with the staff's bench_bands --record --bands "
            f"{method}_{difficulty}") in lines[0], lines
        assert not [line for line in lines if "likely bug" in line], lines


def run_tiny_dagger(tree, results) -> list[str]:
    out = run_cli("--method", "dagger", "--rounds", "2", "--results-dir", str(results),
                  *TINY_DAGGER, cwd=tree)
    assert out.returncode == 0, out.stderr
    return [line for line in out.stdout.splitlines() if line.startswith("health")]


@pytest.mark.parametrize("mutant, blank", [
    (None, None),
    ("det expert lower gap", "DeterministicExpert.act"),
    ("det expert never commits", "DeterministicExpert.act"),
    ("policy actions stored", "rollout_episode"),
])
def test_tiny_runs_of_known_mistakes_name_their_blank_and_the_reference_none(tmp_path, mutant,
                                                                            blank):
    copy_project(tmp_path / "tree")
    if mutant is not None:
        # The staff's known mistakes; the student handout has no staff/mutation_check.py.
        mutants = pytest.importorskip("staff.mutation_check").MUTANTS
        file_name, old, new, _ = next(m for m in mutants if m[3] == mutant)
        path = tmp_path / "tree" / file_name
        path.write_text(path.read_text().replace(old, new))
    lines = run_tiny_dagger(tmp_path / "tree", tmp_path / "results")
    bugs = [line for line in lines if "likely bug" in line]
    if mutant is None:
        assert lines and not bugs, lines
    else:
        assert bugs and blank in bugs[0], lines


def test_several_seeds_are_checked_one_by_one(tmp_path):
    lines = health(tmp_path, "bc_reg", "easy", [1000, 320])
    assert lines[0].startswith("health, seed 0: ") and "likely bug" not in lines[0]
    assert lines[1].startswith("health, seed 1: likely bug: ")


# ---- the checks that read the records (the loss, the episodes) -------------------------

def recorded(tmp_path, name: str):
    """One of the recorded results files of staff/tests/experiments/health_records.py, written out."""
    from health_records import RECORDED

    path = tmp_path / name / f"{name.split('__')[0]}.txt"
    path.parent.mkdir()
    path.write_text(RECORDED[name])
    return check_results(path, tmp_path / "no-checkpoints")


@pytest.mark.parametrize("name", ["bc_reg_hard__reference", "dagger_hard__reference",
                                  "bc_flow_hard__reference"])
def test_the_reference_s_recorded_runs_get_no_likely_bug(tmp_path, name):
    lines = recorded(tmp_path, name)
    assert any("training loss fell" in line for line in lines), lines
    assert not [line for line in lines if "likely bug" in line], lines


def test_a_bc_loss_that_broadcasts_does_not_fall_and_is_named(tmp_path):
    lines = recorded(tmp_path, "bc_reg_hard__bc_broadcast")
    assert any(line.startswith("health: likely bug: the training loss did not fall")
               and "bc_loss" in line for line in lines), lines


def test_a_wall_is_named_where_almost_every_episode_dies_and_nowhere_else(tmp_path):
    bc = recorded(tmp_path, "bc_reg_hard__reference")
    assert any("every episode hits the wall at the first double-gap pipe" in line
               for line in bc), "BC's lesson is a wall"
    dagger = recorded(tmp_path, "dagger_hard__reference")
    assert not any("round 5:" in line and "wall" in line for line in dagger), dagger
    never_commits = recorded(tmp_path, "dagger_hard__det_expert_never_commits")
    assert any(line.startswith("health: round 5: ") and "every episode hits the wall at the "
               "first double-gap pipe" in line for line in never_commits), never_commits


def test_a_flow_loss_outside_the_measured_range_names_flow_matching_loss(tmp_path):
    lines = recorded(tmp_path, "bc_flow_hard__flow_sum")
    assert any(line.startswith("health: likely bug: flow_matching_loss ends at")
               for line in lines), lines


def test_dagger_round_1_above_the_band_is_flagged(tmp_path):
    from provided.bands import band_of

    high = band_of("dagger", "hard").first[1]
    lines = health(tmp_path, "dagger", "hard", [[high + 50, 900, 1000, 1000, 1000]])
    assert any(line.startswith(f"health: likely bug: round 1 ({high + 50:.0f}) is above the "
                               f"expected") and "bc_loss" in line for line in lines), lines
    assert not any("round 1" in line and "likely bug" in line
                   for line in health(tmp_path, "dagger", "hard", [[high, 900, 1000, 1000, 1000]]))


def test_a_nan_loss_names_the_blank_with_any_settings(tmp_path):
    from experiments.health import loss_health

    nan = (1, np.array([10.0, 20.0]), np.array([0.5, np.nan]))
    lines = loss_health("bc_flow", "hard", settings_for("bc_flow", {"steps": 20}), [nan])
    assert lines == [lines[0]] and lines[0].startswith("likely bug: the training loss is nan by "
                                                       "step 20; check flow_matching_loss")


def test_a_flow_dagger_has_no_band_and_its_labels_are_not_checked_as_the_homeworks(tmp_path):
    for method in ("dagger_flow", "dagger_flow_det", "dagger_flow_near"):
        lines = health(tmp_path, method, "hard", [[992, 857, 746]])
        assert any(f"no expected band for {method}" in line for line in lines), lines
        assert not any("likely bug" in line for line in lines), lines


def test_a_run_replanning_at_another_interval_gets_no_verdict_from_the_bands(tmp_path):
    path = results_file(tmp_path, "bc_flow", "hard", [400])
    text = path.read_text().replace("# method: bc_flow", "# method: bc_flow_replan1\n# execute_steps: 1")
    path.write_text(text)
    lines = check_results(path, tmp_path / "checkpoints")
    assert "re-planning every 1 steps" in lines[0] and not any("likely bug" in l for l in lines)


def test_a_loss_that_does_not_fall_is_a_bug_at_any_settings_after_hundreds_of_steps():
    from experiments.health import FALL_TELLS_AFTER, loss_health

    flat = np.full(50, 0.25)
    settings = settings_for("bc_reg", {"steps": 1499})  # not the defaults
    long = loss_health("bc_reg", "hard", settings, [(1, np.linspace(30, 1499, 50), flat)])
    assert len(long) == 1 and long[0].startswith("likely bug: the training loss did not fall in "
                                                 "1499 steps") and "bc_loss" in long[0], long
    short = loss_health("bc_reg", "hard", settings,
                        [(1, np.linspace(1, FALL_TELLS_AFTER - 1, 50), flat)])
    assert short and "too few to tell" in short[0] and "likely bug" not in short[0], short
    assert not any("fell" in line for line in long + short), "a flat loss never 'fell'"
    falling = loss_health("bc_reg", "hard", settings, [(1, np.linspace(30, 1499, 50),
                                                        np.linspace(0.25, 0.1, 50))])
    assert falling[0].startswith("the training loss fell from 0.244 to 0.106"), falling


def test_a_flow_whose_samples_ignore_the_state_names_both_blanks():
    from experiments.health import SAMPLE_RATIO, SAMPLES_TELL_AFTER, sample_health

    ignoring = sample_health([0.1, 0.1 / (SAMPLE_RATIO + 0.05), 0.0], SAMPLES_TELL_AFTER)
    assert ignoring[0].startswith("likely bug: the flow's chunks ignore the state")
    assert "euler_sample" in ignoring[0] and "flow_matching_loss" in ignoring[0]
    outside = sample_health([0.01, 0.1, 0.003], SAMPLES_TELL_AFTER)
    assert outside[0].startswith("likely bug: 0.3% of the sampled chunks' entries lie outside")
    following = sample_health([0.1, 0.1 / (SAMPLE_RATIO - 0.05), 0.0], SAMPLES_TELL_AFTER)
    assert following[0].startswith("healthy: the flow's chunks follow the state")
    assert sample_health([0.3, 0.3, 0.0], SAMPLES_TELL_AFTER - 1) == [], "too few steps to tell"
    assert sample_health(None, SAMPLES_TELL_AFTER) == [], "a file without the record"


def test_the_sample_reading_measures_the_policys_chunks_against_the_demonstrations():
    import torch

    from experiments.health import SAMPLE_PROBES, sample_reading
    from provided.policy import ChunkPolicy

    class Constant(ChunkPolicy):
        def __init__(self, value):
            super().__init__()
            self.value = value

        def predict(self, states):
            return torch.full((len(states), ACTION_CHUNK), self.value)

    states = np.random.default_rng(0).random((2 * SAMPLE_PROBES, 4)).astype(np.float32)
    actions = np.full((2 * SAMPLE_PROBES, ACTION_CHUNK), 0.5, np.float32)
    assert sample_reading(Constant(0.5), states, actions) == [0.0, 0.0, 0.0]
    own, other, outside = sample_reading(Constant(1.25), states, actions)
    assert own == pytest.approx(0.75) and other == pytest.approx(0.75) and outside == 1.0

    class Lookup(ChunkPolicy):  # the demonstration's own chunk at each state
        def predict(self, queried):
            rows = [int(np.flatnonzero((states == s).all(axis=1))[0]) for s in queried.numpy()]
            return torch.as_tensor(varied[rows])

    varied = np.random.default_rng(1).random((2 * SAMPLE_PROBES, ACTION_CHUNK)).astype(np.float32)
    own, other, _ = sample_reading(Lookup(), states, varied)
    assert own == 0.0 and other > 0.3, "a chunk that follows the state lies nearer its own"


def test_a_flow_runs_sample_reading_reaches_its_health_lines(tmp_path):
    from experiments.health import SAMPLES_TELL_AFTER

    row = with_episode_ci({"round": 1, "mean": 990.0, "std": 10.0, "n_episodes": 100,
                           "n_samples": 0, "loss_steps": [SAMPLES_TELL_AFTER // 2, SAMPLES_TELL_AFTER],
                           "loss": [1.0, 0.02], "samples": [0.2, 0.21, 0.0]}, 0)
    path = tmp_path / "bc_flow_hard.txt"
    write_results(path, {"method": "bc_flow", "env": "hard", "seed": "0",
                         "settings": to_json(settings_for("bc_flow", {}))}, [row])
    said = check_results(path, tmp_path / "checkpoints")
    assert any("likely bug: the flow's chunks ignore the state" in line for line in said), said
