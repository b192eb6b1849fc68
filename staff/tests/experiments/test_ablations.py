"""DAgger's ablations as main.py runs them: dagger.run_dagger with stand-ins where the
student's code looks names up (experiments/ablations.py)."""

import dataclasses

import numpy as np
import pytest

import dagger
from grader.trusted.dagger_checks import OTHER_INTERVAL
from dagger import DeterministicExpert
from env.flappy import DEFAULT_PIPE_SPEED, FlappyBirdEnv
from expert import Expert
from experiments import ablations
from experiments.methods import train_and_evaluate
from experiments.mixing import ExpertMixing
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS
from provided.settings import DAGGER, FlowDaggerSettings, Run

TINY_SETTINGS = dataclasses.replace(DAGGER, rounds=3, demo_episodes=2, episodes_per_round=2,
                                    eval_episodes=2, steps=5, steps_per_round=5)


def dagger_run(method="dagger", difficulty="hard", settings=TINY_SETTINGS):
    """The rows of a tiny run of a DAgger method."""
    return train_and_evaluate(Run(method, settings, difficulty))


class Calls(list):
    spy = None  # the recording stand-in for the student's rollout_and_relabel


@pytest.fixture
def relabel_calls(monkeypatch):
    """Record, for every rollout_and_relabel call, what the student code would find under
    the names it looks up (dagger.DeterministicExpert, dagger.FlappyBirdEnv), and its size."""
    calls = Calls()
    real = dagger.rollout_and_relabel

    def spy(policy, difficulty, num_episodes, pipe_speed, seed, action_chunk, device):
        result = real(policy, difficulty, num_episodes, pipe_speed, seed, action_chunk, device)
        calls.append({"env": dagger.FlappyBirdEnv(difficulty=difficulty, pipe_speed=pipe_speed),
                      "expert": dagger.DeterministicExpert(), "n": len(result[0])})
        return result

    monkeypatch.setattr(dagger, "rollout_and_relabel", spy)
    calls.spy = spy
    return calls


def test_the_homeworks_dagger_runs_the_students_code_as_it_stands(relabel_calls):
    rows = dagger_run()
    assert all(type(c["expert"]) is DeterministicExpert for c in relabel_calls)
    assert all(type(c["env"]) is FlappyBirdEnv for c in relabel_calls)
    assert rows[2]["n_samples"] == rows[0]["n_samples"] + sum(c["n"] for c in relabel_calls)
    with ablations.ablation("dagger", "hard", TINY_SETTINGS):
        assert dagger.rollout_and_relabel is relabel_calls.spy, "nothing stands in"


def test_dagger_stochastic_relabels_with_the_random_expert(relabel_calls):
    dagger_run("dagger_stochastic")
    assert relabel_calls and all(isinstance(c["expert"], Expert) for c in relabel_calls)
    assert dagger.DeterministicExpert is DeterministicExpert, "the names are restored afterwards"
    assert dagger.rollout_and_relabel is relabel_calls.spy


def test_stochastic_labels_do_not_depend_on_how_many_labellers_student_code_makes():
    env = FlappyBirdEnv("hard")
    states = [env.reset(seed=s)[0] for s in range(40)]
    one = ablations.StochasticLabeller(seed=7)
    shared = []
    for s in states:
        one.reset()
        shared.append(one.act(np.array([s[0], 0.72, 0.28, 0.01], np.float32)))
    fresh = []
    for s in states:
        labeller = ablations.StochasticLabeller(seed=7)
        labeller.reset()
        fresh.append(labeller.act(np.array([s[0], 0.72, 0.28, 0.01], np.float32)))
    assert shared == fresh
    assert len({round(x, 3) for x in shared}) == 2, "the coin still picks either gap"


def test_dagger_noagg_replaces_the_data_each_round(relabel_calls):
    rows = dagger_run("dagger_noagg")
    assert [r["n_samples"] for r in rows[1:]] == [c["n"] for c in relabel_calls]


def test_beta_mixes_the_expert_into_rollouts_on_its_schedule(relabel_calls):
    dagger_run(settings=dataclasses.replace(TINY_SETTINGS, beta=0.8, beta_schedule="linear",
                                         rounds=4))
    betas = [c["env"].beta if isinstance(c["env"], ExpertMixing) else 0.0 for c in relabel_calls]
    assert betas == pytest.approx([0.8, 0.8 * 2 / 3, 0.8 / 3])


def test_a_resumed_beta_run_mixes_with_the_beta_of_the_round_it_continues_with(relabel_calls):
    settings = dataclasses.replace(TINY_SETTINGS, beta=0.8, beta_schedule="linear", rounds=4)
    with ablations.ablation("dagger", "hard", settings, first_round=3):
        dagger.rollout_and_relabel(dagger.BCPolicy(), "hard", 1, DEFAULT_PIPE_SPEED, 0, ACTION_CHUNK, "cpu")
        dagger.rollout_and_relabel(dagger.BCPolicy(), "hard", 1, DEFAULT_PIPE_SPEED, 0, ACTION_CHUNK, "cpu")
    assert [c["env"].beta for c in relabel_calls] == pytest.approx([0.8 * 2 / 3, 0.8 / 3])


def test_guide_style_empty_rounds_are_absorbed_where_data_is_aggregated(monkeypatch):
    # The study guide's rollout_and_relabel returns arrays of shape (0,) when no episode is
    # long enough for a window; the framework, not the student, must cope.
    monkeypatch.setattr(dagger, "rollout_and_relabel",
                        lambda *args: (np.array([], np.float32), np.array([], np.float32)))
    rows = dagger_run()
    assert [r["n_samples"] for r in rows] == [rows[0]["n_samples"]] * 3
    rows = dagger_run("dagger_noagg")  # nothing new to train on: it keeps the last data
    assert [r["n_samples"] for r in rows] == [rows[0]["n_samples"]] * 3


@pytest.mark.parametrize("labeller", ["deterministic", "stochastic"])
def test_drift_labellers_command_speeds_even_when_built_without_arguments(relabel_calls, labeller):
    # The guide's code makes DeterministicExpert() with no arguments inside rollout_episode.
    dagger_run("dagger" if labeller == "deterministic" else "dagger_stochastic", "drift",
            dataclasses.replace(TINY_SETTINGS, rounds=2))
    experts = [c["expert"] for c in relabel_calls]
    assert experts and all(e.command == "speed" for e in experts), (
        "a DeterministicExpert() made inside student code must command speeds on drift")
    assert all(isinstance(e, DeterministicExpert if labeller == "deterministic" else Expert)
               for e in experts)
    assert dagger.DeterministicExpert is DeterministicExpert, "the names are restored afterwards"
    assert DeterministicExpert().command == "height", "easy and hard keep height experts"


@pytest.fixture
def quick_flow(monkeypatch):
    """Flow policies of 2 Euler steps instead of EULER_STEPS, in both bc_flow and the flow DAggers,
    so that their rollouts and evaluations cost a tenth."""
    import functools

    from flow import FlowMatchingPolicy
    from experiments import methods

    quick = functools.partial(FlowMatchingPolicy, num_steps=2)
    monkeypatch.setitem(ablations.FLOW_LEARNER, "BCPolicy", quick)
    monkeypatch.setattr(methods, "FlowMatchingPolicy", quick)


# A flow DAgger's settings are FlowDaggerSettings: DAgger's and how the flow samples.
TINY_FLOW = FlowDaggerSettings(**dataclasses.asdict(TINY_SETTINGS))
QUICK_FLOW = dataclasses.replace(TINY_FLOW, rounds=2, episodes_per_round=1, eval_episodes=1)


def test_a_flow_dagger_trains_the_flow_policy_in_the_one_loop_and_saves_it_as_one(
        tmp_path, relabel_calls, quick_flow):
    from flow import FlowMatchingPolicy
    from experiments.checkpoints import checkpoint_path, load_policy

    rows = train_and_evaluate(Run("dagger_flow_det", QUICK_FLOW), checkpoint_dir=tmp_path)
    assert [r["round"] for r in rows] == [1, 2] and len(relabel_calls) == 1
    assert rows[1]["n_samples"] == rows[0]["n_samples"] + relabel_calls[0]["n"]
    assert type(relabel_calls[0]["expert"]) is DeterministicExpert
    policy = load_policy(checkpoint_path(tmp_path, "dagger_flow_det", "hard", 0, 2),
                         {"run": "dagger_flow_det"}, "cpu")
    assert type(policy) is FlowMatchingPolicy
    assert dagger.BCPolicy.__module__ == "bc" and dagger.train_bc.__module__ == "bc", \
        "the learner's names are restored afterwards"


def test_a_flow_daggers_temperature_makes_its_learner_and_comes_back_with_its_checkpoint(
        tmp_path, relabel_calls, quick_flow):
    import torch

    from experiments.checkpoints import checkpoint_path, load_policy

    settings = dataclasses.replace(QUICK_FLOW, temperature=0.0)
    train_and_evaluate(Run("dagger_flow_near", settings), checkpoint_dir=tmp_path)
    policy = load_policy(checkpoint_path(tmp_path, "dagger_flow_near", "hard", 0, 2),
                         {"run": "dagger_flow_near"}, "cpu")
    assert policy.sampling.temperature == 0.0, "how the flow samples is a setting its checkpoint keeps"
    state = torch.tensor([[0.5, 0.72, 0.28, 0.1]])
    assert torch.allclose(policy.predict(state), policy.predict(state), atol=1e-5), (
        "a deterministic start (x0 = 0, but for float round-off of x0)")
    with ablations.ablation("dagger_flow_near", "hard", settings):
        assert dagger.BCPolicy().sampling.temperature == 0.0


def test_round_1_of_a_flow_dagger_is_the_bc_flow_run_of_the_same_seed(quick_flow):
    from provided.seeds import seed_everything
    from provided.settings import FLOW

    settings = dataclasses.replace(QUICK_FLOW, rounds=1)
    same = dataclasses.replace(FLOW, demo_episodes=settings.demo_episodes, steps=settings.steps,
                               lr=settings.lr, eval_episodes=settings.eval_episodes)
    firsts = []
    for method, these in (("bc_flow", same), ("dagger_flow_det", settings)):
        seed_everything(0)
        firsts.append(train_and_evaluate(Run(method, these))[0])
    assert (firsts[0]["mean"], firsts[0]["std"]) == (firsts[1]["mean"], firsts[1]["std"])


@pytest.mark.parametrize("method, labeller", [("dagger_flow", ablations.StochasticLabeller),
                                              ("dagger_flow_det", DeterministicExpert),
                                              ("dagger_flow_near", ablations.NearerGapLabeller)])
def test_flow_daggers_learn_a_flow_and_relabel_with_their_labeller(relabel_calls, method,
                                                                   labeller):
    from flow import FlowMatchingPolicy

    with ablations.ablation(method, "hard", TINY_FLOW):
        assert dagger.BCPolicy is FlowMatchingPolicy
        dagger.rollout_and_relabel(CountingPolicy(), "hard", 1, DEFAULT_PIPE_SPEED, 5, ACTION_CHUNK, "cpu")
    assert type(relabel_calls[0]["expert"]) is labeller and relabel_calls[0]["n"] > 0
    assert dagger.BCPolicy.__module__ == "bc"


def test_the_nearer_gap_labeller_follows_the_birds_side_once_committed():
    def label(bird_y, dist):
        labeller = ablations.NearerGapLabeller(smoothing=0.0)
        return labeller.act(np.array([bird_y, 0.72, 0.28, dist], np.float32))

    assert label(0.55, 0.1) == pytest.approx(0.72) and label(0.45, 0.1) == pytest.approx(0.28)
    assert label(0.3, 0.5) == pytest.approx(0.5), "not committed: the midpoint, as the experts"
    single = ablations.NearerGapLabeller(smoothing=0.0).act(np.array([0.2, 0.6, 0.6, 0.1], np.float32))
    assert single == pytest.approx(0.6)
    speed = ablations.labeller_class("nearer", "drift", 0)()
    assert speed.command == "speed"


class CountingPolicy:
    """A chunk policy that counts its queries and always answers 0.5."""

    def __init__(self):
        self.queries = 0

    def eval(self):
        return self

    def get_action_chunk(self, state_tensor):
        self.queries += 1
        return np.full(ACTION_CHUNK, 0.5, np.float32)


@pytest.mark.parametrize("k", [1, OTHER_INTERVAL, ACTION_CHUNK])
def test_replanning_sets_the_interval_the_students_rollout_reads_and_restores_it(k):
    policy = CountingPolicy()
    with ablations.replanning(k):
        states, _ = dagger.rollout_episode(FlappyBirdEnv("hard"), policy, seed=3)
    assert policy.queries == -(-len(states) // k), "one query every k steps"
    assert dagger.EXECUTE_STEPS == ablations.evaluation.EXECUTE_STEPS == EXECUTE_STEPS, "restored"
    with pytest.raises(ValueError, match="between 1 and"):
        ablations.replanning(ACTION_CHUNK + 1)


def test_the_evaluator_replans_at_the_same_interval_as_the_students_rollout():
    from provided.evaluation import rollout_batch
    from provided.policy import ChunkPolicy
    import torch

    class Ramp(ChunkPolicy):  # climbs along its chunk, so the interval changes the flight
        def predict(self, states):
            return torch.linspace(0.3, 0.7, ACTION_CHUNK).expand(len(states), ACTION_CHUNK)

    flown = {}
    for k in (OTHER_INTERVAL, EXECUTE_STEPS):
        with ablations.replanning(k):
            flown[k] = rollout_batch(Ramp(), "hard", [0], record_states=True)[1][0]
            student = np.array(dagger.rollout_episode(FlappyBirdEnv("hard"), Ramp(), 0)[0])
        np.testing.assert_array_equal(flown[k], student, err_msg=f"re-planning every {k}")
    assert not np.array_equal(flown[OTHER_INTERVAL][:EXECUTE_STEPS + 2],
                              flown[EXECUTE_STEPS][:EXECUTE_STEPS + 2]), "the interval shows"
    from experiments.questions import evaluate_replanning

    result = evaluate_replanning(Ramp(), "hard", [0], DEFAULT_PIPE_SPEED, "cpu", OTHER_INTERVAL)
    assert list(result["lengths"]) == [len(flown[OTHER_INTERVAL])]
