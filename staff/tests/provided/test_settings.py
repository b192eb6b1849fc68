"""Every default in one home (provided/settings.py)."""

import dataclasses
import json
import subprocess
import sys

import pytest

from provided.chunks import EXECUTE_STEPS
from provided.settings import (BC, DAGGER, DAGGER_DRIFT, DAGGER_FLOW, DAGGER_FLOW_DRIFT,
                               DAGGER_FLOW_NEAR_DRIFT, DAGGER_METHODS, EVAL_EPISODES, FLOW, FLOW_DAGGERS, METHODS,
                               SETTINGS_CLASSES, Run, defaults, from_json, method_of,
                               settings_for, to_json)


def test_drift_gives_dagger_its_own_defaults_and_the_command_line_still_wins():
    hard, drift = settings_for("dagger", {}, "hard"), settings_for("dagger", {}, "drift")
    assert drift.episodes_per_round > hard.episodes_per_round
    assert drift.steps_per_round > hard.steps_per_round
    assert settings_for("dagger", {"episodes_per_round": 3}, "drift").episodes_per_round == 3
    assert settings_for("bc_reg", {}, "drift") == settings_for("bc_reg", {}, "hard")


def test_every_method_has_defaults_and_every_one_is_evaluated_alike():
    for method in METHODS:
        assert defaults(method).eval_episodes == EVAL_EPISODES
    assert defaults("bc_reg") is defaults("bc_det") is BC and defaults("bc_flow") is FLOW
    assert all(defaults(m) is DAGGER and defaults(m, "drift") is DAGGER_DRIFT
               for m in DAGGER_METHODS if m not in FLOW_DAGGERS)
    assert all(defaults(m) is DAGGER_FLOW for m in FLOW_DAGGERS)
    assert all(defaults(m, "drift") is DAGGER_FLOW_DRIFT
               for m in FLOW_DAGGERS if m != "dagger_flow_near")
    with pytest.raises(ValueError, match="unknown method"):
        defaults("ppo")


def test_nearer_gap_flow_dagger_samples_from_x0_zero_for_more_rounds_on_drift_only():
    # issue #34: the drift settings that climb past 900 on seeds 0-4 (staff/ANSWERS.md, Q11);
    # the rounds are its own (provided/settings.py), more than the other flow DAggers'
    assert defaults("dagger_flow_near", "drift") is DAGGER_FLOW_NEAR_DRIFT
    assert DAGGER_FLOW_NEAR_DRIFT == dataclasses.replace(
        DAGGER_FLOW_DRIFT, temperature=0.0, rounds=DAGGER_FLOW_NEAR_DRIFT.rounds)
    assert DAGGER_FLOW_NEAR_DRIFT.rounds > DAGGER_FLOW_DRIFT.rounds
    assert defaults("dagger_flow_near").temperature == DAGGER_FLOW_DRIFT.temperature == 1.0
    assert defaults("dagger_flow_near").rounds == DAGGER_FLOW_DRIFT.rounds == DAGGER.rounds


def test_a_flow_daggers_round_1_is_bc_flows_training():
    for settings in (DAGGER_FLOW, DAGGER_FLOW_DRIFT, DAGGER_FLOW_NEAR_DRIFT):
        assert (settings.demo_episodes, settings.steps, settings.lr, settings.batch_size) \
            == (FLOW.demo_episodes, FLOW.steps, FLOW.lr, FLOW.batch_size)


def test_a_run_name_says_its_method_beta_and_replan_interval_and_reads_back():
    beta = settings_for("dagger", {"beta": 0.5, "beta_schedule": "linear"})
    other = EXECUTE_STEPS + 1  # any interval but the default, whatever the default is
    assert Run("dagger_flow_det", DAGGER_FLOW, execute_steps=other).name \
        == f"dagger_flow_det_replan{other}"
    assert Run("dagger", beta, execute_steps=other).name == f"dagger_beta0.5_linear_replan{other}"
    assert Run("bc_flow", FLOW, execute_steps=EXECUTE_STEPS).name == "bc_flow", \
        "the default adds nothing"
    for run_name, method in [(f"dagger_flow_det_replan{other}", "dagger_flow_det"),
                             ("dagger_flow", "dagger_flow"),
                             (f"dagger_beta0.5_linear_replan{other}", "dagger"),
                             ("bc_det", "bc_det")]:
        assert method_of(run_name) == method
    with pytest.raises(ValueError, match="no method"):
        method_of("daggerflow")


def test_overrides_replace_only_the_settings_a_method_has():
    settings = settings_for("bc_reg", {"steps": 7, "rounds": 9, "lr": None})
    assert settings == dataclasses.replace(BC, steps=7)


def test_a_beta_run_is_filed_under_its_own_name():
    assert Run("dagger", settings_for("dagger", {})).name == "dagger"
    assert Run("dagger", settings_for("dagger", {"beta": 0.5, "beta_schedule": "linear"})).name \
        == "dagger_beta0.5_linear"
    assert Run("bc_reg", BC).name == "bc_reg"


def test_runs_that_differ_only_in_their_seed_share_their_name():
    assert Run("bc_reg", BC, "easy", seed=3, device="cuda").name == Run("bc_reg", BC).name


def test_settings_become_json_only_at_the_files_and_read_back_equal():
    for method in METHODS:
        settings = settings_for(method, {"steps": 7}, "drift")
        assert from_json(method, to_json(settings)) == settings
    recorded = json.loads(to_json(BC))  # the results files' format: a JSON object, keys sorted
    assert recorded == dataclasses.asdict(BC) and list(recorded) == sorted(recorded), to_json(BC)
    with pytest.raises(ValueError, match="not DaggerSettings"):
        from_json("dagger", to_json(BC))
    with pytest.raises(ValueError):
        from_json("bc_reg", "{not json")


def test_every_option_field_has_a_one_line_help_and_its_range():
    offered = [f for cls in SETTINGS_CLASSES for f in dataclasses.fields(cls) if f.metadata]
    assert {f.name for f in offered} == {"demo_episodes", "steps", "eval_episodes", "rounds",
                                         "episodes_per_round", "steps_per_round", "beta",
                                         "beta_schedule", "temperature"}
    for f in offered:
        assert f.metadata["help"] and "\n" not in f.metadata["help"], f.name
        assert f.metadata["choices"] or f.metadata["low"] <= f.default <= f.metadata["high"]


def test_settings_load_without_torch():
    out = subprocess.run([sys.executable, "-c", "import sys, provided.settings, provided.bands, "
                          "main; assert 'torch' not in sys.modules"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_settings_written_before_a_field_was_added_read_with_its_default():
    import json

    from provided.settings import ADDED_LATER, DAGGER_FLOW, from_json, to_json

    older = {k: v for k, v in json.loads(to_json(DAGGER_FLOW)).items() if k not in ADDED_LATER}
    assert from_json("dagger_flow", json.dumps(older)) == DAGGER_FLOW
    with pytest.raises(ValueError, match="fields"):
        from_json("dagger_flow", json.dumps({k: v for k, v in older.items() if k != "rounds"}))
