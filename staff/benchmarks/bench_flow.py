"""Where a bc_flow run's time goes: imports, demonstrations, training and evaluation, in units.

    python -m staff.benchmarks.bench_flow                  # one bc_flow hard run, seed 0 (~1 minute)
    python -m staff.benchmarks.bench_flow --ops            # and torch.profiler's top operators
    python -m staff.benchmarks.bench_flow --changes        # and what each change of issue #23 bought
    python -m staff.benchmarks.bench_flow --warm-start     # and one flow-DAgger round's retraining

The run is `experiments.methods.train_and_evaluate(Run("bc_flow", FLOW))` (hard, seed 0)
on one torch thread, the way `main.py --method bc_flow --env hard` runs it, split
into its phases in a fresh child process (so that the imports are counted as a student pays
them). The unit is staff/benchmarks/bench_units' (2000 Adam steps of the BC MLP on 2 threads),
measured before and after the child; the smaller is used. Each phase is given in wall
seconds, in units and in the child's CPU seconds: on a loaded machine the unit's two
threads inflate far more than the one-thread child does, and the CPU time is about what the
phase costs on an idle machine. With `--ops`, a second child
profiles 50 training steps and 20 evaluation queries of 100 states with torch.profiler and
prints the operators that take the most self CPU time. With `--changes`, a third child
times a training step (batch 256) and a query (20 Euler steps, 100 states) of the U-Net as
it was before issue #23 (Mish, down_dims (32, 64)), with SiLU, and as it is, interleaved and
in CPU time (the child is single-threaded, so a neighbour's load does not count), and prices
each at its step count. With `--warm-start`, the first child also times what a round of
DAgger with a flow learner retrains (issue #25's first try): WARM_STEPS more steps of the
trained policy at WARM_LR, outside the run's total. Prints the figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from staff.benchmarks import command_line

ROOT = Path(__file__).resolve().parents[2]
WARM_STEPS, WARM_LR = 500, 1e-3  # a flow-DAgger round's retraining in the first try


def phases(warm_start: bool = False) -> dict:
    """Wall and CPU seconds per phase of one default bc_flow hard run, seed 0, in this (fresh)
    process; with `warm_start`, also of WARM_STEPS steps more of the trained policy."""
    clocks = time.perf_counter(), time.process_time()

    def lap() -> list[float]:
        """Wall and CPU seconds since the last lap (the process runs one torch thread, so on a
        loaded machine its CPU time is what the phase costs on an idle one)."""
        nonlocal clocks
        before, clocks = clocks, (time.perf_counter(), time.process_time())
        return [clocks[0] - before[0], clocks[1] - before[1]]

    import torch  # noqa: F401 (its import is part of what a student pays)

    from expert import collect_expert_data
    from flow import FlowMatchingPolicy, train_flow
    from provided.evaluation import evaluate_policy
    from provided.seeds import demo_seed, eval_seeds, seed_everything
    from provided.settings import settings_for
    seconds = {"imports": lap()}

    settings = settings_for("bc_flow", {}, "hard")
    seed_everything(0)
    lap()
    states, actions = collect_expert_data("hard", settings.demo_episodes, demo_seed(0))
    seconds["demonstrations"] = lap()
    policy = FlowMatchingPolicy()
    train_flow(policy, states, actions, steps=settings.steps,
               batch_size=settings.batch_size, lr=settings.lr, seed=0)
    seconds["training"] = lap()

    queries = []
    predict = policy.predict

    def counted(batch_states):
        queries.append(len(batch_states))
        return predict(batch_states)

    policy.predict = counted
    lap()
    result = evaluate_policy(policy, "hard", eval_seeds(0, settings.eval_episodes))
    seconds["evaluation"] = lap()
    warm = None
    if warm_start:
        train_flow(policy, states, actions, steps=WARM_STEPS, batch_size=settings.batch_size,
                   lr=WARM_LR, seed=1)
        warm = lap()
    return {"seconds": seconds, "warm_start": warm, "mean": result["mean"],
            "steps": settings.steps, "queries": len(queries), "queried_states": sum(queries),
            "parameters": sum(p.numel() for p in policy.parameters())}


def ops() -> None:
    """torch.profiler's table of 50 training steps and of 20 evaluation queries."""
    import torch
    from torch.profiler import ProfilerActivity, profile

    from flow import FlowMatchingPolicy, train_flow

    torch.manual_seed(0)
    torch.set_num_threads(1)
    policy = FlowMatchingPolicy()
    states, actions = torch.rand(20_000, 4).numpy(), torch.rand(20_000, 20).numpy()
    train_flow(policy, states, actions, steps=5)  # warm up
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        train_flow(policy, states, actions, steps=50)
    print("training, 50 steps at batch 256:")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15))
    query = torch.rand(100, 4)
    policy.predict(query)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(20):
            policy.predict(query)
    print("evaluation, 20 queries of 100 states:")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15))


def with_mish(model):
    """`model` with every SiLU replaced by Mish, the activation of the U-Net before #23."""
    import torch

    for name, child in model.named_children():
        if isinstance(child, torch.nn.SiLU):
            setattr(model, name, torch.nn.Mish())
        else:
            with_mish(child)
    return model


def changes() -> None:
    """CPU milliseconds per training step and per query of the U-Net before and after #23."""
    import torch

    from flow import FlowMatchingPolicy, flow_matching_loss
    from provided.settings import FLOW

    torch.set_num_threads(1)
    versions = {"before (Mish, (32, 64))": lambda: with_mish(FlowMatchingPolicy(down_dims=(32, 64))),
                "SiLU, (32, 64)": lambda: FlowMatchingPolicy(down_dims=(32, 64)),
                "SiLU, (16, 32) (now)": FlowMatchingPolicy}
    states, actions = torch.rand(256, 4), torch.rand(256, 20)
    step_ms, query_ms = {}, {}
    for _ in range(3):  # interleaved, and the best of three, against a neighbour's bursts
        for name, make in versions.items():
            torch.manual_seed(0)
            policy = make()
            optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
            for i in range(23):
                if i == 3:  # after a warm-up
                    start = time.process_time()
                loss = flow_matching_loss(policy, states, actions)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
            step = 1000 * (time.process_time() - start) / 20
            policy.eval()
            policy.predict(states[:100])
            start = time.process_time()
            for _ in range(5):
                policy.predict(states[:100])
            query = 1000 * (time.process_time() - start) / 5
            step_ms[name] = min(step_ms.get(name, step), step)
            query_ms[name] = min(query_ms.get(name, query), query)
    print("CPU time per training step (batch 256) and per query (20 Euler steps, 100 states):")
    for name in versions:
        print(f"  {name:24s} step {step_ms[name]:6.1f} ms  query {query_ms[name]:6.1f} ms; "
              f"1100 steps {1.1 * step_ms[name]:5.1f} s, {FLOW.steps} steps "
              f"{FLOW.steps * step_ms[name] / 1000:5.1f} s, 100 queries {query_ms[name] / 10:5.1f} s")


def main(argv=None) -> None:
    parser = command_line("bench_flow", __doc__)
    parser.add_argument("--ops", action="store_true",
                        help="also torch.profiler's top operators of training and evaluation")
    parser.add_argument("--changes", action="store_true",
                        help="also what each change of issue #23 bought")
    parser.add_argument("--warm-start", action="store_true",
                        help="also one flow-DAgger round's retraining")
    # What the fresh child processes run (the parent's own command lines).
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--ops-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--changes-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(phases(args.warm_start)))
        return
    if args.ops_child:
        ops()
        return
    if args.changes_child:
        changes()
        return
    from staff.benchmarks.bench_units import unit_seconds

    before = unit_seconds()
    load = os.getloadavg()[0]
    warm = ["--warm-start"] if args.warm_start else []
    out = subprocess.run([sys.executable, "-m", "staff.benchmarks.bench_flow", "--child", *warm],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout
    after = unit_seconds()
    unit = min(before, after)
    run = json.loads(out.splitlines()[-1])
    isa = os.environ.get("MKL_ENABLE_INSTRUCTIONS", "unset")
    print(f"MKL_ENABLE_INSTRUCTIONS={isa}; load average {load:.1f} before, "
          f"{os.getloadavg()[0]:.1f} after; unit {before:.2f} s / {after:.2f} s, used {unit:.2f} s")
    print(f"bc_flow hard seed 0: mean {run['mean']:.1f}; {run['parameters']} parameters; "
          f"{run['steps']} steps; {run['queries']} queries of {run['queried_states']} states")
    rows = dict(run["seconds"], total=[sum(col) for col in zip(*run["seconds"].values())])
    print(f"  {'phase':15s} {'wall':>8s} {'units':>6s} {'CPU':>8s}")
    for phase, (wall, cpu) in rows.items():
        print(f"  {phase:15s} {wall:6.1f} s {wall / unit:6.2f} {cpu:6.1f} s")
    (train_wall, train_cpu) = run["seconds"]["training"]
    (eval_wall, eval_cpu) = run["seconds"]["evaluation"]
    print(f"  per training step {1000 * train_wall / run['steps']:.1f} ms wall, "
          f"{1000 * train_cpu / run['steps']:.1f} ms CPU; per query "
          f"{1000 * eval_wall / run['queries']:.1f} ms wall, "
          f"{1000 * eval_cpu / run['queries']:.1f} ms CPU")
    if run["warm_start"] is not None:
        wall, cpu = run["warm_start"]
        print(f"  warm start (not in the total): {WARM_STEPS} more steps at lr {WARM_LR:g}: "
              f"{wall:.1f} s wall, {wall / unit:.2f} units, {cpu:.1f} s CPU")
    for option in ("ops", "changes"):
        if getattr(args, option):
            subprocess.run([sys.executable, "-m", "staff.benchmarks.bench_flow", f"--{option}-child"],
                           cwd=ROOT, check=True)


if __name__ == "__main__":
    main()
