"""Stand-ins where student code looks names up (provided/patching.py)."""

import types

import pytest

from provided.patching import patched


def test_patched_replaces_module_globals_and_restores_them_even_after_an_error():
    module = types.SimpleNamespace(FlappyBirdEnv="env", DeterministicExpert="expert")
    with patched(module, FlappyBirdEnv="spy"):
        assert module.FlappyBirdEnv == "spy" and module.DeterministicExpert == "expert"
    assert module.FlappyBirdEnv == "env"
    with pytest.raises(RuntimeError):
        with patched(module, FlappyBirdEnv="spy", DeterministicExpert="stand-in"):
            raise RuntimeError("student code failed")
    assert (module.FlappyBirdEnv, module.DeterministicExpert) == ("env", "expert")
