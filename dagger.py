"""Problem 3: DAgger with a deterministic expert.

Roll out the current policy, ask an expert what it would have done at every state the
policy visited, add those labelled states to the data set, retrain, repeat. The labels
come from `DeterministicExpert`, which always takes the upper gap once committed, so the
relabelled data has one mode and plain MSE regression (bc.py) can fit it. Two fixes at
once: DAgger fixes distribution shift, the deterministic expert fixes multimodality.

Policies run receding-horizon: predict a chunk of `action_chunk` actions, execute the
first `EXECUTE_STEPS`, re-query.

Edit:
    DeterministicExpert.act   (one line)
    rollout_episode
    rollout_and_relabel
Read-only:
    run_dagger
"""

from __future__ import annotations

import numpy as np
import torch

from bc import BCPolicy, make_optimizer, train_bc
from provided.chunks import ACTION_CHUNK, EXECUTE_STEPS, stack_pairs, window_chunks
from env.flappy import DEFAULT_PIPE_SPEED, FlappyBirdEnv
from provided.evaluation import evaluate_policy
from expert import Expert, GapTrackingExpert, collect_expert_data
from provided.mixing import ExpertMixing, beta_for_round
from provided.seeds import demo_seed, eval_seeds, rollout_seed

__all__ = ["EXECUTE_STEPS", "DeterministicExpert", "rollout_episode", "rollout_and_relabel",
           "run_dagger"]


class DeterministicExpert(GapTrackingExpert):
    """`expert.Expert` without the coin flip: once committed it always targets gap 1.

    Inherited from `GapTrackingExpert` (see expert.py): `reset()`, `_track_pipe(obs)`,
    which returns (gap1_y, gap2_y, committed) and notices new pipes, and
    `_smooth_target(raw_target)`, which EMA-smooths and clips the target to [0, 1].
    """

    def act(self, obs) -> float:
        """Target height for observation `obs` (float32 (4,)), a float in [0, 1].

        Far from the pipe (not committed) the raw target is the midpoint between the gaps,
        exactly as `Expert` does. Once committed, set `raw_target` to the centre of the
        *upper* gap, gap 1, on every pipe, as a float: never the lower gap, never a random
        choice, never the midpoint. On a single-gap pipe gap 1 is the gap.
        """
        gap1_y, gap2_y, committed = self._track_pipe(obs)
        if committed:
            # BEGIN SOLUTION
            raw_target = float(gap1_y)
            # END SOLUTION
        else:
            raw_target = 0.5 * (gap1_y + gap2_y)
        return self._smooth_target(raw_target)


def rollout_episode(env: FlappyBirdEnv, policy, seed: int, action_chunk: int = ACTION_CHUNK,
                    device: str | torch.device = "cpu", expert: GapTrackingExpert | None = None):
    """Play one episode with `policy` and record what `expert` would have done at each state.

    Receding horizon: at steps 0, EXECUTE_STEPS, 2 * EXECUTE_STEPS, ... query the policy
    for a chunk, `policy.get_action_chunk(state_tensor)` with state_tensor a float32 (1, 4)
    tensor on `device`, which returns a numpy (action_chunk,) chunk; at step t execute
    chunk[t % EXECUTE_STEPS] as `env.step(np.array([action], dtype=np.float32))`.
    At every step, *before* stepping, store a copy of the observation and the expert's
    action `expert.act(obs)` for that same observation.

    Args:
        env: a FlappyBirdEnv (or a wrapper of one).
        policy: a ChunkPolicy (bc.BCPolicy, flow.FlowMatchingPolicy, ...).
        seed: reset the env with `env.reset(seed=seed)`.
        action_chunk: length of the policy's chunks. Only EXECUTE_STEPS (< action_chunk) of
            each chunk are executed; the re-query interval is EXECUTE_STEPS, not this.
        device: where the policy lives; put the state tensor there.
        expert: the labeller (default: a new DeterministicExpert). Call `expert.reset()`
            before the episode: it remembers the last pipe and its smoothed target.

    Returns:
        (ep_states, ep_expert_actions): two lists of the episode's length T.
        ep_states[t] is the float32 (4,) observation seen at step t, ep_expert_actions[t] the
        expert's float action for it.

    Pitfalls: the *policy's* action is executed, the *expert's* is stored; some envs reuse
    one observation buffer, so store `obs.copy()`; the episode ends on terminated or
    truncated.
    """
    expert = DeterministicExpert() if expert is None else expert
    # BEGIN SOLUTION
    expert.reset()
    obs, _ = env.reset(seed=seed)
    ep_states, ep_expert_actions = [], []
    done, t = False, 0
    while not done:
        if t % EXECUTE_STEPS == 0:
            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)
            chunk = policy.get_action_chunk(state_t)  # (action_chunk,)
        ep_states.append(obs.copy())
        ep_expert_actions.append(expert.act(obs))
        action = chunk[t % EXECUTE_STEPS]
        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))
        done = terminated or truncated
        t += 1
    return ep_states, ep_expert_actions
    # END SOLUTION


def rollout_and_relabel(policy, difficulty: str, num_episodes: int,
                        pipe_speed: float = DEFAULT_PIPE_SPEED, seed: int = 0,
                        action_chunk: int = ACTION_CHUNK, device: str | torch.device = "cpu",
                        env: FlappyBirdEnv | None = None,
                        expert: GapTrackingExpert | None = None):
    """Collect DAgger data: the policy's visited states, labelled by a DeterministicExpert.

    The first two lines (given) make one FlappyBirdEnv(difficulty, pipe_speed=pipe_speed)
    and one DeterministicExpert, unless `env` or `expert` is passed in. Play episode
    ep = 0, ..., num_episodes - 1 with `rollout_episode` in that env, labelled by that
    expert, on env seed `seed + ep`, then window each episode exactly like the expert demonstrations
    (`chunks.window_chunks`): pair i is (ep_states[i], ep_expert_actions[i:i + action_chunk]),
    and an episode of T steps gives T - action_chunk + 1 pairs (none if T < action_chunk).
    `chunks.stack_pairs` turns the pairs into the returned arrays, also when there are none.

    Args:
        policy: the current ChunkPolicy.
        difficulty: "easy" or "hard".
        num_episodes: episodes to play.
        pipe_speed: the env's pipe speed.
        seed: env seed of the first episode.
        action_chunk: chunk length.
        device: where the policy lives.
        env: play in this env instead (the beta ablation passes a wrapped one).
        expert: label with this expert instead (the dagger_stochastic ablation passes
            the multimodal `expert.Expert`).

    Returns:
        (states, actions): numpy float32 (N, 4) and float32 (N, action_chunk), every
        episode's pairs concatenated in episode order.
    """
    env = FlappyBirdEnv(difficulty, pipe_speed=pipe_speed) if env is None else env
    expert = DeterministicExpert() if expert is None else expert
    # BEGIN SOLUTION
    states, actions = [], []
    for ep in range(num_episodes):
        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,
                                                       device, expert=expert)
        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)
        states += ep_pairs[0]
        actions += ep_pairs[1]
    return stack_pairs(states, actions, action_chunk)
    # END SOLUTION


def run_dagger(difficulty: str = "hard", rounds: int = 5, demo_episodes: int = 20,
               episodes_per_round: int = 20, eval_episodes: int = 100,
               pipe_speed: float = DEFAULT_PIPE_SPEED, seed: int = 0,
               device: str | torch.device = "cpu", steps: int = 1000,
               steps_per_round: int = 300, batch_size: int = 256, lr: float = 3e-3,
               labeller: str = "deterministic", aggregate: bool = True, beta: float = 0.0,
               beta_schedule: str = "none", resume: dict | None = None, on_round=None,
               progress: bool = False) -> list[dict]:
    """DAgger (provided, read-only). Round 1 is BC on expert demonstrations.

    Every round r = 1..rounds evaluates the current policy on held-out seeds; before every
    round but the first, the previous policy is rolled out, its states relabelled by the
    DeterministicExpert, the new pairs *added* to everything collected so far (nothing is
    thrown away), and the policy retrained on the aggregate.

    Retraining warm-starts: it continues from the previous round's weights and Adam state
    for `steps_per_round` minibatch steps drawn from the whole aggregate, instead of
    training from scratch, which is several times cheaper (the `imitation` library's DAgger
    trainer also continues from the current weights). A fixed number of steps, not of
    epochs, keeps every round equally cheap as the aggregate grows. Each round's learning
    rate decays from `lr` to 0 (a warm restart), so every evaluated policy is a settled one.
    Few demonstrations (20) and as many rollouts per round let the relabelled, unimodal
    data outweigh the multimodal demonstrations quickly.

    Args:
        difficulty, pipe_speed: the env.
        rounds: number of evaluated policies (round 1 = plain BC).
        demo_episodes: expert demonstrations for round 1.
        episodes_per_round: policy rollouts collected per round.
        eval_episodes: held-out evaluation episodes per round.
        seed: the run's seed; all env seeds derive from it (seeds.py).
        device: where to train.
        steps: BC optimiser steps of round 1.
        steps_per_round: optimiser steps after each aggregation.
        batch_size, lr: optimiser settings.
        labeller: "deterministic" (the homework) or "stochastic": relabel with the
            multimodal `expert.Expert` (the dagger_stochastic ablation).
        aggregate: False replaces the data set with each round's rollouts instead of
            adding them (the dagger_noagg ablation).
        beta, beta_schedule: the expert drives the rollouts with probability β per step
            (mixing.py); 0 is pure DAgger.
        resume: continue after a finished round: {"round", "rows", "policy", "optimizer",
            "states", "actions"}, as handed to `on_round`.
        on_round: called as on_round(row, snapshot) after every evaluated round, where
            snapshot is the `resume` dict for continuing after this round.
        progress: show progress bars.

    Returns:
        One dict per round: {"round", "mean", "std", "n_episodes", "n_samples"}.
    """
    if labeller not in ("deterministic", "stochastic"):
        raise ValueError(f"labeller must be 'deterministic' or 'stochastic', got {labeller!r}")
    policy = BCPolicy().to(device)
    optimizer = make_optimizer(policy, lr)
    if resume is None:
        states, actions = collect_expert_data(difficulty, demo_episodes, demo_seed(seed),
                                              pipe_speed=pipe_speed)
        rows = []
    else:
        policy.load_state_dict(resume["policy"])
        optimizer.load_state_dict(resume["optimizer"])
        states, actions, rows = resume["states"], resume["actions"], list(resume["rows"])
    for dagger_round in range(len(rows) + 1, rounds + 1):
        if dagger_round == 1:
            train_bc(policy, states, actions, steps=steps, batch_size=batch_size, lr=lr,
                     device=device, seed=seed, optimizer=optimizer, progress=progress)
        else:
            first_seed = rollout_seed(seed, dagger_round)
            # Fresh experts each round, seeded by the round: a resumed run relabels the same.
            make_expert = DeterministicExpert if labeller == "deterministic" else Expert
            env = FlappyBirdEnv(difficulty, pipe_speed=pipe_speed)
            round_beta = beta_for_round(beta, beta_schedule, dagger_round - 2, rounds - 1)
            if round_beta > 0:
                env = ExpertMixing(env, make_expert(seed=first_seed), round_beta)
            new_states, new_actions = rollout_and_relabel(
                policy, difficulty, episodes_per_round, pipe_speed, first_seed, ACTION_CHUNK,
                device, env=env, expert=make_expert(seed=first_seed))
            if aggregate:  # keep everything
                states = np.concatenate([states, new_states])
                actions = np.concatenate([actions, new_actions])
            else:
                states, actions = new_states, new_actions
            train_bc(policy, states, actions, steps=steps_per_round, batch_size=batch_size,
                     lr=lr, device=device, seed=seed + dagger_round, optimizer=optimizer,
                     progress=progress)
        result = evaluate_policy(policy, difficulty, eval_seeds(seed, eval_episodes), pipe_speed,
                                 device, progress=progress)
        row = {"round": dagger_round, "mean": result["mean"], "std": result["std"],
               "n_episodes": result["n_episodes"], "n_samples": len(states)}
        rows.append(row)
        if on_round is not None:
            on_round(row, {"round": dagger_round, "rows": list(rows),
                           "policy": policy.state_dict(), "optimizer": optimizer.state_dict(),
                           "states": states, "actions": actions})
    return rows
