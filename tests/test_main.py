"""End-to-end CLI runs with tiny settings."""

import subprocess
import sys
from pathlib import Path

import pytest

import main
from provided.results import read_results

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--eval-episodes", "2", "--demo-episodes", "2", "--steps", "2", "--no-progress", "--threads", "1"]
TINY_DAGGER = [*TINY, "--steps-per-round", "2", "--episodes-per-round", "1"]


def run_cli(*args):
    return subprocess.run([sys.executable, str(ROOT / "main.py"), *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


def test_help_documents_every_option():
    out = run_cli("--help")
    assert out.returncode == 0
    for flag in ("--method", "--env", "--seed", "--rounds", "--episodes-per-round",
                 "--eval-episodes", "--device", "--results-dir", "--plot"):
        assert flag in out.stdout


def test_dagger_run_writes_results_and_plot_makes_pngs(tmp_path):
    code = main.main(["--method", "dagger", "--env", "hard", "--rounds", "2",
                      "--results-dir", str(tmp_path), *TINY_DAGGER])
    assert code == 0
    res = read_results(tmp_path / "dagger_hard.txt")
    assert list(res.column("round")) == [1, 2] and res.meta["seed"] == "0"
    assert "eval_seeds" in res.meta and "demo_seeds" in res.meta and "rollout_seeds" in res.meta
    assert main.main(["--method", "bc_reg", "--env", "hard", "--results-dir", str(tmp_path), *TINY]) == 0
    (tmp_path / "bc_flow_hard.txt").write_text("garbage\n")
    assert main.main(["--plot", "--results-dir", str(tmp_path)]) == 0
    for name in ("comparison_hard.png", "dagger_curve_hard.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_same_seed_gives_identical_rows(tmp_path):
    for sub in ("a", "b"):
        assert main.main(["--method", "bc_reg", "--env", "easy", "--results-dir",
                          str(tmp_path / sub), *TINY]) == 0
    a = read_results(tmp_path / "a" / "bc_reg_easy.txt").rows
    b = read_results(tmp_path / "b" / "bc_reg_easy.txt").rows
    assert (a == b).all()


@pytest.mark.parametrize("args", [["--method", "ppo"], ["--method", "dagger", "--env", "medium"],
                                  ["--method", "dagger", "--rounds", "0"],
                                  ["--method", "dagger", "--eval-episodes", "-3"],
                                  ["--method", "bc_reg", "--eval-episodes", "2000000"],
                                  ["--method", "bc_reg", "--pipe-speed", "nan"],
                                  ["--method", "bc_reg", "--seed", "-1"], []])
def test_bad_arguments_exit_2_with_a_message(args):
    out = run_cli(*args)
    assert out.returncode == 2 and "error:" in out.stderr and "Traceback" not in out.stderr


def test_plot_with_no_results_says_so_and_exits_1(tmp_path):
    out = run_cli("--plot", "--results-dir", str(tmp_path))
    assert out.returncode == 1 and "no results" in out.stdout and "Traceback" not in out.stderr


def test_device_cuda_without_cuda_is_a_one_line_error():
    import torch
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    out = run_cli("--method", "bc_reg", "--device", "cuda")
    assert out.returncode == 2 and "no CUDA" in out.stderr and "Traceback" not in out.stderr


def interrupt_once_written(args: list, path: Path) -> tuple[int, str]:
    """Run main.py with `args`, press Ctrl-C once `path` exists; (exit status, stderr)."""
    import signal
    import time

    proc = subprocess.Popen([sys.executable, str(ROOT / "main.py"), *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not path.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


def test_interrupted_dagger_run_keeps_the_finished_rounds(tmp_path):
    path = tmp_path / "dagger_hard.txt"
    code, err = interrupt_once_written(["--method", "dagger", "--rounds", "60", "--results-dir",
                                        str(tmp_path), *TINY_DAGGER], path)
    assert code == 130 and "keeps the" in err and "Traceback" not in err
    rows = read_results(path).rows
    assert 1 <= len(rows) < 60


def test_env_drift_runs_through_main_and_plots_its_figures(tmp_path):
    for method in ("dagger", "bc_det"):
        extra = TINY_DAGGER + ["--rounds", "2"] if method == "dagger" else TINY
        assert main.main(["--method", method, "--env", "drift", "--results-dir", str(tmp_path),
                          *extra]) == 0
    res = read_results(tmp_path / "dagger_drift.txt")
    assert res.meta["env"] == "drift" and list(res.column("round")) == [1, 2]
    assert main.main(["--plot", "--results-dir", str(tmp_path)]) == 0
    for name in ("dagger_curve_drift.png", "ablations_drift.png", "distribution_shift_drift.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert main.main(["--render", "dagger", "--env", "drift", "--results-dir", str(tmp_path),
                      *TINY_DAGGER, "--rounds", "2"]) == 0
    assert (tmp_path / "dagger_drift.gif").exists()
