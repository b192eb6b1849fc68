import numpy as np
import pytest

from provided.chunks import ACTION_CHUNK
from dagger import DeterministicExpert
from env.flappy import DOUBLE_GAP_CENTRES, MAX_EPISODE_STEPS, FlappyBirdEnv
from experiments.knobs import home
from staff.lesson import timing
from expert import Expert, collect_expert_data, speed_command

UPPER, LOWER = DOUBLE_GAP_CENTRES


def committed_gaps(expert, episodes, seed=0):
    """Play hard episodes with `expert`; return the target it committed to at each double pipe."""
    e = FlappyBirdEnv("hard")
    choices = []
    for ep in range(episodes):
        obs, _ = e.reset(seed=seed + ep)
        expert.reset()
        done = False
        while not done:
            action = expert.act(obs)
            if obs[1] != obs[2] and expert._committed_gap is not None:
                choices.append(expert._committed_gap)
            obs, _, terminated, truncated, _ = e.step(np.array([action], np.float32))
            done = terminated or truncated
    return np.array(choices)


@pytest.mark.parametrize("difficulty", ["easy", "hard", "drift"])
def test_expert_survives_whole_episodes(difficulty):
    states, _ = collect_expert_data(difficulty, 5, seed=100)
    windows_per_full_episode = MAX_EPISODE_STEPS - ACTION_CHUNK + 1
    assert len(states) == 5 * windows_per_full_episode, "the expert should never crash"


def test_expert_picks_both_gaps_over_many_double_pipes():
    choices = committed_gaps(Expert(seed=0), episodes=10)
    assert len(choices) >= 20
    upper = np.mean(np.isclose(choices, UPPER, atol=1e-6))
    lower = np.mean(np.isclose(choices, LOWER, atol=1e-6))
    assert upper + lower == pytest.approx(1.0)
    assert 0.25 < upper < 0.75, f"the multimodal expert should take each gap about half the time, took the upper one {upper:.0%}"


def test_expert_choice_is_reproducible_with_its_own_seed():
    np.testing.assert_array_equal(committed_gaps(Expert(seed=7), 3), committed_gaps(Expert(seed=7), 3))
    assert not np.array_equal(committed_gaps(Expert(seed=7), 6), committed_gaps(Expert(seed=8), 6))


def test_reset_clears_commitment_signature_and_smoothing():
    expert = Expert(seed=0)
    obs, _ = FlappyBirdEnv("hard").reset(seed=0)
    expert.act(np.array([0.5, UPPER, LOWER, 0.01], np.float32))  # commit on a double pipe
    assert expert._committed_gap is not None
    expert.reset()
    assert expert._committed_gap is None and expert._last_gap_sig is None and expert._ema is None
    fresh = Expert(seed=0)
    assert expert.act(obs) == fresh.act(obs)


def test_expert_hovers_at_the_midpoint_until_it_commits():
    expert = Expert(seed=0, smoothing=0.0)
    far = np.array([0.5, UPPER, LOWER, expert.commit_dist + 0.1], np.float32)
    assert expert.act(far) == pytest.approx(0.5 * (UPPER + LOWER), abs=1e-6)
    near = far.copy()
    near[3] = expert.commit_dist - 0.01
    assert expert.act(near) in (pytest.approx(UPPER, abs=1e-6), pytest.approx(LOWER, abs=1e-6))


def test_act_returns_a_plain_float_in_the_action_range():
    action = Expert(seed=0).act(np.array([0.5, 0.9, 0.9, 0.5], np.float32))
    assert type(action) is float and 0.0 <= action <= 1.0


def test_collect_expert_data_windows_like_the_guide():
    states, actions = collect_expert_data("hard", 2, seed=3)
    assert states.dtype == np.float32 and actions.dtype == np.float32
    assert states.shape[1] == 4 and actions.shape[1] == ACTION_CHUNK
    # Rebuild episode 0 by hand and window it exactly as the guide does.
    e, expert = FlappyBirdEnv("hard"), Expert(seed=3)
    obs, _ = e.reset(seed=3)
    ep_states, ep_actions, done = [], [], False
    while not done:
        a = expert.act(obs)
        ep_states.append(obs)
        ep_actions.append(a)
        obs, _, terminated, truncated, _ = e.step(np.array([a], np.float32))
        done = terminated or truncated
    n = len(ep_states) - ACTION_CHUNK + 1
    np.testing.assert_array_equal(states[:n], np.array(ep_states[:n]))
    np.testing.assert_allclose(actions[:n], np.array([ep_actions[i:i + ACTION_CHUNK] for i in range(n)]),
                               rtol=0, atol=1e-7)


def test_deterministic_expert_always_commits_to_the_upper_gap():
    choices = []
    expert = DeterministicExpert()
    e = FlappyBirdEnv("hard")
    for ep in range(4):
        obs, _ = e.reset(seed=ep)
        expert.reset()
        for _ in range(MAX_EPISODE_STEPS):
            action = expert.act(obs)
            if obs[1] != obs[2] and obs[3] < expert.commit_dist:
                choices.append(action)
            obs, _, terminated, truncated, _ = e.step(np.array([action], np.float32))
            if terminated or truncated:
                break
        assert not terminated, "the deterministic expert must also fly whole episodes"
    # Once committed, the smoothed target climbs towards the upper gap and ends there.
    assert min(choices) > 0.5 * (UPPER + LOWER) - 1e-6
    assert max(choices) == pytest.approx(UPPER, abs=0.01)


@pytest.mark.parametrize("cls", [Expert, DeterministicExpert])
def test_drift_command_is_feedback_on_the_birds_height(cls):
    """The same pipe and target, the bird higher or lower: the speed command must differ."""
    low, high = cls(command="speed"), cls(command="speed")
    up = low.act(np.array([0.40, 0.5, 0.5, 0.6], np.float32))
    down = high.act(np.array([0.60, 0.5, 0.5, 0.6], np.float32))
    assert up > 0.5 > down, "below the target the bird is sent up, above it down"
    assert up == pytest.approx(speed_command(0.5, np.float32(0.40)), abs=1e-12)
    height = cls(command="height")
    assert height.act(np.array([0.40, 0.5, 0.5, 0.6], np.float32)) == pytest.approx(0.5), (
        "a height expert ignores the bird's height")


def test_speed_command_holds_the_bird_where_the_air_is_still():
    assert speed_command(0.5, 0.5) == 0.5
    assert speed_command(0.72, 0.72) < 0.5, (
        "above the balance height the air lifts the bird, so holding still needs a downward command")


def test_drift_deterministic_expert_label_is_the_height_label_turned_into_a_command():
    """The student's one line stays the same: the command is made after `_smooth_target`."""
    obs_seq = [np.array([0.45 + 0.01 * k, UPPER, LOWER, 0.3 - 0.01 * k], np.float32) for k in range(12)]
    height, speed = DeterministicExpert(command="height"), DeterministicExpert(command="speed")
    for obs in obs_seq:
        assert speed.act(obs) == speed_command(height.act(obs), float(obs[0]))


def test_collect_expert_data_refuses_a_height_expert_in_drift_mode():
    with pytest.raises(ValueError, match="command='speed'"):
        collect_expert_data("drift", 1, seed=0, expert=DeterministicExpert())
    with pytest.raises(ValueError, match="command"):
        Expert(command="thrust")


# ---- the timing rule the lesson rests on (staff/lesson.py's Timing explains it) ----

def test_an_averaging_policy_gets_at_most_one_replan_between_the_commitment_and_the_last_moment():
    # The explanation of the lesson, not the lesson itself: python -m pytest -m lesson trains
    # BC, DAgger and the flow and says whether the lesson holds.
    now = timing()
    knobs = (f"EXECUTE_STEPS ({home('EXECUTE_STEPS')}), the pipe speed "
             f"({home('DEFAULT_PIPE_SPEED')}) or commit_dist ({home('commit_dist')})")
    assert now.commit <= now.last_moment, f"the expert itself is too late: {now.words()}"
    assert len(now.replans) <= 1, (
        f"the lesson needs at most one re-plan from the expert's commitment to the last moment "
        f"to turn: a policy that averages the gaps needs two there to pick one (the first "
        f"tilts the bird, the second steers into the nearer gap), but {now.words()}. BC "
        f"regression can then survive double-gap pipes and leave hard mode's expected band "
        f"(re-planning every 5 steps, seed 1 reached 558; staff/README.md, \"Typical "
        f"changes\"). python -m pytest -m lesson says whether the lesson itself still holds. "
        f"Change {knobs} back, or retune them together")
