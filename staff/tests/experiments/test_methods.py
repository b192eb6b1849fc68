"""The methods as runnable experiments, their checkpoints and --resume (experiments/methods.py)."""

import numpy as np
import pytest

import dagger
import main
from support import TINY_DAGGER
from dagger import DeterministicExpert
from experiments import methods
from experiments.results import RECORDS, read_results
from provided.settings import Run, settings_for


@pytest.mark.parametrize("difficulty, command", [("hard", "height"), ("drift", "speed")])
def test_bc_det_demonstrations_come_from_the_deterministic_expert(monkeypatch, difficulty,
                                                                   command):
    experts = []
    real = methods.collect_expert_data
    monkeypatch.setattr(methods, "collect_expert_data",
                        lambda *a, expert=None, **k: experts.append(expert) or real(*a, expert=expert, **k))
    settings = settings_for("bc_det", {"demo_episodes": 1, "steps": 2, "eval_episodes": 1})
    methods.train_and_evaluate(Run("bc_det", settings, difficulty, 0.005))
    assert type(experts[0]) is DeterministicExpert and experts[0].command == command


def run_main(tmp_path, *extra, method="dagger"):
    return main.main(["--method", method, "--results-dir", str(tmp_path), *TINY_DAGGER,
                      "--rounds", "4", *extra])


def test_main_runs_the_loop_the_student_reads(tmp_path, monkeypatch):
    called = []
    real = dagger.run_dagger
    monkeypatch.setattr(dagger, "run_dagger", lambda *a, **k: called.append(a[0]) or real(*a, **k))
    assert run_main(tmp_path) == 0
    assert called == ["hard"], "python main.py --method dagger calls dagger.run_dagger"


# dagger_flow: the flow learner draws its training noise and samples from torch's generator,
# which the checkpoint keeps (training.Snapshot.torch_rng).
@pytest.mark.parametrize("method", ["dagger", "dagger_flow"])
def test_resumed_dagger_run_equals_an_uninterrupted_one(tmp_path, monkeypatch, method):
    real = dagger.run_dagger

    def killed_after_round_2(*args, on_round, **kwargs):
        def stop(snapshot):
            on_round(snapshot)
            if snapshot.round == 2:
                raise KeyboardInterrupt
        return real(*args, on_round=stop, **kwargs)

    monkeypatch.setattr(dagger, "run_dagger", killed_after_round_2)
    assert run_main(tmp_path / "a", method=method) == 130
    assert len(read_results(tmp_path / "a" / f"{method}_hard.txt").rows) == 2
    resumed = []
    monkeypatch.setattr(dagger, "run_dagger", lambda *a, resume_from, **k: resumed.append(
        resume_from.round) or real(*a, resume_from=resume_from, **k))
    assert run_main(tmp_path / "a", "--resume", method=method) == 0
    assert resumed == [2], "the run continues after round 2, it does not start over"
    monkeypatch.setattr(dagger, "run_dagger", real)
    assert run_main(tmp_path / "b", method=method) == 0
    a = read_results(tmp_path / "a" / f"{method}_hard.txt")
    b = read_results(tmp_path / "b" / f"{method}_hard.txt")
    assert list(a.column("round")) == [1, 2, 3, 4]
    np.testing.assert_array_equal(a.rows, b.rows)
    kept = set(RECORDS) - {"samples"}  # a reading of bc_flow's samples: no DAgger round has one
    assert a.records.keys() == b.records.keys() == {
        (name, 0, r) for name in kept for r in (1, 2, 3, 4)}, "the rounds before the stop keep theirs"
    for key, values in b.records.items():
        np.testing.assert_array_equal(a.records[key], values, err_msg=str(key))
    assert a.record("loss_steps", 0, 1)[-1] == 5 and a.record("loss_steps", 0, 3)[-1] == 5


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
