import numpy as np
import pytest

from env.flappy import MAX_EPISODE_STEPS
from experiments.results import (COLUMNS, RECORDS, SUMMARY_SEED, ResultsError, read_results,
                                   summarise, t_interval, with_episode_ci, write_results)

ROWS = [with_episode_ci({"round": 1, "mean": 239.0, "std": 0.5, "n_episodes": 100, "n_samples": 19620}, 0),
        with_episode_ci({"round": 2, "mean": 612.25, "std": 301.0, "n_episodes": 100, "n_samples": 30120}, 0)]


def seed_rows(means_by_seed: dict) -> list[dict]:
    return [with_episode_ci({"round": r, "mean": m, "std": 10.0, "n_episodes": 100, "n_samples": 5}, seed)
            for seed, means in means_by_seed.items() for r, m in enumerate(means, start=1)]


def test_results_round_trip_and_load_with_numpy(tmp_path):
    path = tmp_path / "dagger_hard.txt"
    write_results(path, {"method": "dagger", "env": "hard", "seed": 0}, ROWS)
    res = read_results(path)
    assert res.meta["method"] == "dagger" and res.columns == list(COLUMNS)
    np.testing.assert_allclose(res.column("mean"), [239.0, 612.25])
    skiprows = int(res.meta["load"].rsplit("=", 1)[1].rstrip(")"))
    data = np.loadtxt(path, comments="#", skiprows=skiprows)
    np.testing.assert_allclose(data, res.rows)
    assert not list(tmp_path.glob(".*tmp")), "no temp file is left behind"


def with_records(row: dict, lengths) -> dict:
    return {**row, "lengths": lengths, "ends": [1] * len(lengths), "loss_steps": [10, 20],
            "loss": [0.5, float("nan")]}


def test_records_follow_their_row_and_numpy_still_reads_the_rows_alone(tmp_path):
    path = tmp_path / "dagger_hard.txt"
    rows = [with_records(ROWS[0], [238, 240]), with_records(ROWS[1], [1000, 224.5])]
    write_results(path, {"method": "dagger"}, rows + [{**ROWS[1], "seed": SUMMARY_SEED}])
    lines = path.read_text().splitlines()
    header = lines.index(" ".join(COLUMNS))
    held = [name for name in RECORDS if name in rows[0]]  # all but samples, bc_flow's
    assert lines[header + 1].startswith("0 1 ") and lines[header + 6].startswith("0 2 ")
    assert [line.split()[:4] for line in lines[header + 2:header + 6]] == [
        ["#@", name, "0", "1"] for name in held], "in RECORDS' order"
    assert lines[-1].startswith("-1 2 "), "a summary row has no records"
    res = read_results(path)
    np.testing.assert_array_equal(res.record("lengths", 0, 2), [1000, 224.5])
    assert np.isnan(res.record("loss", 0, 1)[1]) and res.record("loss_steps", 0, 1).tolist() == [10, 20]
    assert res.record("lengths", 1, 1) is None and res.rounds(0) == [1, 2]
    skiprows = int(res.meta["load"].rsplit("=", 1)[1].rstrip(")"))
    np.testing.assert_array_equal(np.loadtxt(path, comments="#", skiprows=skiprows), res.rows)
    assert "#@ <name> <seed> <round> <values>" in res.meta["records"]
    # The module docstring's few lines of Python read them too.
    records = {}
    for line in open(path):
        if line.startswith("#@ "):
            name, seed, round_, *values = line[3:].split()
            records[name, int(seed), int(round_)] = [float(v) for v in values]
    assert records[("ends", 0, 2)] == [1.0, 1.0] and len(records) == 2 * len(held)


def test_a_results_file_without_records_still_reads(tmp_path):
    path = tmp_path / "bc_reg_hard.txt"
    write_results(path, {"method": "bc_reg"}, ROWS[:1])
    assert "\n#@ " not in path.read_text() and read_results(path).records == {}


@pytest.mark.parametrize("record", ["#@ loss 0 1 0.5 x", "#@ lossy 0 1 0.5", "#@ loss 0"])
def test_a_corrupt_record_is_one_clear_error(tmp_path, record):
    path = tmp_path / "bc_reg_hard.txt"
    path.write_text(f"round mean std n_episodes\n1 2 3 4\n{record}\n")
    with pytest.raises(ResultsError, match="line 3 is not a record"):
        read_results(path)


@pytest.mark.parametrize("text", ["", "# only metadata\n", "round mean std n_episodes\n1 2 x 4\n",
                                  "mean round\n1 2\n", "round mean std n_episodes\n1 2 3\n"])
def test_corrupt_results_file_raises_one_clear_error(tmp_path, text):
    path = tmp_path / "bc_reg_hard.txt"
    path.write_text(text)
    with pytest.raises(ResultsError, match="bc_reg_hard.txt"):
        read_results(path)


def test_missing_results_file_raises_results_error(tmp_path):
    with pytest.raises(ResultsError, match="rerun"):
        read_results(tmp_path / "nope.txt")


def test_single_seed_file_without_seed_column_still_reads(tmp_path):
    path = tmp_path / "bc_reg_hard.txt"
    path.write_text("# seed: 3\nround mean std n_episodes n_samples\n1 300 20 100 49000\n")
    res = read_results(path)
    assert res.seeds() == [3] and res.column("mean")[0] == 300
    curve = res.curve()
    assert curve["low"][0] == 280 and curve["high"][0] == 320, "one seed: the band is mean -/+ std"


def test_summary_is_mean_and_t_interval_over_seeds():
    summary = summarise(seed_rows({0: [100.0], 1: [200.0], 2: [300.0]}))
    assert len(summary) == 1 and summary[0]["seed"] == SUMMARY_SEED
    assert summary[0]["mean"] == 200.0 and summary[0]["std"] == 100.0
    # t_{0.975, 2} = 4.303: half-width 4.303 * 100 / sqrt(3) = 248.4
    assert summary[0]["ci95_high"] - 200.0 == pytest.approx(248.4, abs=0.1)
    assert summary[0]["n_episodes"] == 300


def test_summary_skips_rounds_that_not_every_seed_finished():
    summary = summarise(seed_rows({0: [100.0, 500.0], 1: [200.0]}))
    assert [r["round"] for r in summary] == [1]


def test_single_seed_has_no_summary_rows():
    assert summarise(seed_rows({4: [100.0, 200.0]})) == []


def test_multi_seed_file_curve_is_the_summary_rows_mean_and_interval(tmp_path):
    rows = seed_rows({0: [100.0, 900.0], 1: [300.0, 1000.0]})
    path = tmp_path / "dagger_hard.txt"
    write_results(path, {"method": "dagger", "seed": "0 1"}, rows + summarise(rows))
    res = read_results(path)
    assert res.seeds() == [0, 1]
    curve = res.curve()
    np.testing.assert_allclose(curve["mean"], [200.0, 950.0])
    summary = res.column("seed") == SUMMARY_SEED
    np.testing.assert_allclose(curve["low"], res.column("ci95_low")[summary])
    np.testing.assert_allclose(curve["high"], res.column("ci95_high")[summary])
    assert (curve["low"] < curve["mean"]).all() and "ci95" in res.meta


def test_intervals_in_a_results_file_stay_within_the_possible_lengths(tmp_path):
    # 982 +- 108 over 100 episodes reached 1003.56; seeds at 10 and 200 reach below 0.
    rows = [with_episode_ci({"round": 1, "mean": 982.02, "std": 108.005, "n_episodes": 100,
                             "n_samples": 5}, 0),
            *seed_rows({1: [10.0, 900.0], 2: [200.0, 1000.0]})]
    path = tmp_path / "dagger_hard.txt"
    write_results(path, {"method": "dagger"}, rows + summarise(rows[1:]))
    res = read_results(path)
    low, high = res.column("ci95_low"), res.column("ci95_high")
    assert (low >= 0).all() and (high <= MAX_EPISODE_STEPS).all()
    assert high[0] == MAX_EPISODE_STEPS and low[0] == pytest.approx(960.482), "only the end past 1000 moves"
    assert (res.column("seed") == SUMMARY_SEED).sum() == 2 and low.min() == 0
    assert f"[0, {MAX_EPISODE_STEPS}]" in res.meta["ci95"]


def test_a_single_seed_band_stays_within_the_possible_lengths(tmp_path):
    path = tmp_path / "bc_reg_hard.txt"
    path.write_text("# seed: 0\nround mean std n_episodes n_samples\n1 982 108 100 49000\n"
                    "2 40 60 100 49000\n")
    curve = read_results(path).curve()
    np.testing.assert_allclose(curve["low"], [874, 0])
    np.testing.assert_allclose(curve["high"], [MAX_EPISODE_STEPS, 100])


def test_episode_interval_of_a_seed_row_uses_its_std_and_count():
    low, high = t_interval(500.0, std=100.0, n=100)
    assert high - 500.0 == pytest.approx(1.984 * 100 / np.sqrt(99), rel=1e-3)
