"""What one command runs and how it stops (experiments/jobs.py)."""

import dataclasses
import os
from pathlib import Path

import bc
from grader.trusted.assignment import copy_project
from experiments import jobs
from experiments.checkpoints import CheckpointError
from provided.settings import Run, settings_for

from support import TINY as TINY_ARGS, run_cli

TINY = {"demo_episodes": 2, "steps": 5, "eval_episodes": 2}


def request(tmp_path: Path, method="bc_reg", **changes) -> jobs.Request:
    base = jobs.Request(runs=[Run(method, settings_for(method, TINY), "hard", 0.005)],
                        seeds=[0], results_dir=tmp_path, workers=1, threads=1, resume=False,
                        render=False, ablations=False, progress=False, health=True)
    return dataclasses.replace(base, **changes)


def test_a_run_writes_its_file_then_its_health_lines(tmp_path, capsys):
    assert jobs.execute(request(tmp_path)) == 0
    out = capsys.readouterr().out.splitlines()
    wrote = next(i for i, line in enumerate(out) if line.startswith("wrote "))
    assert out[wrote + 1].startswith("health: ") and (tmp_path / "bc_reg_hard.txt").exists()
    assert jobs.execute(request(tmp_path, health=False)) == 0
    assert "health" not in capsys.readouterr().out


def test_an_unfilled_blank_is_one_line_after_the_progress_bar_is_cleared(tmp_path, capsys,
                                                                         monkeypatch):
    def blank(policy, states, action_chunks):
        raise NotImplementedError("bc_loss: return the mean squared error")

    monkeypatch.setattr(bc, "bc_loss", blank)
    assert jobs.execute(request(tmp_path, progress=True)) == 1
    err = capsys.readouterr().err
    before, _, after = err.partition("error: not implemented yet: bc_loss: ")
    assert after and "\n" not in after.strip(), err
    assert before == "" or before.endswith("\r"), f"the bar was not cleared: {before!r}"


def test_a_pool_worker_shows_the_students_prints_and_names_the_file_of_a_blank(tmp_path):
    # main.py runs dagger.run_dagger as the student reads it, in the pool's workers too. A
    # worker's traceback comes back to the parent only as text: its frames are gone.
    copy_project(tmp_path)
    dagger_py = tmp_path / "dagger.py"
    start = '    """DAgger (provided, read-only)'
    assert start in dagger_py.read_text()
    dagger_py.write_text(dagger_py.read_text().replace(
        start, "    print('student print: run_dagger, seed', seed)\n" + start, 1))
    with open(tmp_path / "bc.py", "a") as f:
        f.write("\n\ndef bc_loss(policy, states, action_chunks):\n"
                "    raise NotImplementedError('bc_loss: return the mean squared error')\n")
    # Block-buffered output, as on a student's machine: the pool terminates its workers.
    quiet = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    out = run_cli("--method", "dagger", "--seeds", "0", "1", "--workers", "2", *TINY_ARGS,
                  cwd=tmp_path, env=quiet)
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr
    assert out.stderr.endswith(" (bc.py); python -m pytest tests/test_bc.py checks it\n"), (
        out.stderr)
    assert "student print: run_dagger, seed" in out.stdout, "the worker that raised printed first"


def test_ctrl_c_says_what_the_results_file_keeps(tmp_path, capsys, monkeypatch):
    def one_row_then_ctrl_c(run, seeds, recorder, *args, **kwargs):
        recorder.add(0, {"round": 1, "mean": 5.0, "std": 0.0, "n_episodes": 2, "n_samples": 3})
        raise KeyboardInterrupt

    monkeypatch.setattr(jobs, "train_seeds", one_row_then_ctrl_c)
    assert jobs.execute(request(tmp_path)) == 130
    assert "keeps the 1 finished evaluation(s)" in capsys.readouterr().err


def test_a_bad_checkpoint_is_one_line_and_exit_1(tmp_path, capsys, monkeypatch):
    def corrupt(*args, **kwargs):
        raise CheckpointError("x.pt: not a readable checkpoint; delete it")

    monkeypatch.setattr(jobs, "train_seeds", corrupt)
    assert jobs.execute(request(tmp_path)) == 1
    assert capsys.readouterr().err == "error: x.pt: not a readable checkpoint; delete it\n"

