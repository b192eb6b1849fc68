"""The benchmarks' own logic, where a mistake would print wrong figures without failing."""

import functools

import flow
from staff.benchmarks import bench_flow_drift
from experiments import ablations, methods
from provided import seeds


def test_a_flow_drift_setting_that_widens_the_unet_changes_its_own_run_alone(monkeypatch):
    # A worker of bench_flow_drift runs one spec after another: a wider U-Net left in
    # ablations.FLOW_LEARNER made every later run of that worker a wide one.
    learners = []

    def train_and_evaluate(run):
        learners.append(ablations.FLOW_LEARNER["BCPolicy"])
        return [{"mean": 0.0}] * run.settings.rounds

    monkeypatch.setattr(methods, "train_and_evaluate", train_and_evaluate)
    monkeypatch.setattr(seeds, "seed_everything", lambda *args: None)
    wide = next(name for name, (_, policy_args) in bench_flow_drift.SETTINGS.items() if policy_args)
    bench_flow_drift.one_run((wide, "dagger_flow_near", 0))
    bench_flow_drift.one_run(("base", "dagger_flow_near", 0))
    assert isinstance(learners[0], functools.partial) \
        and learners[0].keywords == bench_flow_drift.SETTINGS[wide][1], \
        f"bench_flow_drift's {wide!r} did not train the U-Net its SETTINGS give"
    assert learners[1] is flow.FlowMatchingPolicy is ablations.FLOW_LEARNER["BCPolicy"], \
        (f"after {wide!r}, the next run in the same worker still trained {learners[1]}: "
         f"staff/benchmarks/bench_flow_drift.py's one_run must put FLOW_LEARNER back")
