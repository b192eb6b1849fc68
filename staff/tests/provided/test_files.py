"""Atomic writes that Ctrl-C cannot tear (files.py)."""

import os
import signal

import pytest

from provided.files import ctrl_c_deferred, write_atomically


def press_ctrl_c():
    os.kill(os.getpid(), signal.SIGINT)


@pytest.fixture(autouse=True)
def ctrl_c_raises():
    """Ctrl-C raises KeyboardInterrupt here, as in a terminal, even where this process
    inherited an ignored SIGINT (a shell's background job)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_ctrl_c_inside_the_block_is_raised_when_it_ends_and_not_before():
    finished = False
    with pytest.raises(KeyboardInterrupt):
        with ctrl_c_deferred():
            press_ctrl_c()
            sum(range(100_000))  # plenty of bytecodes at which the signal could land
            finished = True
    assert finished
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_no_ctrl_c_means_no_exception_and_the_handler_is_restored():
    with ctrl_c_deferred():
        pass
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_file_interrupted_while_being_written_is_complete(tmp_path):
    path = tmp_path / "out.txt"

    def write(f):
        f.write("first half\n")
        press_ctrl_c()
        f.write("second half\n")

    with pytest.raises(KeyboardInterrupt):
        write_atomically(path, write)
    assert path.read_text() == "first half\nsecond half\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"], "no temp file is left behind"


def test_a_failed_write_leaves_the_old_file_and_no_temp_file(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old\n")

    def write(f):
        f.write("new")
        raise OSError("disk full")

    with pytest.raises(OSError):
        write_atomically(path, write)
    assert path.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["out.txt"]
