"""Apply known-wrong solutions to a temporary copy and check the autograder rejects each.

    python -m tools.mutation_check          # all mutants
    python -m tools.mutation_check bc       # only those of bc.py

Every mutant is one mistake students make (the list in the autograder issue). The
reference must pass its autograder file, and every mutant must fail it. Prints
`killed K/N` and exits 1 if any mutant survives or the reference fails.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from tools.assignment import AUTOGRADER, copy_project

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
 ("dagger.py", "        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        states += ep_pairs[0]\n        actions += ep_pairs[1]",
  "        for i in range(len(ep_states) - action_chunk):\n            states.append(ep_states[i]); actions.append(ep_expert_actions[i:i + action_chunk])", "window off by one"),
 ("dagger.py", "        ep_pairs = window_chunks(ep_states, ep_expert_actions, action_chunk)\n        states += ep_pairs[0]\n        actions += ep_pairs[1]",
  "        for i in range(len(ep_states) - action_chunk + 1):\n            states.append(ep_states[i + 1 if i + 1 < len(ep_states) else i]); actions.append(ep_expert_actions[i:i + action_chunk])", "misaligned"),
 ("dagger.py", "rollout_episode(env, policy, seed + ep, action_chunk,", "rollout_episode(env, policy, seed, action_chunk,", "one seed"),
 ("dagger.py", "rollout_episode(env, policy, seed + ep, action_chunk,", "rollout_episode(env, policy, ep, action_chunk,", "seed ignored"),
 ("dagger.py", "    return stack_pairs(states, actions, action_chunk)\n    # END", "    return np.array(states, dtype=np.float64), np.array(actions)\n    # END", "wrong dtype"),
 ("dagger.py", "    return stack_pairs(states, actions, action_chunk)\n    # END", "    return np.array(states, dtype=np.float32), np.array(actions, dtype=np.float32).reshape(-1)\n    # END", "wrong shape"),
 ("dagger.py", "            raw_target = float(gap1_y)", "            raw_target = float(gap1_y if self.rng.random() < 0.5 else gap2_y)", "det expert random"),
 ("dagger.py", "            raw_target = float(gap1_y)", "            raw_target = 0.5 * (gap1_y + gap2_y)", "det expert never commits"),
 ("dagger.py", "            raw_target = float(gap1_y)", "            raw_target = float(gap2_y)", "det expert lower gap"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted - action_chunks) ** 2).sum()", "bc sum"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted - action_chunks) ** 2).sum(dim=1).mean()", "bc sum over chunk"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted - action_chunks) ** 2).mean(dim=1)", "bc no scalar"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return (predicted - action_chunks).abs().mean()", "bc abs"),
 ("bc.py", "    return ((predicted - action_chunks) ** 2).mean()", "    return ((predicted.detach() - action_chunks) ** 2).mean()", "bc detach"),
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
]


def grade(tree: Path, test_file: str) -> bool:
    """Run one autograder file in `tree`; True if it passes."""
    result = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                             test_file], cwd=tree, capture_output=True, text=True, timeout=600)
    return result.returncode == 0


def main(only: list[str]) -> int:
    mutants = [m for m in MUTANTS if not only or Path(m[0]).stem in only]
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        tree.mkdir()
        copy_project(tree)
        for name in sorted({m[0] for m in mutants}):
            if not grade(tree, AUTOGRADER[name]):
                print(f"the reference {name} fails {AUTOGRADER[name]}; fix that first")
                return 1
        killed = 0
        for file_name, old, new, label in mutants:
            path = tree / file_name
            reference = path.read_text()
            if reference.count(old) != 1:
                print(f"mutant {label!r}: its reference text is not found once in {file_name}; "
                      f"update tools/mutation_check.py")
                return 1
            path.write_text(reference.replace(old, new))
            survived = grade(tree, AUTOGRADER[file_name])
            path.write_text(reference)
            killed += not survived
            print(f"{'SURVIVED' if survived else 'killed  '} {file_name}: {label}", flush=True)
    print(f"killed {killed}/{len(mutants)}")
    return 0 if killed == len(mutants) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
