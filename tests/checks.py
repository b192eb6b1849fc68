"""The autograder's checks: each failure says in words what was expected, what came back
and what to check, and never dumps arrays.

Used by the autograder files (test_bc.py, test_flow.py, test_dagger.py). Every message
starts with the blank it is about ("rollout_episode: ..."), quotes at most a few student
values and is cut to MESSAGE_CHARS, so that whatever a submission returns, the first
line a student reads names the function to fix.
"""

from __future__ import annotations

import numpy as np
import pytest

MESSAGE_CHARS = 1500  # the longest failure message a test gives
VALUES_SHOWN = 8      # of a list of student values, how many a message quotes


def cut(text: str, limit: int = MESSAGE_CHARS) -> str:
    """`text` at most `limit` characters long, with a note where it was cut."""
    return text if len(text) <= limit else text[:limit - 12] + " [... cut]"


def fail(message: str):
    """Fail the test with exactly `message`: no traceback, no assert rewriting, and (from
    None) no exception it was raised while handling."""
    raise pytest.fail.Exception(cut(message), pytrace=False) from None


def check(condition, message: str) -> None:
    """Fail with `message` unless `condition` holds."""
    if not condition:
        fail(message)


def number(value, other=None) -> str:
    """A float with 3 decimals, or as many more as it takes to tell it from `other`."""
    value = float(value)
    if not np.isfinite(value):
        return str(value)
    for digits in range(3, 10):
        text = f"{value:.{digits}f}"
        if other is None or not np.isfinite(float(other)) or text != f"{float(other):.{digits}f}":
            return text
    return f"{value:.10g}"


def numbers(values, limit: int = VALUES_SHOWN, with_count: bool = True) -> str:
    """At most `limit` values of a list, 3 decimals each: "0.143, 0.286, ... (9 values)"."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    shown = ", ".join(number(v) for v in values[:limit])
    if len(values) <= limit or not with_count:
        return shown  # without the count, "..." is the caller's to add
    return f"{shown}, ... ({len(values)} values)"


def shape_words(shape, rows: str | None) -> str:
    """A shape as a message says it: "1962 windows" when only the row count matters."""
    shape = tuple(int(s) for s in shape)
    if rows and len(shape) >= 1:
        return f"{shape[0]} {rows}" + (f" of shape {shape[1:]}" if len(shape) > 1 else "")
    return f"shape {shape}"


def same(got, want, message: str, *, atol: float = 0.0, rtol: float = 0.0,
         rows: str | None = None, at: str = "row", of: str = "entries") -> None:
    """Fail unless `got` and `want` have one shape and agree within atol + rtol * |want|.

    The message says "<blank>: 37 of 1962 entries differ, first at row 12: got 0.500,
    expected 0.676; <what to check>", or for another shape "<blank>: expected 1962
    windows, got 1981; <what to check>".

    Args:
        got: what came back from the student process (array-like of numbers).
        want: what the trusted side computed.
        message: "<blank>: <what to check>".
        atol, rtol: the tolerances (0, 0: exactly equal).
        rows: what a row is ("windows", "states"), for a shape mismatch.
        at: what an index of the first axis is called ("step", "window").
        of: what the entries are called ("labels").
    """
    got, want = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
    blank, _, rest = message.partition(": ")
    if got.shape != want.shape:
        if rows and got.shape[1:] == want.shape[1:] and got.ndim >= 1:
            found = f"expected {want.shape[0]} {rows}, got {got.shape[0]}"
        else:
            found = f"expected {shape_words(want.shape, rows)}, got {shape_words(got.shape, rows)}"
        fail(f"{blank}: {found}; {rest}")
    wrong = ~(np.abs(got - want) <= atol + rtol * np.abs(want))  # NaN never agrees
    if wrong.any():
        first = tuple(int(i) for i in np.argwhere(wrong)[0])
        where = f"{at} {first[0]}" + "".join(f", entry {i}" for i in first[1:]) if first else (
            "the value")
        fail(f"{blank}: {wrong.sum()} of {wrong.size} {of} differ, first at {where}: got "
             f"{number(got[first], want[first])}, expected {number(want[first], got[first])}; "
             f"{rest}")
