"""The methods as runnable experiments, their checkpoints and --resume (provided/runs/methods.py)."""

import numpy as np
import pytest

import main
from conftest import TINY_DAGGER
from dagger import DeterministicExpert
from provided.runs import methods
from provided.runs.results import read_results
from provided.settings import settings_for


@pytest.mark.parametrize("difficulty, command", [("hard", "height"), ("drift", "speed")])
def test_bc_det_demonstrations_come_from_the_deterministic_expert(monkeypatch, difficulty,
                                                                   command):
    experts = []
    real = methods.collect_expert_data
    monkeypatch.setattr(methods, "collect_expert_data",
                        lambda *a, expert=None, **k: experts.append(expert) or real(*a, expert=expert, **k))
    settings = settings_for("bc_det", {"demo_episodes": 1, "steps": 2, "eval_episodes": 1})
    methods.run_method("bc_det", difficulty, 0, settings, "cpu", 0.005)
    assert type(experts[0]) is DeterministicExpert and experts[0].command == command


def run_main(tmp_path, *extra):
    return main.main(["--method", "dagger", "--results-dir", str(tmp_path), *TINY_DAGGER,
                      "--rounds", "4", *extra])


def test_resumed_dagger_run_equals_an_uninterrupted_one(tmp_path, monkeypatch):
    real = methods.run_dagger_variant

    def killed_after_round_2(*args, on_round, **kwargs):
        def stop(row, state):
            on_round(row, state)
            if row["round"] == 2:
                raise KeyboardInterrupt
        return real(*args, on_round=stop, **kwargs)

    monkeypatch.setattr(methods, "run_dagger_variant", killed_after_round_2)
    assert run_main(tmp_path / "a") == 130
    assert len(read_results(tmp_path / "a" / "dagger_hard.txt").rows) == 2
    monkeypatch.setattr(methods, "run_dagger_variant", real)
    resumed = []
    monkeypatch.setattr(methods, "run_dagger_variant", lambda *a, resume, **k: resumed.append(resume["round"])
                        or real(*a, resume=resume, **k))
    assert run_main(tmp_path / "a", "--resume") == 0
    assert resumed == [2], "the run continues after round 2, it does not start over"
    monkeypatch.setattr(methods, "run_dagger_variant", real)
    assert run_main(tmp_path / "b") == 0
    a = read_results(tmp_path / "a" / "dagger_hard.txt")
    b = read_results(tmp_path / "b" / "dagger_hard.txt")
    assert list(a.column("round")) == [1, 2, 3, 4]
    np.testing.assert_array_equal(a.rows, b.rows)


def test_resume_with_other_settings_is_a_one_line_error(tmp_path, capsys):
    assert run_main(tmp_path) == 0
    assert run_main(tmp_path, "--resume", "--eval-episodes", "3") == 1
    err = capsys.readouterr().err
    assert "dagger_hard_seed0_round4.pt" in err and "settings" in err and "Traceback" not in err


def test_corrupt_checkpoint_on_resume_is_a_one_line_error(tmp_path, capsys):
    assert run_main(tmp_path) == 0
    (tmp_path / "checkpoints" / "dagger_hard_seed0_round4.pt").write_bytes(b"junk")
    assert run_main(tmp_path, "--resume") == 1
    assert "not a readable checkpoint" in capsys.readouterr().err


def test_fresh_run_drops_the_old_runs_rounds(tmp_path):
    assert run_main(tmp_path) == 0
    assert run_main(tmp_path, "--rounds", "2") == 0
    saved = sorted(p.name for p in (tmp_path / "checkpoints").glob("dagger_hard_seed0_round*.pt"))
    assert saved == ["dagger_hard_seed0_round1.pt", "dagger_hard_seed0_round2.pt"], (
        "rounds 3 and 4 of the earlier run must not survive to be resumed into")
