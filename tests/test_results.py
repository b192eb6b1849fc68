import numpy as np
import pytest

from results import COLUMNS, ResultsError, read_results, write_results

ROWS = [{"round": 1, "mean": 239.0, "std": 0.5, "n_episodes": 100, "n_samples": 19620},
        {"round": 2, "mean": 612.25, "std": 301.0, "n_episodes": 100, "n_samples": 30120}]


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
