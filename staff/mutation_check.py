"""Apply known-wrong solutions to a temporary copy and check the autograder rejects each.

    python -m staff.mutation_check          # all mutants and variants
    python -m staff.mutation_check bc       # only those of bc.py
    python -m staff.mutation_check --only "states not copied"   # one mutant, its blank's variants
    python -m staff.mutation_check --list   # every label, with its blank

Every mutant is one mistake students make (the list in the autograder issue). The
reference must pass its autograder file, and every mutant must fail it, and fail it
*well*: the first failure message the student reads must name the blank the mistake is in
(the function whose solution region holds the mutated reference text, found with
staff.make_handout.solution_regions), so that a student is sent to the right function first.
Each mutant's first message is printed under it. Every failure of every test, not only the
first, must be a verdict (a check's words): a test that fails by an exception of the
grader's own code (an AttributeError on the trusted side, say) fails the mutant as
CRASHED, with the test and the exception. Every variant is a *correct* solution
written differently from the reference; it must pass, so that the autograder grades what
the code does, not how it is spelled. Prints `killed K/N`, `named N2/N`, `verdicts V/N`
and `variants passed P/Q`, and exits 1 unless all mutants fail with verdicts alone and a
first message that names their blank, and all variants pass.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path

from grader.protocol import TEXT_LIMITS
from grader.trusted import pytest_outcomes
from grader.trusted.assignment import AUTOGRADER, PROBLEMS, ROOT, copy_project
from grader.trusted.handout import solution_regions
from grader.trusted.quoting import cut
from provided.chunks import EXECUTE_STEPS


# rollout_episode's receding horizon, as the reference writes it: the mutant that re-plans
# by a literal writes today's EXECUTE_STEPS in it, which only another interval tells apart.
REPLAN_BLOCK = """        if t % EXECUTE_STEPS == 0:
            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)
            chunk = policy.get_action_chunk(state_t)  # (action_chunk,)
        ep_states.append(obs.copy())
        ep_expert_actions.append(expert.act(obs))
        action = chunk[t % EXECUTE_STEPS]"""

# (file, exact reference text, wrong replacement, name)
MUTANTS = [
 ("dagger.py", "    expert.reset()\n    obs, _ = env.reset(seed=seed)", "    obs, _ = env.reset(seed=seed)", "no expert reset"),
 ("dagger.py", "ep_states.append(obs.copy())", "ep_states.append(obs)", "states not copied"),
 ("dagger.py", "ep_expert_actions.append(expert.act(obs))", "expert.act(obs); ep_expert_actions.append(float(chunk[t % EXECUTE_STEPS]))", "policy actions stored"),
 ("dagger.py", "        if t % EXECUTE_STEPS == 0:", "        if True:", "requery every step"),
 ("dagger.py", "        if t % EXECUTE_STEPS == 0:", "        if t % action_chunk == 0:", "requery at full chunk"),
 ("dagger.py", "        if t % EXECUTE_STEPS == 0:", "        if t == 0:", "never requery"),
 ("dagger.py", "        ep_expert_actions.append(expert.act(obs))\n        action = chunk[t % EXECUTE_STEPS]\n        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))",
  "        action = chunk[t % EXECUTE_STEPS]\n        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))\n        ep_expert_actions.append(expert.act(obs))", "label after step"),
 ("dagger.py", "        action = chunk[t % EXECUTE_STEPS]", "        action = ep_expert_actions[-1]", "expert action executed"),
 ("dagger.py", "        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]",
  "        for i in range(len(ep_states) - action_chunk):\n            new_states.append(ep_states[i]); new_actions.append(ep_expert_actions[i:i + action_chunk])", "window off by one"),
 ("dagger.py", "        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]",
  "        for i in range(len(ep_states) - action_chunk + 1):\n            new_states.append(ep_states[i + 1 if i + 1 < len(ep_states) else i]); new_actions.append(ep_expert_actions[i:i + action_chunk])", "misaligned"),
 ("dagger.py", "rollout_episode(env, policy, seed + ep, action_chunk,", "rollout_episode(env, policy, seed, action_chunk,", "one seed"),
 ("dagger.py", "rollout_episode(env, policy, seed + ep, action_chunk,", "rollout_episode(env, policy, ep, action_chunk,", "seed ignored"),
 ("dagger.py", "            raw_target = float(gap1_y)", "            raw_target = float(gap1_y if self.rng.random() < 0.5 else gap2_y)", "det expert random"),
 ("dagger.py", "            raw_target = float(gap1_y)", "            raw_target = 0.5 * (gap1_y + gap2_y)", "det expert never commits"),
 ("dagger.py", "            raw_target = float(gap1_y)", "            raw_target = float(gap2_y)", "det expert lower gap"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted - action_chunks) ** 2).sum()", "bc sum"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted - action_chunks) ** 2).sum(dim=1).mean()", "bc sum over chunk"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted - action_chunks) ** 2).mean(dim=1)", "bc no scalar"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return (predicted - action_chunks).abs().mean()", "bc abs"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted - action_chunks[:, None]) ** 2).mean()", "bc broadcast: action_chunks[:, None]"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted.detach() - action_chunks) ** 2).mean()", "bc detach"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted[:12] - action_chunks[:12]) ** 2).mean()", "bc first rows only"),
 ("flow.py", "    return ((predicted - (x1 - x0)) ** 2).mean()", "    return ((predicted - (x0 - x1)) ** 2).mean()", "flow sign"),
 ("flow.py", "    return ((predicted - (x1 - x0)) ** 2).mean()", "    return ((predicted - (x1 - x0)) ** 2).sum()", "flow sum"),
 ("flow.py", "    t = torch.rand(x1.shape[0], device=x1.device)", "    t = 0.5 * torch.rand(x1.shape[0], device=x1.device)", "flow t half range"),
 ("flow.py", "    t = torch.rand(x1.shape[0], device=x1.device)", "    t = torch.randint(0, 2, (x1.shape[0],), device=x1.device).float()", "flow t discrete"),
 ("flow.py", "    t = torch.rand(x1.shape[0], device=x1.device)", "    t = torch.rand(1, device=x1.device).expand(x1.shape[0])", "flow one t"),
 ("flow.py", "    x_t = (1.0 - t[:, None]) * x0 + t[:, None] * x1", "    x_t = t[:, None] * x0 + (1.0 - t[:, None]) * x1", "flow swapped interp"),
 ("flow.py", "    x1 = to_flow_space(action_chunks)                        # (B, T)", "    x1 = action_chunks", "flow no scaling"),
 ("flow.py", "        t = torch.full((states.shape[0],), i * dt, device=states.device)", "        t = torch.full((states.shape[0],), 1.0 - i * dt, device=states.device)", "euler backwards"),
 ("flow.py", "    for i in range(num_steps):", "    for i in range(num_steps - 1):", "euler step count"),
 ("flow.py", "    return from_flow_space(x).clamp(0.0, 1.0)", "    return from_flow_space(x)", "euler no clamp"),
 ("flow.py", "    return from_flow_space(x).clamp(0.0, 1.0)", "    return x.clamp(0.0, 1.0)", "euler no unscale"),
 ("flow.py", "    dt = 1.0 / num_steps", "    dt = 1.0 / (num_steps + 1)", "euler dt"),
 ("flow.py", "        t = torch.full((states.shape[0],), i * dt, device=states.device)", "        t = torch.full((states.shape[0],), (i + 1) * dt, device=states.device)", "euler t shifted"),
 # Found by a review that tried 101 further wrong solutions; each one survived the
 # autograder until a test was added for it.
 ('flow.py', '    predicted = model(x_t, t, states)                        # (B, T)', '    predicted = model(x_t, t, states).detach()', 'flow detach prediction'),
 ('flow.py', '    predicted = model(x_t, t, states)                        # (B, T)', '    with torch.no_grad():\n        predicted = model(x_t, t, states)', 'flow no_grad'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.rand(x1.shape[0])', 'flow t on CPU (no device)'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.randn(x1.shape)', 'flow x0 on CPU (no device)'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn(states.shape[0], model.action_chunk)', 'euler noise on CPU (no device)'),
 ('flow.py', '        t = torch.full((states.shape[0],), i * dt, device=states.device)    # (B,)', '        t = torch.full((states.shape[0],), i * dt)', 'euler t on CPU (no device)'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn(states.shape[0], 20, device=states.device)', 'euler hard-coded chunk 20'),
 ('dagger.py', '        ep_states.append(obs.copy())', '        ep_states.append(obs.astype(np.float64))', 'states as float64'),
 ('dagger.py', '        ep_states.append(obs.copy())', '        ep_states.append(obs.tolist())', 'states as python lists'),
 ('dagger.py', '        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,\n                                                       device)', '        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk)', 'device not passed on'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)', 'state tensor on CPU (no device)'),
 ('dagger.py', '        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]', '        ep_pairs = window_chunks(ep_states, ep_expert_actions)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]', 'window ignores action_chunk'),
 ('dagger.py', '            raw_target = float(gap1_y)', '            return float(gap1_y)', 'det expert skips smoothing'),
 ('flow.py', '    x1 = to_flow_space(action_chunks)                        # (B, T)', '    torch.manual_seed(0)\n    x1 = to_flow_space(action_chunks)', 'flow loss reseeds torch'),
 ('flow.py', '    dt = 1.0 / num_steps', '    torch.manual_seed(0)\n    dt = 1.0 / num_steps', 'euler reseeds torch'),
 ('dagger.py', '        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]', '        labels = np.asarray(ep_expert_actions, dtype=np.float32)\n        windows = np.lib.stride_tricks.sliding_window_view(labels, action_chunk)\n        new_states += list(ep_states[:len(windows)])\n        new_actions += list(windows)', 'sliding_window_view (fails on short episodes)'),
 ('dagger.py', '        new_actions += ep_pairs[1]\n    # END SOLUTION', '        new_actions += ep_pairs[1]\n    return np.array(new_states, dtype=np.float32), np.array(new_actions, dtype=np.float32).reshape(-1)\n    # END SOLUTION', 'chunks flattened into one row'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn(1, model.action_chunk, device=states.device).repeat(states.shape[0], 1)', 'euler one noise row for the whole batch'),
 ('dagger.py', '    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,\n                                                       device)\n', '    for ep in range(num_episodes):\n        obs, _ = env.reset(seed=seed + ep)\n        expert = DeterministicExpert()\n        expert.reset()\n        ep_states, ep_expert_actions, done = [], [], False\n        while not done:\n            ep_states.append(obs.copy())\n            ep_expert_actions.append(expert.act(obs))\n            obs, _, terminated, truncated, _ = env.step(np.array([0.5], dtype=np.float32))\n            done = terminated or truncated\n', 'never queries the policy (flies 0.5)'),
 # A red team's review (issue 21): draws that only their moments showed, an env made
 # with fixed settings, code that tells the old stand-in GPU ("meta") by its name.
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = (2 * torch.rand_like(x1) - 1) * 3 ** 0.5', 'flow x0 uniform with unit variance (red team)'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.rand_like(x1)', 'flow x0 from torch.rand_like (U[0, 1])'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.randn_like(x1) + 0.1', 'flow x0 mean shifted by 0.1'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = 0.5 * torch.randn_like(x1)', 'flow x0 scaled by 0.5'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = to_flow_space(torch.randn_like(x1))', 'flow x0 mapped to flow space (N(-1, 4))'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = (torch.rand(x1.shape[0], device=x1.device) + torch.rand(x1.shape[0], device=x1.device)) / 2', 'flow t triangular (red team)'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.rand(x1.shape[0], device=x1.device) ** 2', 'flow t = rand ** 2'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.distributions.Beta(2.0, 2.0).sample((x1.shape[0],)).to(x1.device)', 'flow t ~ Beta(2, 2)'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.sigmoid(torch.randn(x1.shape[0], device=x1.device))', 'flow t logit-normal'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = 2 * torch.rand(states.shape[0], model.action_chunk, device=states.device) - 1', 'euler starts from U[-1, 1] (red team)'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = 0.55 * torch.randn(states.shape[0], model.action_chunk, device=states.device)', 'euler noise scaled by 0.55 (red team)'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device) + 0.1', 'euler noise mean shifted by 0.1'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.rand(states.shape[0], model.action_chunk, device=states.device)', 'euler noise from torch.rand (U[0, 1])'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.zeros(states.shape[0], model.action_chunk, device=states.device)', 'euler starts from zeros'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.randn(x1.shape, device="meta" if x1.is_meta else None)', 'flow x0 on the device only if it is meta (red team)'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.rand(x1.shape[0], device=x1.device if x1.device.type == "meta" else "cpu")', 'flow t on the device only if it is meta (red team)'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device if states.is_meta else None)', 'euler noise on the device only if it is meta (red team)'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device if device == "meta" else None).unsqueeze(0)', 'state tensor on the device only if it is the string "meta" (red team)'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device if str(device).startswith("meta") else "cpu").unsqueeze(0)', 'state tensor on the device only if it is meta (red team)'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device="cuda" if torch.cuda.is_available() else "cpu").unsqueeze(0)', 'state tensor on cuda if available, not on the device given'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.as_tensor(obs, dtype=torch.float64, device=device).unsqueeze(0)', 'state tensor float64'),
 ('dagger.py', '    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,', '    env = FlappyBirdEnv(difficulty="hard")\n    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,', 'env always hard, default pipe speed (red team)'),
 ('dagger.py', '    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,', '    env = FlappyBirdEnv(difficulty=difficulty)\n    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,', 'env ignores pipe_speed'),
 ('dagger.py', '    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,', '    env = FlappyBirdEnv()\n    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,', 'env made with FlappyBirdEnv() (easy, default speed)'),
 ('dagger.py', '    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,', '    env = FlappyBirdEnv("hard", pipe_speed)\n    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,', 'env ignores difficulty'),
 ('dagger.py', '            chunk = policy.get_action_chunk(state_t)  # (action_chunk,)', '            policy.get_action_chunk(state_t)\n            chunk = policy.get_action_chunk(state_t)', 'asks the policy twice per re-plan'),

 # A third red team (issue 31): inputs no spy saw. The states the sampler gives the model,
 # the times of every row, the re-plan interval as --execute-steps sets it, and how the
 # policy is asked for a chunk.
 ('flow.py', '        x = x + dt * model(x, t, states)', '        x = x + dt * model(x, t, torch.zeros_like(states))', 'euler gives the model zeros for the states'),
 ('flow.py', '        x = x + dt * model(x, t, states)', '        x = x + dt * model(x, t, states[:1].expand_as(states))', "euler gives every row the first row's state"),
 ('flow.py', '        t = torch.full((states.shape[0],), i * dt, device=states.device)    # (B,)', '        t = torch.linspace(i * dt, 1 - dt, states.shape[0], device=states.device)', 'euler t right in row 0 only'),
 ('dagger.py', REPLAN_BLOCK, REPLAN_BLOCK.replace("EXECUTE_STEPS", str(EXECUTE_STEPS)), f're-plans every {EXECUTE_STEPS} steps by a literal'),
 ('dagger.py', '            chunk = policy.get_action_chunk(state_t)  # (action_chunk,)', '            chunk = policy(state_t)[0].cpu().numpy()', 'policy queried with its forward'),
 # So that every clause of a blank's docstring has a mutant that proves its test
 # (staff/CLAUSES.md).
 ('dagger.py', '    expert = DeterministicExpert()\n    expert.reset()', '    from expert import Expert\n    expert = Expert()\n    expert.reset()', 'labels from expert.Expert'),
 ('dagger.py', '    obs, _ = env.reset(seed=seed)', '    obs, _ = env.reset()', 'env reset without the seed'),
 ('dagger.py', '    obs, _ = env.reset(seed=seed)', '    env = FlappyBirdEnv("hard")\n    obs, _ = env.reset(seed=seed)', 'plays in an env of its own'),
 ('dagger.py', '        ep_states.append(obs.copy())\n        ep_expert_actions.append(expert.act(obs))\n        action = chunk[t % EXECUTE_STEPS]\n        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))', '        ep_expert_actions.append(expert.act(obs))\n        action = chunk[t % EXECUTE_STEPS]\n        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))\n        ep_states.append(obs.copy())', 'state stored after the step'),
 ('dagger.py', '        ep_expert_actions.append(expert.act(obs))\n        action', '        if t:\n            ep_expert_actions.append(expert.act(obs))\n        action', 'one label too few'),
 ('dagger.py', '        done = terminated or truncated\n        t += 1', '        done = terminated\n        t += 1', 'ignores truncation'),
 ('dagger.py', '    for ep in range(num_episodes):\n', '    for ep in range(num_episodes - 1):\n', 'one episode too few'),
 ('dagger.py', '        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]', '        new_states += list(ep_states)\n        new_actions += list(ep_expert_actions)\n    new_states, new_actions = window_chunks(new_states, new_actions, action_chunk)', 'episodes windowed as one'),
 ('dagger.py', '            raw_target = float(gap1_y)', '            raw_target = float(gap1_y) if gap1_y != gap2_y else 0.5', 'det expert ignores single-gap pipes'),
 ('flow.py', '    x_t = (1.0 - t[:, None]) * x0 + t[:, None] * x1          # (B, T)', '    x_t = (1.0 - t) * x0 + t * x1', 'flow t not broadcast'),
 ('flow.py', '    predicted = model(x_t, t, states)                        # (B, T)', '    predicted = model(x_t, t, torch.zeros_like(states))', 'flow gives the model zeros for the states'),
 # A hunt for wrong solutions that score full marks against the stand-in models yet break
 # or corrupt main.py's run (issue 39): float64 draws the real U-Net refuses, an in-place
 # operation that BCPolicy's sigmoid cannot backpropagate through, noise shared across a
 # chunk, and a target smoothed twice (identical on hard, wrong in drift mode's speeds).
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.from_numpy(np.random.randn(*x1.shape)).to(x1.device)', 'flow x0 drawn with numpy (float64)'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.from_numpy(np.random.rand(x1.shape[0])).to(x1.device)', 'flow t drawn with numpy (float64)'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.from_numpy(np.random.randn(states.shape[0], model.action_chunk)).to(states.device)', 'euler noise drawn with numpy (float64)'),
 ('flow.py', '        t = torch.full((states.shape[0],), i * dt, device=states.device)    # (B,)', '        t = torch.from_numpy(np.full(states.shape[0], i * dt)).to(states.device)', 'euler t made with numpy (float64)'),
 ('bc.py', '    return ((predicted - action_chunks) ** 2).mean()', '    predicted -= action_chunks\n    return (predicted ** 2).mean()', 'bc in-place subtraction on the policy output'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.randn(x1.shape[0], 1, device=x1.device).expand_as(x1)', 'flow x0 one draw per row, broadcast over the chunk'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn(states.shape[0], 1, device=states.device).expand(-1, model.action_chunk)', 'euler noise one draw per row, broadcast over the chunk'),
 ('dagger.py', '            raw_target = float(gap1_y)', '            raw_target = self._smooth_target(float(gap1_y))', 'det expert smooths its target twice'),
]

# (file, exact reference text, a correct alternative, name)
VARIANTS = [
 ('bc.py', '    return ((predicted - action_chunks) ** 2).mean()', '    return torch.nn.functional.mse_loss(predicted, action_chunks)', 'bc F.mse_loss'),
 ('bc.py', '    return ((predicted - action_chunks) ** 2).mean()', '    return torch.nn.MSELoss()(predicted, action_chunks)', 'bc nn.MSELoss'),
 ('bc.py', '    return ((predicted - action_chunks) ** 2).mean()', '    return ((action_chunks - predicted) ** 2).mean(dim=1).mean()', 'bc mean of row means'),
 ('bc.py', '    return ((predicted - action_chunks) ** 2).mean()', '    diff = predicted - action_chunks\n    diff.pow_(2)\n    return diff.mean()', 'bc in-place pow_ on fresh tensor'),
 ('bc.py', '    return ((predicted - action_chunks) ** 2).mean()', '    return torch.mean(torch.square(predicted - action_chunks), dim=(0, 1))', 'bc torch.square dims'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)\n    x_t = (1.0 - t[:, None]) * x0 + t[:, None] * x1          # (B, T)\n    predicted = model(x_t, t, states)                        # (B, T)', '    t = torch.rand(x1.shape[0], 1, device=x1.device)\n    x_t = (1.0 - t) * x0 + t * x1\n    predicted = model(x_t, t.squeeze(1), states)', 'flow t (B,1) squeezed for model'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)\n    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.rand(x1.shape[0], device=states.device)\n    x0 = torch.randn_like(action_chunks)', 'flow t drawn before x0'),
 ('flow.py', '    return ((predicted - (x1 - x0)) ** 2).mean()', '    return torch.nn.functional.mse_loss(predicted, x1 - x0)', 'flow F.mse_loss'),
 ('flow.py', '    x_t = (1.0 - t[:, None]) * x0 + t[:, None] * x1          # (B, T)', '    x_t = x0 + t.view(-1, 1) * (x1 - x0)', 'flow x_t = x0 + t (x1 - x0)'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.rand_like(x1[:, 0])', 'flow rand_like column'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.randn(x1.shape, device=x1.device, dtype=x1.dtype)', 'flow randn with shape'),
 ('flow.py', '    return from_flow_space(x).clamp(0.0, 1.0)', '    return from_flow_space(x.clamp(-1.0, 1.0))', 'euler clamp in flow space'),
 ('flow.py', '        x = x + dt * model(x, t, states)', '        x += dt * model(x, t, states)', 'euler in-place update'),
 ('flow.py', '    for i in range(num_steps):\n        t = torch.full((states.shape[0],), i * dt, device=states.device)    # (B,)', '    for tv in torch.linspace(0, 1, num_steps + 1)[:-1]:\n        t = tv.expand(states.shape[0]).to(states.device)', 'euler linspace[:-1]'),
 ('flow.py', '        t = torch.full((states.shape[0],), i * dt, device=states.device)    # (B,)\n        x = x + dt * model(x, t, states)', '        t = torch.ones(len(states), device=states.device) * i / num_steps\n        x = x + model(x, t, states) / num_steps', 'euler divide by num_steps'),
 ('flow.py', '    return from_flow_space(x).clamp(0.0, 1.0)', '    return torch.clamp(0.5 * x + 0.5, min=0.0, max=1.0)', 'euler manual unscale'),
 ('dagger.py', '            raw_target = float(gap1_y)', '            if self._committed_gap is None:\n                self._committed_gap = float(gap1_y)\n            raw_target = self._committed_gap', 'det expert via _committed_gap'),
 ('dagger.py', '            raw_target = float(gap1_y)', '            raw_target = gap1_y', 'det expert no float()'),
 ('dagger.py', '            raw_target = float(gap1_y)', '            raw_target = float(max(gap1_y, gap2_y))', 'det expert max (upper)'),
 ('dagger.py', '            raw_target = float(gap1_y)', '            raw_target = float(obs[1])', 'det expert obs[1]'),
 ('dagger.py', '    expert.reset()\n', '    expert.reset(seed=seed)\n', 'expert.reset(seed=seed)'),
 ('dagger.py', '    while not done:\n        if t % EXECUTE_STEPS == 0:\n            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)\n            chunk = policy.get_action_chunk(state_t)  # (action_chunk,)\n        ep_states.append(obs.copy())\n        ep_expert_actions.append(expert.act(obs))\n        action = chunk[t % EXECUTE_STEPS]\n        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))\n        done = terminated or truncated\n        t += 1\n', '    for t in range(10 ** 9):\n        if t % EXECUTE_STEPS == 0:\n            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)\n            chunk = policy.get_action_chunk(state_t)  # (action_chunk,)\n        ep_states.append(obs.copy())\n        ep_expert_actions.append(expert.act(obs))\n        action = chunk[t % EXECUTE_STEPS]\n        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))\n        if terminated or truncated:\n            break\n', 'for-loop with break'),
 ('dagger.py', '        ep_states.append(obs.copy())\n        ep_expert_actions.append(expert.act(obs))', '        ep_expert_actions.append(expert.act(obs))\n        ep_states.append(np.array(obs, dtype=np.float32))', 'label first, np.array copy'),
 ('dagger.py', '        ep_states.append(obs.copy())\n        ep_expert_actions.append(expert.act(obs))', '        ep_states.append(np.copy(obs))\n        ep_expert_actions.append(expert.act(ep_states[-1]))', 'np.copy, label stored copy'),
 ('dagger.py', '        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))', '        obs, _, terminated, truncated, _ = env.step([action])', 'env.step([action])'),
 ('dagger.py', '        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))', '        obs, _, terminated, truncated, _ = env.step(np.float32(action))', 'env.step(scalar)'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.from_numpy(obs).to(device)[None]', 'torch.from_numpy state'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.tensor(obs, device=device)', 'state_t shape (4,)'),
 ('dagger.py', '        if t % EXECUTE_STEPS == 0:\n', '        if len(ep_states) % EXECUTE_STEPS == 0:\n', 'requery by len(ep_states)'),
 ('dagger.py', '        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]', '        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_states[:len(ep_pairs[1])]\n        new_actions += ep_pairs[1]', 'states sliced to window count'),
 ('dagger.py', '        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]', '        n = len(ep_states) - action_chunk + 1\n        for i in range(max(n, 0)):\n            new_states.append(ep_states[i])\n            new_actions.append(np.asarray(ep_expert_actions[i:i + action_chunk], dtype=np.float32))', 'hand-written windowing'),
 ("bc.py", "    predicted = policy(states)  # (B, T)", "    predicted = policy.predict(states)", "bc via predict"),
 # Written in the study guide's style (the public study guide of this homework), whose code must score full marks.
 ('dagger.py', '    expert = DeterministicExpert()\n    expert.reset()\n    obs, _ = env.reset(seed=seed)\n    ep_states, ep_expert_actions = [], []\n    done, t = False, 0\n    while not done:\n        if t % EXECUTE_STEPS == 0:\n            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)\n            chunk = policy.get_action_chunk(state_t)  # (action_chunk,)\n        ep_states.append(obs.copy())\n        ep_expert_actions.append(expert.act(obs))\n        action = chunk[t % EXECUTE_STEPS]\n        obs, _, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))\n        done = terminated or truncated\n        t += 1\n', '    labeller = DeterministicExpert()\n    labeller.reset()\n    obs, _ = env.reset(seed=seed)\n    ep_states, ep_expert_actions = [], []\n    plan, k, finished = None, EXECUTE_STEPS, False\n    while not finished:\n        if k == EXECUTE_STEPS:\n            query = torch.as_tensor(obs, dtype=torch.float32, device=device)[None]\n            plan = (policy.get_action_chunk(query) if hasattr(policy, \'get_action_chunk\')\n                    else policy(query).cpu().numpy()[0])\n            k = 0\n        ep_expert_actions.append(labeller.act(obs))\n        ep_states.append(obs.copy())\n        obs, _, terminated, truncated, _ = env.step(np.array([float(plan[k])]))\n        k += 1\n        finished = terminated or truncated\n', 'guide style: own expert per episode, step counter, policy() fallback, float64 action'),
 ('dagger.py', '    for ep in range(num_episodes):\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,\n                                                       device)\n        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]\n', '    for i in range(num_episodes):\n        s, a = rollout_episode(env, policy, seed=seed + i, action_chunk=action_chunk, device=device)\n        for j in range(len(s) - action_chunk + 1):\n            new_states.append(s[j])\n            new_actions.append(a[j:j + action_chunk])\n    env.close()\n    return np.array(new_states, dtype=np.float32), np.array(new_actions, dtype=np.float32)\n', 'guide style: no expert passed on, np.array without reshape (shape (0,) when empty)'),
 ('dagger.py', '        new_actions += ep_pairs[1]\n    # END SOLUTION', '        new_actions += ep_pairs[1]\n    return np.array(new_states), np.array(new_actions)\n    # END SOLUTION', 'returns float64 arrays'),
 ('dagger.py', '        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,\n                                                       device)', '        ep_states, ep_expert_actions = rollout_episode(\n            FlappyBirdEnv(difficulty=difficulty, pipe_speed=pipe_speed), policy, seed + ep, action_chunk, device)', 'new env per episode'),
 ('dagger.py', '        t += 1\n    # END SOLUTION', '        t += 1\n    ep_states, ep_expert_actions = list(np.array(ep_states)), np.array(ep_expert_actions)\n    # END SOLUTION', 'rollout_episode returns arrays'),
 ('dagger.py', '        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,\n                                                       device)', '        det_expert.reset()\n        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,\n                                                       device)', 'resets the given det_expert too'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.randn(x1.shape, device=x1.device)', 'flow randn(x1.shape, device=x1.device)'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.randn(x1.shape, device=states.device)', 'flow randn on states.device'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.empty_like(x1).normal_()', 'flow empty_like().normal_()'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.randn(x1.shape).to(x1.device)', 'flow randn on the CPU, then moved'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.empty(x1.shape[0], device=x1.device).uniform_()', 'flow t empty().uniform_()'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.rand(x1.shape[0], 1, device=x1.device).view(-1)', 'flow t drawn (B, 1), viewed as (B,)'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = 1 - torch.rand(x1.shape[0], device=x1.device)', 'flow t = 1 - rand (U(0, 1])'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.rand(len(states), device=states.device)', 'flow t rand(len(states))'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.empty(states.shape[0], model.action_chunk, device=states.device).normal_()', 'euler empty().normal_()'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn((len(states), model.action_chunk)).to(states.device)', 'euler randn on the CPU, then moved'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn_like(states[:, :1].expand(-1, model.action_chunk))', 'euler randn_like of an expanded column'),
 ('flow.py', '    return from_flow_space(x).clamp(0.0, 1.0)', '    out = from_flow_space(x).clamp(0.0, 1.0)\n    assert torch.isfinite(out).all(), float(out.max())\n    return out', 'euler reads its values (an assert)'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.tensor(obs, dtype=torch.float32).to(device).unsqueeze(0)', 'state tensor made on the CPU, then moved'),
 ('dagger.py', '            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)', '            state_t = torch.as_tensor(obs[None], device=torch.device(device))', 'state tensor via torch.device(device)'),
 ('dagger.py', '        ep_states, ep_expert_actions = rollout_episode(env, policy, seed + ep, action_chunk,\n                                                       device)', '        ep_states, ep_expert_actions = rollout_episode(\n            FlappyBirdEnv(difficulty, pipe_speed), policy, seed + ep, action_chunk, device)', 'new env per episode, positional arguments'),
 # The unusual correct solutions of the hunt of issue 39, each of which scored full marks.
 ('flow.py', '    x_t = (1.0 - t[:, None]) * x0 + t[:, None] * x1          # (B, T)', '    x_t = torch.lerp(x0, x1, t[:, None])', 'flow x_t by torch.lerp'),
 ('flow.py', '    x0 = torch.randn_like(x1)                                # (B, T)', '    x0 = torch.distributions.Normal(torch.zeros_like(x1), torch.ones_like(x1)).sample()', 'flow x0 from torch.distributions.Normal'),
 ('flow.py', '    t = torch.rand(x1.shape[0], device=x1.device)            # (B,)', '    t = torch.distributions.Uniform(torch.zeros(len(x1), device=x1.device), torch.ones(len(x1), device=x1.device)).sample()', 'flow t from torch.distributions.Uniform'),
 ('flow.py', '    x = torch.randn(states.shape[0], model.action_chunk, device=states.device)  # (B, T)', '    x = torch.randn(states.shape[0], model.action_chunk, dtype=states.dtype, device=states.device)', 'euler noise with the states dtype'),
 ('bc.py', '    return ((predicted - action_chunks) ** 2).mean()', '    diff = predicted.clone()\n    diff -= action_chunks\n    return (diff * diff).mean()', 'bc in-place on a clone of the output'),
 ('dagger.py', '    while not done:\n        if t % EXECUTE_STEPS == 0:\n            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)\n            chunk = policy.get_action_chunk(state_t)  # (action_chunk,)\n        ep_states.append(obs.copy())\n        ep_expert_actions.append(expert.act(obs))\n        action = chunk[t % EXECUTE_STEPS]\n', '    from collections import deque\n    plan = deque()\n    while not done:\n        if not plan:\n            state_t = torch.as_tensor(obs, dtype=torch.float32, device=device).unsqueeze(0)\n            plan.extend(policy.get_action_chunk(state_t)[:EXECUTE_STEPS])\n        ep_states.append(obs.copy())\n        ep_expert_actions.append(expert.act(obs))\n        action = plan.popleft()\n', 'deque re-plan queue'),
 ('dagger.py', '        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        new_states += ep_pairs[0]\n        new_actions += ep_pairs[1]', '        if len(ep_states) >= action_chunk:\n            labels = np.asarray(ep_expert_actions, dtype=np.float32)\n            windows = np.lib.stride_tricks.sliding_window_view(labels, action_chunk)\n            new_states += list(ep_states[:len(windows)])\n            new_actions += list(windows)', 'numpy sliding_window_view, short episodes skipped'),
]


# The docstring words that allow each variant (whitespace aside), so that an accepted
# variant never contradicts the blank's docstring: staff/tests/test_mutation_check.py finds
# each phrase in the docstring of the variant's blank. Where a docstring did not allow a
# variant it grades as correct, the docstring was widened (one env per episode, the action
# as a list or a number, a (4,) state tensor, arrays of any float dtype).
ALLOWED_BY = {
    "bc F.mse_loss": "the mean squared error between policy(states) and action_chunks",
    "bc nn.MSELoss": "the mean squared error between policy(states) and action_chunks",
    "bc mean of row means": "averaged over all B * T entries",
    "bc in-place pow_ on fresh tensor": "the mean over all B * T entries of the squared error",
    "bc torch.square dims": "averaged over all B * T entries",
    "bc via predict": "policy: maps float32 (B, 4) states to float32 (B, T) chunks",
    "flow t (B,1) squeezed for model": "t ~ U[0, 1] (one per row, shape (B,))",
    "flow t drawn before x0": "draw x0 ~ N(0, I) and t ~ U[0, 1] per row",
    "flow F.mse_loss": "the MSE between model(x_t, t, states) and the target",
    "flow x_t = x0 + t (x1 - x0)": "x_t = (1 - t) * x0 + t * x1",
    "flow rand_like column": "t ~ U[0, 1] (one per row, shape (B,))",
    "flow randn with shape": "x0 ~ N(0, I) with x1's shape",
    "euler clamp in flow space": "map x back with from_flow_space and clamp to [0, 1]",
    "euler in-place update": "x = x + dt * model(x, t, states)",
    "euler linspace[:-1]": "for i = 0, ..., num_steps - 1 set t = i * dt (a (B,) tensor)",
    "euler divide by num_steps": "with dt = 1 / num_steps",
    "euler manual unscale": "map x back with from_flow_space and clamp to [0, 1]",
    "det expert via _committed_gap": "Once committed it is gap 1 on every pipe",
    "det expert no float()": "set raw_target to the centre of the upper gap, gap 1",
    "det expert max (upper)": "set raw_target to the centre of the upper gap, gap 1",
    "det expert obs[1]": "set raw_target to the centre of the upper gap, gap 1",
    "expert.reset(seed=seed)": "Make a `DeterministicExpert()` and `reset()` it",
    "for-loop with break": "the episode ends on terminated or truncated",
    "label first, np.array copy": "store a copy of the observation and the expert's action",
    "np.copy, label stored copy": "the expert's action `expert.act(obs)` for that same observation",
    "env.step([action])": "the env also takes the action as a list or a plain number",
    "env.step(scalar)": "the env also takes the action as a list or a plain number",
    "torch.from_numpy state": "state_tensor a float32 (1, 4) (or (4,)) tensor on `device`",
    "state_t shape (4,)": "state_tensor a float32 (1, 4) (or (4,)) tensor on `device`",
    "requery by len(ep_states)": "at steps 0, EXECUTE_STEPS, 2 * EXECUTE_STEPS, ... query the policy",
    "states sliced to window count": "pair i is (ep_states[i], ep_expert_actions[i:i + action_chunk])",
    "hand-written windowing": "pair i is (ep_states[i], ep_expert_actions[i:i + action_chunk])",
    "guide style: own expert per episode, step counter, policy() fallback, float64 action":
        "the env also takes the action as a list or a plain number",
    "guide style: no expert passed on, np.array without reshape (shape (0,) when empty)":
        "as lists or as arrays of any float dtype",
    "returns float64 arrays": "as lists or as arrays of any float dtype",
    "new env per episode": "(or in a fresh one made the same way for each episode)",
    "rollout_episode returns arrays": "two sequences (lists, or arrays) of the episode's length T",
    "resets the given det_expert too": "Play episode ep = 0, ..., num_episodes - 1 with `rollout_episode`",
    "flow randn(x1.shape, device=x1.device)": "x0 ~ N(0, I) with x1's shape",
    "flow randn on states.device": "the noise and t must be on `states.device`",
    "flow empty_like().normal_()": "x0 ~ N(0, I) with x1's shape",
    "flow randn on the CPU, then moved": "or moved there",
    "flow t empty().uniform_()": "t ~ U[0, 1] (one per row, shape (B,))",
    "flow t drawn (B, 1), viewed as (B,)": "t ~ U[0, 1] (one per row, shape (B,))",
    "flow t = 1 - rand (U(0, 1])": "t ~ U[0, 1]",
    "flow t rand(len(states))": "t ~ U[0, 1] (one per row, shape (B,))",
    "euler empty().normal_()": "Start from x ~ N(0, I) of shape (B, model.action_chunk)",
    "euler randn on the CPU, then moved": "x and t must be on `states.device`",
    "euler randn_like of an expanded column": "Start from x ~ N(0, I) of shape (B, model.action_chunk)",
    "euler reads its values (an assert)": "return from_flow_space(x) clamped to [0, 1]",
    "state tensor made on the CPU, then moved": "tensor on `device`",
    "state tensor via torch.device(device)": "device: where the policy lives; put the state tensor there",
    "new env per episode, positional arguments": "(or in a fresh one made the same way for each episode)",
    "flow x_t by torch.lerp": "x_t = (1 - t) * x0 + t * x1",
    "flow x0 from torch.distributions.Normal": "x0 ~ N(0, I) with x1's shape",
    "flow t from torch.distributions.Uniform": "t ~ U[0, 1] (one per row, shape (B,))",
    "euler noise with the states dtype": "Start from x ~ N(0, I) of shape (B, model.action_chunk)",
    "bc in-place on a clone of the output": "the mean over all B * T entries of the squared error",
    "deque re-plan queue": "at steps 0, EXECUTE_STEPS, 2 * EXECUTE_STEPS, ... query the policy",
    "numpy sliding_window_view, short episodes skipped": "pair i is (ep_states[i], ep_expert_actions[i:i + action_chunk])",
}

CLAUSES = ROOT / "staff" / "CLAUSES.md"


@dataclass(frozen=True)
class Clause:
    """One row of staff/CLAUSES.md: a clause of a blank's docstring, the autograder test
    that checks it, and the mutant that proves the test (the test fails it first)."""

    blank: str
    clause: str
    test: str
    mutant: str


def clause_table(path: Path = CLAUSES) -> list[Clause]:
    """The rows of the table in `path`: | `blank` | "clause" | `test` | mutant |."""
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        found = re.fullmatch(r'\| `([\w.]+)` \| "(.+)" \| `(test_\w+)` \| (.+?) \|', line.strip())
        if found:
            rows.append(Clause(*found.groups()))
    return rows


@dataclass(frozen=True)
class Graded:
    """One autograder file's verdict on a tree, as far as its first failure.

    Attributes:
        passed: whether every test passed.
        message: the first failure's message as grader.trusted.pytest_outcomes logs it (the
            one message the test gives); "" if it passed.
        test: the first failing test's name; "" if it passed (or none was logged).
        crashes: "<test>: <what it raised>" for every test that failed by an exception of
            the grader's own code rather than by a verdict (pytest_outcomes' "crashed").
    """

    passed: bool
    message: str = ""
    test: str = ""
    crashes: tuple[str, ...] = ()


def grade(tree: Path, test_file: str) -> Graded:
    """Run every test of one autograder file in `tree`: a crash of the grader's own may
    come after the first failure."""
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "outcomes.jsonl"
        result = subprocess.run(pytest_outcomes.command(log, "-q", test_file), cwd=tree,
                                capture_output=True, text=True, timeout=600,
                                env={**os.environ, **pytest_outcomes.ENVIRONMENT})
        records = pytest_outcomes.read(log)
    if result.returncode == 0:
        return Graded(True)
    failed = [r for r in records if r.get("outcome") == "failed"]  # as they ran: in file order
    if not failed:
        return Graded(False, "(no failure was logged; pytest said: "
                      + result.stdout[-TEXT_LIMITS["mutant"]:] + ")")
    crashes = tuple(f"{r['nodeid'].split('::')[-1]}: {r['text']}" for r in failed
                    if r.get("crashed"))
    return Graded(False, failed[0]["text"], failed[0]["nodeid"].split("::")[-1], crashes)


def blank_of(text: str, file_name: str, old: str) -> str:
    """The qualified name of the function whose solution region holds `old`'s first line.

    Raises:
        ValueError: `old` does not start inside a solution region.
    """
    first_line = text[:text.index(old)].count("\n")
    for region in solution_regions(text, file_name):
        if region.begin < first_line < region.end:
            return region.function
    raise ValueError(f"{old.splitlines()[0].strip()!r} does not start inside a solution region "
                     f"of {file_name}; a mutant changes a blank")


def names(message: str, blank: str) -> bool:
    """Whether a failure message is about the blank: the blank's own words, its name and a
    colon ("rollout_episode: ..."), as grader/trusted/checks.py words every message, open it or
    follow a later piece's pointer to it ("rollout_and_relabel's policy queries come from
    rollout_episode, which is wrong ...: rollout_episode: ..."). A message about another
    blank that only mentions this one does not count."""
    return message.startswith(f"{blank}:") or f": {blank}: " in message


def apply_each(tree: Path, changes: list):
    """Grade `tree` with each change applied on its own; yields (label, blank, Graded) in
    order.

    Raises:
        ValueError: a change's reference text is not found exactly once, or is in no blank.
    """
    for file_name, old, new, label in changes:
        path = tree / file_name
        reference = path.read_text()
        if reference.count(old) != 1:
            raise ValueError(f"{label!r}: its reference text is not found once in {file_name}; "
                             f"update staff/mutation_check.py")
        try:
            blank = blank_of(reference, file_name, old)
        except ValueError as err:
            raise ValueError(f"{label!r}: {err}") from None
        path.write_text(reference.replace(old, new))
        try:
            graded = grade(tree, AUTOGRADER[file_name])
        finally:
            path.write_text(reference)
        yield label, blank, graded


def indented_failure(message: str) -> str:
    """A first failure message as printed under its mutant: on lines of its own, indented,
    cut to TEXT_LIMITS["mutant"] with the grader's one note (grader/trusted/quoting.py)."""
    return textwrap.indent(textwrap.fill(cut(" ".join(message.split()), "mutant"), 92),
                           "           ")


def judged(file_name: str, label: str, blank: str, graded: Graded,
           clauses: list[Clause]) -> tuple[bool, bool, bool, bool]:
    """Print one mutant's verdict, its first failure and any crash of the grader's;
    (killed, named: killed by a message that names its blank, filed: and by the test
    staff/CLAUSES.md names, no test crashed)."""
    well_named = not graded.passed and names(graded.message, blank)
    wanted = {row.test for row in clauses if row.mutant == label}
    well_filed = not wanted or graded.test in wanted
    verdict = ("SURVIVED" if graded.passed else "CRASHED " if graded.crashes
               else "MISNAMED" if not well_named
               else "MISFILED" if not well_filed else "killed  ")
    print(f"{verdict} {file_name}: {label} (in {blank}) by {graded.test or '-'}", flush=True)
    if not well_filed:
        print(f"           staff/CLAUSES.md says {' or '.join(sorted(wanted))} proves it",
              flush=True)
    if not graded.passed:
        print(indented_failure(graded.message), flush=True)
    for crash in graded.crashes:
        print("           and the grader itself raised, in", flush=True)
        print(indented_failure(crash), flush=True)
    return (not graded.passed, well_named, well_named and well_filed, not graded.crashes)


def parser() -> argparse.ArgumentParser:
    """The command line: which student files' mutants and variants to apply."""
    stems = [p.stem for p in PROBLEMS]
    parser = argparse.ArgumentParser(
        prog="python -m staff.mutation_check",
        description="Check that the autograder rejects every known-wrong solution with a first "
                    "failure that names its blank, and passes every correct variant. Prints "
                    "killed K/N, named N2/N, verdicts V/N and variants passed P/Q; exits 1 "
                    "unless all hold.")
    parser.add_argument("files", nargs="*", metavar="FILE",
                        help=f"only the mutants and variants of these student files "
                             f"({', '.join(stems)}); default: all")
    parser.add_argument("--only", metavar="LABEL",
                        help="one mutant and every variant of its blank (or one variant), by "
                             "its label as --list prints it")
    parser.add_argument("--list", action="store_true",
                        help="name every mutant and variant with its blank, and run nothing")
    return parser


def blank_of_change(change) -> str:
    """The blank a MUTANTS or VARIANTS entry changes ("rollout_episode")."""
    file_name, old = change[0], change[1]
    return blank_of((ROOT / file_name).read_text(), file_name, old)


def selected(cli, args) -> tuple[list, list]:
    """The (mutants, variants) the arguments ask for; cli.error (exit 2) if they name none."""
    unknown = [name for name in args.files if name not in {p.stem for p in PROBLEMS}]
    if unknown:
        cli.error(f"unknown file {unknown[0]!r}; choose from "
                  f"{', '.join(p.stem for p in PROBLEMS)}")
    mutants = [m for m in MUTANTS if not args.files or Path(m[0]).stem in args.files]
    variants = [v for v in VARIANTS if not args.files or Path(v[0]).stem in args.files]
    if args.only is None:
        return mutants, variants
    mutant = [m for m in mutants if m[3] == args.only]
    if mutant:
        blank = blank_of_change(mutant[0])
        return mutant, [v for v in variants if blank_of_change(v) == blank]
    variant = [v for v in variants if v[3] == args.only]
    if not variant:
        cli.error(f"no mutant or variant is labelled {args.only!r}; python -m "
                  f"staff.mutation_check --list names them")
    return [], variant


def main(argv=None) -> int:
    cli = parser()
    args = cli.parse_args(argv)
    mutants, variants = selected(cli, args)
    if args.list:
        for kind, changes in (("mutant ", mutants), ("variant", variants)):
            for change in changes:
                print(f"{kind} {change[0]}: {change[3]} (in {blank_of_change(change)})")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        tree.mkdir()
        copy_project(tree)
        for name in sorted({m[0] for m in mutants + variants}):
            if not grade(tree, AUTOGRADER[name]).passed:
                print(f"the reference {name} fails {AUTOGRADER[name]}; fix that first")
                return 1
        try:
            clauses = clause_table()
            judgements = [judged(file_name, label, blank, graded, clauses)
                          for (file_name, *_), (label, blank, graded)
                          in zip(mutants, apply_each(tree, mutants))]
            killed, named, filed, verdicts = (sum(j[i] for j in judgements) for i in range(4))
            passed = 0
            for (file_name, *_), (label, _, graded) in zip(variants, apply_each(tree, variants)):
                passed += graded.passed
                print(f"{'passed  ' if graded.passed else 'REJECTED'} {file_name}: correct "
                      f"variant {label}", flush=True)
                if not graded.passed:
                    print(indented_failure(graded.message), flush=True)
        except ValueError as err:
            print(f"mutant or variant {err}")
            return 1
    print(f"killed {killed}/{len(mutants)}")
    print(f"named {named}/{len(mutants)}")
    print(f"filed {filed}/{len(mutants)} (killed first by the test staff/CLAUSES.md names)")
    print(f"verdicts {verdicts}/{len(mutants)} (no test failed by an exception of the "
          f"grader's own)")
    print(f"variants passed {passed}/{len(variants)}")
    return 0 if (killed == named == filed == verdicts == len(mutants)
                 and passed == len(variants)) else 1


if __name__ == "__main__":
    sys.exit(main())
