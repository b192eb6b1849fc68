"""Which student function an error was raised in (provided/tracebacks.py)."""

import multiprocessing.pool

import pytest

import bc
from dagger import DeterministicExpert
from provided.tracebacks import raised_in


def test_the_innermost_student_frame_names_its_module_and_function():
    with pytest.raises(ValueError) as caught:
        DeterministicExpert().act([0.5, 0.7])  # _track_pipe (expert.py) cannot unpack it
    assert raised_in(caught.value) == ("dagger", "DeterministicExpert.act")


def test_an_error_that_never_passed_through_a_student_file_names_none():
    with pytest.raises(ZeroDivisionError) as caught:
        1 / 0
    assert raised_in(caught.value) is None


def test_a_pool_workers_traceback_text_is_read_too():
    # multiprocessing hands the parent the worker's error with the traceback as its cause.
    worker = multiprocessing.pool.RemoteTraceback(
        f'Traceback (most recent call last):\n  File "{bc.__file__}", line 60, in bc_loss\n'
        f'    raise NotImplementedError\nNotImplementedError\n')
    err = NotImplementedError("bc_loss: return the mean squared error")
    err.__cause__ = worker
    assert raised_in(err) == ("bc", "bc_loss")
