"""The autograder's tasks (grader/sandboxed/tasks.py), run here on the reference."""

import io

import numpy as np

from grader.sandboxed.tasks import TASKS, answer
from grader.trusted.session import call
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS


def unpack(data: bytes) -> dict:
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        return {name: npz[name] for name in npz.files}


def test_every_problem_has_its_tasks():
    assert {"preflight", "bc_loss", "flow_loss", "euler", "rollout_episode",
            "rollout_and_relabel", "deterministic_expert", "run_dagger", "bc_train",
            "flow_real", "run_dagger_real"} <= set(TASKS)


def test_an_answer_is_arrays_and_an_error_is_words():
    assert bool(unpack(answer({"task": "preflight", "args": {"module": "bc"}}))["ok"])
    error = str(unpack(answer({"task": "preflight", "args": {"module": "no_such_file"}}))["error"])
    assert error.startswith("ModuleNotFoundError") and "no_such_file" in error


def test_run_dagger_hands_rollout_and_relabel_the_learner_spy_and_aggregates():
    got = unpack(answer({"task": "run_dagger", "args": {"rounds": 3}}))
    assert list(got["rounds"]) == [1, 2, 3]
    assert got["n_samples"][2] - got["n_samples"][0] == len(got["states"]) > 0
    assert list(got["envs"]) == ["hard", "hard"], "one env made with dagger.FlappyBirdEnv per round"


def test_an_error_says_the_student_function_it_was_raised_in():
    # _track_pipe (expert.py, provided) cannot unpack a 2-entry state; act is the student's.
    got = unpack(answer({"task": "deterministic_expert", "args": {"states": [[0.5, 0.7]]}}))
    assert str(got["error"]).startswith("ValueError")
    assert str(got["raised_in"]) == "DeterministicExpert.act"
    assert str(unpack(answer({"task": "preflight", "args": {"module": "no_such_file"}}))[
        "raised_in"]) == ""


def test_rollout_episode_queries_the_policy_on_the_given_device():
    # On the stand-in GPU the spy answers a float32 state there as it does on the CPU.
    for given_as in ("torch.device", "str"):
        got = unpack(answer({"task": "rollout_episode",
                             "args": {"difficulty": "hard", "seed": 0, "device": "gpu",
                                      "given_as": given_as, "spies": {"max_steps": 30}}}))
        assert "error" not in got and len(got["executed"]) == len(got["labels"]) == 30
        assert set(got["queries"]) == {"gpu float32 (1, 4)"}
        assert len(got["queries"]) == -(-30 // EXECUTE_STEPS)
        assert (np.asarray(got["executed"]) > 0.2).all(), "no tell-tale 0.05"


def test_rollout_episode_sets_dagger_execute_steps_as_asked_and_restores_it():
    import dagger

    got = unpack(answer({"task": "rollout_episode", "args": {
        "difficulty": "hard", "seed": 0, "spies": {"max_steps": 30}, "execute_steps": 3}}))
    assert len(got["queries"]) == 10 and dagger.EXECUTE_STEPS == EXECUTE_STEPS


def test_an_unknown_spy_option_is_an_error():
    got = unpack(answer({"task": "rollout_episode", "args": {
        "difficulty": "hard", "seed": 0, "spies": {"gap": 1}}}))
    assert str(got["error"]).startswith("TypeError: unknown spy options ['gap']")


def test_rollout_and_relabel_passes_every_argument_on():
    got = unpack(answer({"task": "rollout_and_relabel",
                         "args": {"difficulty": "drift", "num_episodes": 2, "seed": 5,
                                  "pipe_speed": 0.004, "action_chunk": 10}}))
    assert list(got["envs"]) == ["drift"] and list(got["pipe_speeds"]) == [0.004]
    assert list(got["seeds"]) == [5, 6] and got["actions"].shape[1:] == (10,)
    # drift's labeller commands speeds, which the deterministic expert's heights are not
    heights = unpack(answer({"task": "deterministic_expert", "args": {
        "states": got["states"][:1].tolist()}}))["labels"]
    assert got["actions"][0, 0] != heights[0]


def test_flow_tasks_run_on_the_stand_in_gpu():
    # In a student process, as the autograder runs them: the stand-in is set up before the
    # process's first backward pass (grader/sandboxed/fake_gpu.py says why).
    got = call("flow_loss", "flow", seed=0, rows=8, device="gpu")
    assert set(got["devices"]) == {"gpu"} and list(got["loss_devices"]) == ["gpu"]
    assert np.isfinite(got["losses"]).all() and got["grads"][0] != 0
    got = call("euler", "flow", seed=0, rows=4, num_steps=2, velocity=0.1, device="gpu")
    assert set(got["devices"]) == {"gpu"} and str(got["kinds"][0]) == f"Tensor (4, {ACTION_CHUNK}) gpu"
    assert got["out"].shape == (1, 4, ACTION_CHUNK)


def test_the_real_runs_train_and_sample_with_the_reference():
    # The whole-run tasks: main.py's own code, the real models at tiny settings.
    got = unpack(answer({"task": "bc_train", "args": {"steps": 3}}))
    assert str(got["train_error"]) == "" and len(got["losses"]) == 3
    got = unpack(answer({"task": "flow_real", "args": {"steps": 2, "samples": 2}}))
    assert str(got["train_error"]) == str(got["sample_error"]) == ""
    assert np.isfinite(got["losses"]).all() and got["out"].shape == (2, ACTION_CHUNK)
    assert set(got["inputs"]) == {"float32 float32"} and int(got["train_calls"]) == 2
    got = unpack(answer({"task": "run_dagger_real", "args": {"difficulty": "drift"}}))
    assert str(got["run_error"]) == "" and list(got["rounds"]) == [1, 2]
    assert list(got["envs"]) == ["drift"] and len(got["states"]) == len(got["actions"])


def test_a_real_run_that_fails_says_so_in_words():
    # A bc_loss with an in-place operation on BCPolicy's output: its backward fails, and the
    # task says how instead of raising.
    import bc
    from provided.patching import patched

    def in_place(policy, states, action_chunks):
        predicted = policy(states)
        predicted -= action_chunks
        return (predicted ** 2).mean()

    with patched(bc, bc_loss=in_place):
        got = unpack(answer({"task": "bc_train", "args": {"steps": 3}}))
    assert "error" not in got and "inplace operation" in str(got["train_error"])
    assert str(got["train_raised_in"]) == "train_bc" and len(got["losses"]) == 0
