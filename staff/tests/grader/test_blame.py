"""What a failure blames (grader/trusted/blame.py): groups made of the tests registered for
them, and referrals that can name no test the file does not have."""

import importlib

import pytest

from grader.trusted.blame import Blame


def test_a_group_is_the_tests_registered_for_it_and_a_referral_names_its_first_failure():
    blame = Blame()

    @blame.needs("act", joins="basis")
    def test_one():
        pytest.fail("act: wrong")

    @blame.needs("act")
    def test_two():
        pass

    @blame.needs("episode", ("episodes come from act, which is wrong", "basis"))
    def test_three():
        pytest.fail("episode: wrong")

    assert blame.group("act") == ["test_one", "test_two"] and blame.group("basis") == ["test_one"]
    assert blame.group("test_two") == ["test_two"], "one test is a group of its own"
    with pytest.raises(pytest.fail.Exception) as failure:
        test_three()
    assert str(failure.value.msg) == ("episodes come from act, which is wrong: see test_one "
                                      "(act: wrong)")
    assert blame.results == {"test_one": "act: wrong", "test_three": str(failure.value.msg)}


def test_a_referral_to_a_group_with_no_test_registered_fails_at_once():
    blame = Blame()
    with pytest.raises(LookupError, match="'test_renamed'"):
        blame.needs("episode", ("the expert is not reset", "test_renamed"))


def test_every_name_in_every_group_of_the_dagger_autograder_is_a_test_of_its_file():
    tests = importlib.import_module("test_dagger")  # tests/, where conftest.py lies
    functions = {name for name, value in vars(tests).items()
                 if name.startswith("test_") and callable(value)}
    assert set(tests.blame.tests) == functions, "every test of the file is registered"
    for group, names in tests.blame.groups.items():
        assert set(names) <= functions, (group, set(names) - functions)
        assert all(vars(tests)[name] is tests.blame.tests[name] for name in names), group
    for group in (tests.ACT, tests.EPISODES, tests.WINDOWS):
        assert tests.blame.group(group), f"{group} holds no test"
