"""Every default in one home (provided/settings.py)."""

import dataclasses
import subprocess
import sys

import pytest

from provided.settings import (BC, DAGGER, DAGGER_DRIFT, DAGGER_VARIANTS, EVAL_EPISODES, FLOW,
                               METHODS, defaults, run_name, settings_for)


def test_drift_gives_dagger_its_own_defaults_and_the_command_line_still_wins():
    hard, drift = settings_for("dagger", {}, "hard"), settings_for("dagger", {}, "drift")
    assert drift["episodes_per_round"] > hard["episodes_per_round"]
    assert drift["steps_per_round"] > hard["steps_per_round"]
    assert settings_for("dagger", {"episodes_per_round": 3}, "drift")["episodes_per_round"] == 3
    assert settings_for("bc_reg", {}, "drift") == settings_for("bc_reg", {}, "hard")


def test_every_method_has_defaults_and_every_one_is_evaluated_alike():
    for method in METHODS:
        assert defaults(method).eval_episodes == EVAL_EPISODES
    assert defaults("bc_reg") is defaults("bc_det") is BC and defaults("bc_flow") is FLOW
    assert all(defaults(m) is DAGGER and defaults(m, "drift") is DAGGER_DRIFT
               for m in DAGGER_VARIANTS)
    with pytest.raises(ValueError, match="unknown method"):
        defaults("ppo")


def test_overrides_replace_only_the_settings_a_method_has():
    settings = settings_for("bc_reg", {"steps": 7, "rounds": 9, "lr": None})
    assert settings == {**dataclasses.asdict(BC), "steps": 7}


def test_a_beta_run_is_filed_under_its_own_name():
    assert run_name("dagger", settings_for("dagger", {})) == "dagger"
    assert run_name("dagger", settings_for("dagger", {"beta": 0.5, "beta_schedule": "linear"})) \
        == "dagger_beta0.5_linear"


def test_settings_load_without_torch():
    out = subprocess.run([sys.executable, "-c", "import sys, provided.settings, main; "
                          "assert 'torch' not in sys.modules"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
