"""Several training seeds in a process pool, into one results file (experiments/pool.py)."""

import numpy as np

import main
from support import TINY, interrupt_once_written
from experiments.results import RECORDS, SUMMARY_SEED, read_results


def test_seeds_in_a_pool_give_per_seed_rows_a_summary_and_the_single_seed_numbers(tmp_path):
    assert main.main(["--method", "bc_reg", "--seeds", "1", "0", "--workers", "2",
                      "--results-dir", str(tmp_path / "pool"), *TINY]) == 0
    res = read_results(tmp_path / "pool" / "bc_reg_hard.txt")
    assert res.seeds() == [0, 1] and SUMMARY_SEED in res.column("seed")
    assert "t" in res.meta["ci95"] and res.meta["seed"] == "0 1"
    assert main.main(["--method", "bc_reg", "--seed", "1", "--results-dir",
                      str(tmp_path / "one"), *TINY]) == 0
    one = read_results(tmp_path / "one" / "bc_reg_hard.txt")
    pooled = res.rows[res.column("seed") == 1]
    np.testing.assert_array_equal(pooled, one.rows,
                                  err_msg="a seed gives the same row in the pool as alone")
    for name in RECORDS:
        np.testing.assert_array_equal(res.record(name, 1, 1), one.record(name, 1, 1),
                                      err_msg=f"the workers send {name} back")
    assert len(res.record("lengths", 0, 1)) == 2 and len(res.record("loss", 0, 1)) == 5
    summary = res.rows[res.column("seed") == SUMMARY_SEED][0]
    assert summary[res.columns.index("mean")] == res.column("mean")[:2].mean()


def test_ablations_write_every_run_and_one_figure(tmp_path):
    assert main.main(["--ablations", "--seeds", "0", "--results-dir", str(tmp_path), *TINY,
                      "--rounds", "2", "--episodes-per-round", "1", "--steps-per-round", "2"]) == 0
    names = {p.name for p in tmp_path.glob("*_hard.txt")}
    assert names == {"bc_reg_hard.txt", "bc_flow_hard.txt", "dagger_hard.txt", "bc_det_hard.txt",
                     "dagger_stochastic_hard.txt", "dagger_noagg_hard.txt",
                     "dagger_beta0.5_linear_hard.txt"}
    assert (tmp_path / "ablations_hard.png").read_bytes()[:4] == b"\x89PNG"


def test_ctrl_c_stops_the_pool_and_keeps_the_finished_seeds(tmp_path):
    path = tmp_path / "dagger_hard.txt"
    code, err = interrupt_once_written(
        ["--method", "dagger", "--seeds", "0", "1", "2", "--workers", "2", "--rounds", "30",
         "--episodes-per-round", "4", "--steps-per-round", "2", "--results-dir", str(tmp_path),
         *TINY], path)
    assert code == 130 and "keeps the" in err, err
    assert "Traceback" not in err and "leaked" not in err, err
    seeds = read_results(path).seeds()
    assert 1 <= len(seeds) < 3, "the finished seeds are kept, the unfinished one is not"
