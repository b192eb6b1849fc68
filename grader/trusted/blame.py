"""What a failure blames: the first earlier piece that is wrong, not the test's own blank.

A test of a blank whose checks build on earlier pieces (P3's rollout_and_relabel takes its
episodes from rollout_episode, whose labels come from DeterministicExpert.act) is wrapped
with `Blame.needs`, so that a student who gets an earlier piece wrong is sent to it first:
the failure then reads "<phrase>: see <its failing test> (<what that test said>)".
Used by tests/test_dagger.py; it decides nothing of a grade (a test fails either way),
only what its message says.
"""

from __future__ import annotations

import functools

import pytest

from grader.trusted.checks import cut


class Blame:
    """The outcomes of one autograder file's tests, and the referrals built on them.

    Args:
        tests: the file's globals(), where a piece's tests are looked up by name when one
            must run now (a test picked with -k, say).
    """

    def __init__(self, tests: dict):
        self.tests = tests
        self.results: dict[str, str | None] = {}  # test name -> None if it passed, else
        #                                            what it said; filled as the tests run

    def needs(self, blank, *pieces):
        """Decorate a test of `blank` whose checks build on earlier pieces.

        Each piece is (phrase, names of that piece's tests), most basic first, or a function
        that returns a message (the piece is wrong) or None. When the test fails, unless the
        student code raised in `blank` itself, gave no answer at all (stopped, killed), the
        test ran out of time, or the failure already names the piece to blame (`blame_act`),
        all of which are said as they are, the first piece that is wrong is what the failure
        says: "<phrase>: see <its failing test> (<what that test said>)". Every test records
        its outcome in `results`, so a piece's tests, which run earlier in the file, are not
        run again.
        """
        def wrap(test):
            @functools.wraps(test)
            def run():
                try:
                    test()
                except pytest.fail.Exception as err:
                    raised_in = getattr(err, "raised_in", "")
                    said_as_it_is = (raised_in is None or raised_in == blank
                                     or getattr(err, "attributed", False)
                                     or str(err.msg).startswith("Timeout"))  # pytest-timeout's
                    referral = None if said_as_it_is else self.wrong_piece(pieces)
                    self.results[test.__name__] = referral or str(err.msg)
                    if referral:
                        raise pytest.fail.Exception(cut(referral), pytrace=False) from None
                    raise
                except Exception as err:  # a bug of the file's: recorded, never blamed on a piece
                    self.results[test.__name__] = f"{type(err).__name__}: {err}"
                    raise
                self.results[test.__name__] = None
            return run
        return wrap

    def verdict(self, name: str) -> str | None:
        """None if the test `name` passes, else what it says; run now only if it has not run
        yet in this session (a test picked with -k, say)."""
        if name not in self.results:
            try:
                self.tests[name]()
            except BaseException as err:  # recorded by needs(); KeyboardInterrupt goes on
                if isinstance(err, KeyboardInterrupt):
                    raise
        return self.results.get(name)

    def wrong_piece(self, pieces) -> str | None:
        """What the first wrong piece of `pieces` says, with the test that shows it; None if
        every piece is right."""
        for piece in pieces:
            if callable(piece):
                said = piece()
                if said:
                    return said
                continue
            phrase, names = piece
            for name in names:
                said = self.verdict(name)
                if said is not None:
                    return f"{phrase}: see {name} ({cut(said, 'prerequisite')})"
        return None
